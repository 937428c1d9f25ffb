// Bad input to io/volume_io.h: each must fail with a one-line error naming the file and the problem.
#include <tiffio.h>

#include <filesystem>

#include "io/volume_io.h"
#include "io_test_util.h"

namespace tomosinter {
namespace {

using testing::ExpectThrowWith;
using testing::RandomVolume;
using testing::Slab;
using testing::TempDir;
using testing::WriteBytes;

void Truncate(const std::string& path, double fraction) {
  const auto n = std::filesystem::file_size(path);
  std::filesystem::resize_file(path, static_cast<std::uintmax_t>(static_cast<double>(n) * fraction));
}

// A one-page TIFF with the given sample layout, written with libtiff directly.
void WriteOddTiff(const std::string& path, std::uint16_t bits, std::uint16_t sample_format, std::uint16_t spp) {
  TIFFSetErrorHandler(nullptr);
  TIFF* t = TIFFOpen(path.c_str(), "w");
  ASSERT_NE(t, nullptr);
  const std::uint32_t w = 4, h = 3;
  TIFFSetField(t, TIFFTAG_IMAGEWIDTH, w);
  TIFFSetField(t, TIFFTAG_IMAGELENGTH, h);
  TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, bits);
  TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, spp);
  TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, sample_format);
  TIFFSetField(t, TIFFTAG_PHOTOMETRIC, spp == 3 ? PHOTOMETRIC_RGB : PHOTOMETRIC_MINISBLACK);
  TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, h);
  std::vector<unsigned char> buf(w * h * spp * bits / 8, 7);
  TIFFWriteEncodedStrip(t, 0, buf.data(), static_cast<tmsize_t>(buf.size()));
  TIFFClose(t);
}

TEST(IoVolumeErrors, MissingAndEmptyFiles) {
  TempDir dir;
  ExpectThrowWith<FileError>([&] { ProbeVolume(dir / "nope.tif"); }, {dir / "nope.tif", "no such file"});
  for (const char* name : {"e.tif", "e.h5", "e.raw", "e.edf", "e.vol"}) {
    WriteBytes(dir / name, "");
    ExpectThrowWith<FileError>([&] { ReadVolume(dir / name); }, {dir / name, "empty file"});
  }
  std::filesystem::create_directories(dir / "empty_folder");
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "empty_folder"); }, {dir / "empty_folder", "no .tif"});
  ExpectThrowWith<OptionError>([&] { ReadVolume(""); }, {"volume spec"});
}

TEST(IoVolumeErrors, TruncatedTiff) {
  TempDir dir;
  const auto v = RandomVolume<std::uint16_t>(Shape3{32, 32, 8}, 1);
  for (double fraction : {0.5, 0.98}) {
    const std::string path = dir / ("t" + std::to_string(fraction) + ".tif");
    WriteVolume(v, path);
    Truncate(path, fraction);
    ExpectThrowWith<FileError>([&] { ReadVolume(path); }, {path, "TIFF"});
  }
  // Garbage after a TIFF magic.
  std::string garbage("II*\0", 4);
  garbage.append(20, '\xff');
  WriteBytes(dir / "g.tif", garbage);
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "g.tif"); }, {dir / "g.tif"});
}

TEST(IoVolumeErrors, TruncatedAndWrongShapeRaw) {
  TempDir dir;
  const auto v = RandomVolume<std::uint8_t>(Shape3{10, 10, 10}, 2);
  WriteVolume(v, dir / "v.raw");
  std::filesystem::remove(dir / "v.raw.json");
  ReadOptions opts;
  opts.raw_dtype = DType::kUInt8;
  opts.voxel_size_m = 1e-6;
  opts.raw_shape = Shape3{10, 10, 12};
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "v.raw", opts); },
                             {dir / "v.raw", "truncated", "1200 bytes", "file has 1000"});
  opts.raw_shape = Shape3{10, 10, 9};
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "v.raw", opts); }, {dir / "v.raw", "wrong raw shape", "900"});
  opts.raw_shape.reset();
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "v.raw", opts); }, {dir / "v.raw", "shape and dtype"});
  opts.raw_shape = Shape3{10, 0, 10};
  ExpectThrowWith<OptionError>([&] { ReadVolume(dir / "v.raw", opts); }, {"raw_shape", "10x0x10"});
  // .vol truncated relative to its .vol.info.
  WriteVolume(RandomVolume<float>(Shape3{4, 4, 4}, 3), dir / "t.vol");
  Truncate(dir / "t.vol", 0.75);
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "t.vol"); }, {dir / "t.vol", "truncated"});
  std::filesystem::remove(dir / "t.vol.info");
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "t.vol"); }, {dir / "t.vol", ".vol.info"});
}

TEST(IoVolumeErrors, MismatchedSlicesInFolder) {
  TempDir dir;
  std::filesystem::create_directories(dir / "size");
  std::filesystem::create_directories(dir / "type");
  for (int z = 0; z < 3; ++z) {
    WriteVolume(RandomVolume<std::uint16_t>(Shape3{8, z == 2 ? 7 : 8, 1}, z), dir / ("size/s_" + std::to_string(z) + ".tif"));
    if (z == 1) WriteVolume(RandomVolume<float>(Shape3{8, 8, 1}, z), dir / ("type/s_" + std::to_string(z) + ".tif"));
    else WriteVolume(RandomVolume<std::uint16_t>(Shape3{8, 8, 1}, z), dir / ("type/s_" + std::to_string(z) + ".tif"));
  }
  ExpectThrowWith<FileError>([&] { ProbeVolume(dir / "size"); }, {dir / "size", "s_2.tif", "8x7", "8x8"});
  ExpectThrowWith<FileError>([&] { ProbeVolume(dir / "type"); }, {dir / "type", "s_1.tif", "float32", "uint16"});
  // A multi-page file inside a slice folder.
  std::filesystem::create_directories(dir / "multi");
  WriteVolume(RandomVolume<std::uint8_t>(Shape3{8, 8, 1}, 1), dir / "multi/a_0.tif");
  WriteVolume(RandomVolume<std::uint8_t>(Shape3{8, 8, 2}, 2), dir / "multi/a_1.tif");
  ExpectThrowWith<FileError>([&] { ProbeVolume(dir / "multi"); }, {"a_1.tif", "several pages"});
}

TEST(IoVolumeErrors, EdfFolderMismatchAndTruncatedHeaders) {
  TempDir dir;
  std::filesystem::create_directories(dir / "edf");
  auto edf = [](int nx, const char* type, std::size_t bytes) {
    return "{\nDim_1 = " + std::to_string(nx) + " ;\nDim_2 = 4 ;\nDataType = " + type + " ;\n}\n" + std::string(bytes, 'x');
  };
  WriteBytes(dir / "edf/s_1.edf", edf(4, "UnsignedShort", 32));
  WriteBytes(dir / "edf/s_2.edf", edf(5, "UnsignedShort", 40));
  ExpectThrowWith<FileError>([&] { ProbeVolume(dir / "edf"); }, {dir / "edf", "s_2.edf", "5x4", "4x4"});
  WriteBytes(dir / "edf/s_2.edf", edf(4, "FloatValue", 64));
  ExpectThrowWith<FileError>([&] { ProbeVolume(dir / "edf"); }, {"s_2.edf", "float32", "uint16"});
  WriteBytes(dir / "open.edf", "{\nDim_1 = 4 ;\nDim_2 = 4 ;\n");
  ExpectThrowWith<FileError>([&] { ProbeVolume(dir / "open.edf"); }, {dir / "open.edf", "no closing"});
  // NRRD / MetaImage whose data is shorter than the header says.
  const std::string nrrd = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nspacings: 1 1 1\n";
  WriteBytes(dir / "short.nrrd", nrrd + "encoding: raw\n\n" + std::string(40, 'x'));
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "short.nrrd"); }, {dir / "short.nrrd", "truncated", "file has"});
  std::string gz_head = nrrd + "encoding: gzip\n\n";
  gz_head.append("\x1f\x8b\x08\x00", 4);
  gz_head.append(10, '\0');
  WriteBytes(dir / "short_gz.nrrd", gz_head);
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "short_gz.nrrd"); }, {dir / "short_gz.nrrd", "compressed data"});
  WriteBytes(dir / "ascii.nrrd", nrrd + "encoding: ascii\n\n1 2 3");
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "ascii.nrrd"); }, {dir / "ascii.nrrd", "encoding 'ascii'"});
  WriteBytes(dir / "short.mha", "NDims = 3\nDimSize = 4 4 4\nElementType = MET_SHORT\nElementDataFile = LOCAL\n");
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "short.mha"); }, {dir / "short.mha", "MET_SHORT"});
  WriteBytes(dir / "aniso.mha", "NDims = 3\nDimSize = 2 2 2\nElementSpacing = 1 1 2\nElementType = MET_UCHAR\n"
                                "ElementDataFile = LOCAL\n" + std::string(8, 'x'));
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "aniso.mha"); }, {dir / "aniso.mha", "non-cubic"});
}

TEST(IoVolumeErrors, UnsupportedTiffSampleFormats) {
  TempDir dir;
  WriteOddTiff(dir / "i32.tif", 32, SAMPLEFORMAT_INT, 1);
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "i32.tif"); }, {dir / "i32.tif", "32-bit signed int"});
  WriteOddTiff(dir / "u32.tif", 32, SAMPLEFORMAT_UINT, 1);
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "u32.tif"); }, {dir / "u32.tif", "32-bit unsigned int"});
  WriteOddTiff(dir / "f64.tif", 64, SAMPLEFORMAT_IEEEFP, 1);
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "f64.tif"); }, {dir / "f64.tif", "64-bit float"});
  WriteOddTiff(dir / "rgb.tif", 8, SAMPLEFORMAT_UINT, 3);
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "rgb.tif"); }, {dir / "rgb.tif", "3 samples per pixel"});
}

TEST(IoVolumeErrors, VoxelSizeOptions) {
  TempDir dir;
  const auto v = RandomVolume<std::uint8_t>(Shape3{4, 4, 4}, 4);
  WriteVolume(v, dir / "v.raw");
  std::filesystem::remove(dir / "v.raw.json");
  ReadOptions opts;
  opts.raw_shape = Shape3{4, 4, 4};
  opts.raw_dtype = DType::kUInt8;
  for (double bad : {-1e-6, 0.0, 2.0}) {
    opts.voxel_size_m = bad;
    ExpectThrowWith<OptionError>([&] { ReadVolume(dir / "v.raw", opts); }, {"voxel_size_m", "0 < voxel size < 1 m"});
  }
  opts.voxel_size_m.reset();
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "v.raw", opts); }, {dir / "v.raw", "no voxel size"});
  opts.allow_unknown_voxel_size = true;
  EXPECT_EQ(ProbeVolume(dir / "v.raw", opts).voxel_size_m, 0.0);
  EXPECT_NO_THROW(ReadVolume(dir / "v.raw", opts));
  // The file's voxel size wins over the option.
  WriteVolume(v, dir / "v.h5");
  ReadOptions other;
  other.voxel_size_m = 9e-6;
  EXPECT_DOUBLE_EQ(VoxelSizeOfAny(ReadVolume(dir / "v.h5", other)), v.voxel_size_m());
}

TEST(IoVolumeErrors, RegionBoundsAndUnknownFormat) {
  TempDir dir;
  WriteVolume(RandomVolume<std::uint8_t>(Shape3{4, 4, 6}, 5), dir / "v.h5");
  for (auto [z0, z1] : {std::pair{-1, 2}, std::pair{3, 3}, std::pair{4, 7}}) {
    ExpectThrowWith<OptionError>([&] { ReadVolumeRegion(dir / "v.h5", z0, z1); }, {"nz = 6", dir / "v.h5"});
  }
  WriteBytes(dir / "mystery.xyz", "hello");
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "mystery.xyz"); }, {dir / "mystery.xyz", "unknown volume format"});
  WriteBytes(dir / "fake.h5", "not hdf5 at all");
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "fake.h5"); }, {dir / "fake.h5", "not an HDF5 file"});
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "v.h5:/nothing"); }, {dir / "v.h5", "/nothing"});
  WriteBytes(dir / "bad.edf", "{\nDim_1 = 4 ;\nDim_2 = 4 ;\nDataType = SignedInteger ;\n}\n" + std::string(64, 'x'));
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "bad.edf"); }, {dir / "bad.edf", "SignedInteger"});
  WriteBytes(dir / "short.edf", "{\nDim_1 = 40 ;\nDim_2 = 4 ;\nDataType = UnsignedShort ;\n}\n" + std::string(64, 'x'));
  ExpectThrowWith<FileError>([&] { ReadVolume(dir / "short.edf"); }, {dir / "short.edf", "truncated"});
  WriteOptions bad_gzip;
  bad_gzip.gzip_level = 11;
  ExpectThrowWith<OptionError>([&] { WriteVolume(AnyVolume(VolumeU8(Shape3{2, 2, 2})), dir / "x.h5", bad_gzip); },
                               {"gzip_level"});
}

}  // namespace
}  // namespace tomosinter
