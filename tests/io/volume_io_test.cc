// Round trips and format readers of io/volume_io.h. Fixtures are written by io's writers or, for the
// formats io only reads (EDF, NRRD, MetaImage, NeXus), by small writers in this file.
#include "io/volume_io.h"

#include <hdf5.h>
#include <tiffio.h>
#include <zlib.h>

#include <cstring>
#include <sstream>

#include "io_test_util.h"

namespace tomosinter {
namespace {

using testing::Bytes;
using testing::RandomVolume;
using testing::SameVoxels;
using testing::Slab;
using testing::TempDir;
using testing::WriteBytes;

const Shape3 kShape{7, 5, 12};

template <typename T>
class IoVolumeTyped : public ::testing::Test {};
using VoxelTypes = ::testing::Types<std::uint8_t, std::uint16_t, float>;
TYPED_TEST_SUITE(IoVolumeTyped, VoxelTypes);

template <typename T>
void ExpectRoundTrip(const std::string& path, const Volume<T>& v, const std::string& format) {
  WriteVolume(v, path);
  const VolumeInfo info = ProbeVolume(path);
  EXPECT_EQ(info.format, format);
  EXPECT_EQ(info.shape, v.shape());
  EXPECT_EQ(info.dtype, DTypeOf<T>::value);
  EXPECT_TRUE(info.voxel_size_from_file);
  EXPECT_NEAR(info.voxel_size_m, v.voxel_size_m(), 1e-6 * v.voxel_size_m());
  const AnyVolume any = ReadVolume(path);
  ASSERT_TRUE(std::holds_alternative<Volume<T>>(any)) << path;
  const auto& back = std::get<Volume<T>>(any);
  EXPECT_TRUE(SameVoxels(v, back)) << path;
  EXPECT_NEAR(back.voxel_size_m(), v.voxel_size_m(), 1e-6 * v.voxel_size_m());
  // A slab: the same voxels as the slices of the whole, origin shifted by z0 voxels.
  const AnyVolume slab_any = ReadVolumeRegion(path, 3, 8);
  const auto& slab = std::get<Volume<T>>(slab_any);
  EXPECT_TRUE(SameVoxels(Slab(v, 3, 8), slab)) << path;
  EXPECT_NEAR(slab.origin_m().z() - back.origin_m().z(), 3 * back.voxel_size_m(), 1e-15);
}

TYPED_TEST(IoVolumeTyped, TiffMultiPageRoundTrip) {
  TempDir dir;
  ExpectRoundTrip(dir / "v.tif", RandomVolume<TypeParam>(kShape, 1), "tiff");
}

TYPED_TEST(IoVolumeTyped, RawWithSidecarRoundTrip) {
  TempDir dir;
  auto v = RandomVolume<TypeParam>(kShape, 2);
  v.set_origin_m(Vec3(1e-4, -2e-4, 3e-5));
  ExpectRoundTrip(dir / "v.raw", v, "raw");
  const auto back = std::get<Volume<TypeParam>>(ReadVolume(dir / "v.raw"));
  EXPECT_EQ(back.origin_m(), v.origin_m());
}

TYPED_TEST(IoVolumeTyped, Hdf5RoundTripWithDatasetPath) {
  TempDir dir;
  auto v = RandomVolume<TypeParam>(kShape, 3);
  v.set_origin_m(Vec3(1e-3, 2e-3, 3e-3));
  WriteOptions opts;
  opts.chunk_edge = 4;  // several chunks along every axis
  WriteVolume(v, dir / "v.h5:/entry/data/volume", opts);
  const std::string spec = dir / "v.h5:/entry/data/volume";
  const VolumeInfo info = ProbeVolume(spec);
  EXPECT_EQ(info.dataset, "/entry/data/volume");
  EXPECT_EQ(info.shape, kShape);
  EXPECT_DOUBLE_EQ(info.voxel_size_m, v.voxel_size_m());
  const auto back = std::get<Volume<TypeParam>>(ReadVolume(spec));
  EXPECT_TRUE(SameVoxels(v, back));
  EXPECT_EQ(back.origin_m(), v.origin_m());
  // Bare file: the only 3-D dataset.
  EXPECT_TRUE(SameVoxels(v, std::get<Volume<TypeParam>>(ReadVolume(dir / "v.h5"))));
  const auto slab = std::get<Volume<TypeParam>>(ReadVolumeRegion(spec, 5, 12));
  EXPECT_TRUE(SameVoxels(Slab(v, 5, 12), slab));
  EXPECT_NEAR(slab.origin_m().z(), 3e-3 + 5 * v.voxel_size_m(), 1e-15);
}

TEST(IoVolume, VolRoundTripIsFloat32WithInfoHeader) {
  TempDir dir;
  const auto v = RandomVolume<float>(kShape, 4, 0.7e-6);
  ExpectRoundTrip(dir / "v.vol", v, "vol");
  std::ifstream info(dir / "v.vol.info");
  const std::string text((std::istreambuf_iterator<char>(info)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("NUM_X =  7"), std::string::npos) << text;
  EXPECT_NE(text.find("NUM_Z =  12"), std::string::npos) << text;
  EXPECT_NE(text.find("voxelSize =  0.7"), std::string::npos) << text;
}

TEST(IoVolume, VolInfoHighByteFirst) {
  TempDir dir;
  const auto v = RandomVolume<float>(Shape3{3, 2, 4}, 5);
  std::string bytes = Bytes(v.data(), v.size() * 4);
  for (std::size_t k = 0; k < bytes.size(); k += 4) std::reverse(bytes.begin() + k, bytes.begin() + k + 4);
  WriteBytes(dir / "b.vol", bytes);
  WriteBytes(dir / "b.vol.info", "! PyHST_SLAVE VOLUME INFO FILE\nNUM_X = 3\nNUM_Y = 2\nNUM_Z = 4\nvoxelSize = 1.5\n"
                                  "BYTEORDER = HIGHBYTEFIRST\n");
  const auto back = std::get<VolumeF32>(ReadVolume(dir / "b.vol"));
  EXPECT_TRUE(SameVoxels(v, back));
  EXPECT_DOUBLE_EQ(back.voxel_size_m(), 1.5e-6);
}

TEST(IoVolume, RawWithOptionsBigEndianAndHeader) {
  TempDir dir;
  const auto v = RandomVolume<std::uint16_t>(Shape3{4, 3, 5}, 6);
  std::string bytes = Bytes(v.data(), v.size() * 2);
  for (std::size_t k = 0; k < bytes.size(); k += 2) std::swap(bytes[k], bytes[k + 1]);
  WriteBytes(dir / "b.dat", std::string(16, 'H') + bytes);
  ReadOptions opts;
  opts.raw_shape = Shape3{4, 3, 5};
  opts.raw_dtype = DType::kUInt16;
  opts.raw_byte_order = "big";
  opts.raw_header_bytes = 16;
  opts.voxel_size_m = 3e-6;
  const auto back = std::get<VolumeU16>(ReadVolume(dir / "b.dat", opts));
  EXPECT_TRUE(SameVoxels(v, back));
  EXPECT_DOUBLE_EQ(back.voxel_size_m(), 3e-6);
  EXPECT_FALSE(ProbeVolume(dir / "b.dat", opts).voxel_size_from_file);
  EXPECT_TRUE(SameVoxels(Slab(v, 1, 4), std::get<VolumeU16>(ReadVolumeRegion(dir / "b.dat", 1, 4, opts))));
}

TEST(IoVolume, TiffFolderInNaturalOrder) {
  TempDir dir;
  const auto v = RandomVolume<std::uint16_t>(Shape3{6, 4, 12}, 7, 1e-6);
  std::filesystem::create_directories(dir / "slices");
  for (std::int64_t z = 0; z < v.nz(); ++z) {
    WriteVolume(Slab(v, z, z + 1), dir / ("slices/slice_" + std::to_string(z) + ".tif"));
  }
  WriteBytes(dir / "slices/notes.txt", "not a slice");
  const VolumeInfo info = ProbeVolume(dir / "slices");
  EXPECT_EQ(info.format, "tiff-folder");
  EXPECT_EQ(info.num_files, 12);
  EXPECT_EQ(std::filesystem::path(info.files[2]).filename(), "slice_2.tif");
  EXPECT_EQ(std::filesystem::path(info.files[10]).filename(), "slice_10.tif");
  EXPECT_TRUE(SameVoxels(v, std::get<VolumeU16>(ReadVolume(dir / "slices"))));
  EXPECT_TRUE(SameVoxels(Slab(v, 9, 12), std::get<VolumeU16>(ReadVolumeRegion(dir / "slices", 9, 12))));
}

// EDF writer for the tests: header padded to 512 bytes.
std::string EdfFile(const std::string& type, std::int64_t nx, std::int64_t ny, std::int64_t nz, bool big,
                    const std::string& data, const std::string& extra = "") {
  std::ostringstream h;
  h << "{\nHeaderID = EH:000001:000000:000000 ;\nImage = 1 ;\nByteOrder = " << (big ? "HighByteFirst" : "LowByteFirst")
    << " ;\nDataType = " << type << " ;\nDim_1 = " << nx << " ;\nDim_2 = " << ny << " ;\n";
  if (nz > 1) h << "Dim_3 = " << nz << " ;\n";
  h << "Size = " << data.size() << " ;\n" << extra;
  std::string head = h.str();
  head.resize(((head.size() + 2 + 511) / 512) * 512 - 2, ' ');
  return head + "}\n" + data;
}

TEST(IoVolume, EdfFolderAndSingleFile) {
  TempDir dir;
  const auto v = RandomVolume<float>(Shape3{5, 3, 11}, 8);
  std::filesystem::create_directories(dir / "edf");
  const std::int64_t slice = v.nx() * v.ny();
  for (std::int64_t z = 0; z < v.nz(); ++z) {
    std::string bytes = Bytes(v.data() + z * slice, slice * 4);
    const bool big = z % 2 == 1;  // mixed byte orders across files are allowed
    if (big) {
      for (std::size_t k = 0; k < bytes.size(); k += 4) std::reverse(bytes.begin() + k, bytes.begin() + k + 4);
    }
    WriteBytes(dir / ("edf/rec_" + std::to_string(z) + ".edf"),
               EdfFile("FloatValue", v.nx(), v.ny(), 1, big, bytes, "PSize_1 = 6.5e-06 ;\n"));
  }
  const VolumeInfo info = ProbeVolume(dir / "edf");
  EXPECT_EQ(info.format, "edf-folder");
  EXPECT_DOUBLE_EQ(info.voxel_size_m, 6.5e-6);
  EXPECT_TRUE(SameVoxels(v, std::get<VolumeF32>(ReadVolume(dir / "edf"))));
  EXPECT_TRUE(SameVoxels(Slab(v, 2, 10), std::get<VolumeF32>(ReadVolumeRegion(dir / "edf", 2, 10))));
  // One EDF holding all slices (Dim_3), no voxel size: taken from the options.
  const auto u = RandomVolume<std::uint16_t>(Shape3{4, 4, 3}, 9);
  WriteBytes(dir / "all.edf", EdfFile("UnsignedShort", 4, 4, 3, false, Bytes(u.data(), u.size() * 2)));
  ReadOptions opts;
  opts.voxel_size_m = 2e-6;
  const auto back = std::get<VolumeU16>(ReadVolume(dir / "all.edf", opts));
  EXPECT_TRUE(SameVoxels(u, back));
  EXPECT_DOUBLE_EQ(back.voxel_size_m(), 2e-6);
}

std::string Gzip(const std::string& data) {
  z_stream zs{};
  deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);
  std::string out(deflateBound(&zs, data.size()) + 64, '\0');
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  zs.avail_in = static_cast<uInt>(data.size());
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  deflate(&zs, Z_FINISH);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

std::string Zlib(const std::string& data) {
  uLongf n = compressBound(data.size());
  std::string out(n, '\0');
  compress2(reinterpret_cast<Bytef*>(out.data()), &n, reinterpret_cast<const Bytef*>(data.data()), data.size(), 6);
  out.resize(n);
  return out;
}

TEST(IoVolume, NrrdRawAndGzip) {
  TempDir dir;
  const auto v = RandomVolume<std::uint16_t>(Shape3{6, 5, 9}, 10);
  const std::string data = Bytes(v.data(), v.size() * 2);
  const std::string head = "NRRD0004\n# written by the test\ntype: uint16\ndimension: 3\nsizes: 6 5 9\n"
                           "space: left-posterior-superior\nspace directions: (0.002,0,0) (0,0.002,0) (0,0,0.002)\n"
                           "space origin: (1,2,3)\nendian: little\n";
  WriteBytes(dir / "raw.nrrd", head + "encoding: raw\n\n" + data);
  WriteBytes(dir / "gz.nrrd", head + "encoding: gzip\n\n" + Gzip(data));
  for (const char* name : {"raw.nrrd", "gz.nrrd"}) {
    const auto back = std::get<VolumeU16>(ReadVolume(dir / name));
    EXPECT_TRUE(SameVoxels(v, back)) << name;
    EXPECT_DOUBLE_EQ(back.voxel_size_m(), 2e-6) << name;  // mm -> m
    EXPECT_TRUE(back.origin_m().isApprox(Vec3(1e-3, 2e-3, 3e-3))) << name;
    EXPECT_TRUE(SameVoxels(Slab(v, 4, 9), std::get<VolumeU16>(ReadVolumeRegion(dir / name, 4, 9)))) << name;
  }
  // Detached header with "spacings" and explicit units.
  WriteBytes(dir / "d.raw.gz", Gzip(data));
  WriteBytes(dir / "d.nhdr", "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 6 5 9\nspacings: 3 3 3\n"
                             "space units: \"um\" \"um\" \"um\"\nencoding: gzip\ndata file: d.raw.gz\n");
  const auto d = std::get<VolumeU16>(ReadVolume(dir / "d.nhdr"));
  EXPECT_TRUE(SameVoxels(v, d));
  EXPECT_DOUBLE_EQ(d.voxel_size_m(), 3e-6);
}

TEST(IoVolume, MetaImageAttachedDetachedCompressed) {
  TempDir dir;
  const auto v = RandomVolume<float>(Shape3{4, 6, 5}, 11);
  const std::string data = Bytes(v.data(), v.size() * 4);
  const std::string head = "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
                           "Offset = 0.5 0 -1\nElementSpacing = 0.0015 0.0015 0.0015\nDimSize = 4 6 5\n"
                           "ElementType = MET_FLOAT\n";
  WriteBytes(dir / "a.mha", head + "ElementDataFile = LOCAL\n" + data);
  WriteBytes(dir / "c.mha", head + "CompressedData = True\nElementDataFile = LOCAL\n" + Zlib(data));
  WriteBytes(dir / "d.raw", data);
  WriteBytes(dir / "d.mhd", head + "ElementDataFile = d.raw\n");
  for (const char* name : {"a.mha", "c.mha", "d.mhd"}) {
    const VolumeInfo info = ProbeVolume(dir / name);
    EXPECT_EQ(info.format, "mha") << name;
    const auto back = std::get<VolumeF32>(ReadVolume(dir / name));
    EXPECT_TRUE(SameVoxels(v, back)) << name;
    EXPECT_DOUBLE_EQ(back.voxel_size_m(), 1.5e-6) << name;  // ElementSpacing mm -> m
    EXPECT_TRUE(back.origin_m().isApprox(Vec3(0.5e-3, 0.0, -1e-3))) << name;
    EXPECT_TRUE(SameVoxels(Slab(v, 1, 2), std::get<VolumeF32>(ReadVolumeRegion(dir / name, 1, 2)))) << name;
  }
}

// NeXus layout: /entry@default=data -> NXdata@signal=volume, @axes = [z, y, x] with units "um";
// a second 3-D dataset elsewhere makes the bare-file lookup depend on @default.
void WriteNexus(const std::string& path, const VolumeU16& v, bool with_default) {
  hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  auto str_attr = [](hid_t obj, const char* name, const std::string& value) {
    hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, value.size());
    hid_t s = H5Screate(H5S_SCALAR);
    hid_t a = H5Acreate2(obj, name, t, s, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(a, t, value.c_str());
    H5Aclose(a), H5Sclose(s), H5Tclose(t);
  };
  if (with_default) str_attr(f, "default", "entry");
  hid_t entry = H5Gcreate2(f, "entry", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  str_attr(entry, "NX_class", "NXentry");
  if (with_default) str_attr(entry, "default", "data");
  hid_t data = H5Gcreate2(entry, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  str_attr(data, "NX_class", "NXdata");
  str_attr(data, "signal", "volume");
  {
    hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, 1);
    const hsize_t three = 3;
    hid_t s = H5Screate_simple(1, &three, nullptr);
    hid_t a = H5Acreate2(data, "axes", t, s, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(a, t, "zyx");
    H5Aclose(a), H5Sclose(s), H5Tclose(t);
  }
  const hsize_t dims[3] = {static_cast<hsize_t>(v.nz()), static_cast<hsize_t>(v.ny()), static_cast<hsize_t>(v.nx())};
  for (const char* where : {"/entry/data/volume", "/entry/other"}) {
    hid_t s = H5Screate_simple(3, dims, nullptr);
    hid_t d = H5Dcreate2(f, where, H5T_STD_U16BE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_UINT16, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    H5Dclose(d), H5Sclose(s);
  }
  for (int k = 0; k < 3; ++k) {
    const char* names[3] = {"z", "y", "x"};
    const hsize_t n = dims[k];
    std::vector<double> axis(n);
    for (hsize_t i = 0; i < n; ++i) axis[i] = 10.0 * (k + 1) + 0.8 * static_cast<double>(i);  // um
    hid_t s = H5Screate_simple(1, &n, nullptr);
    hid_t d = H5Dcreate2(data, names[k], H5T_IEEE_F64LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, axis.data());
    str_attr(d, "units", "um");
    H5Dclose(d), H5Sclose(s);
  }
  H5Gclose(data), H5Gclose(entry), H5Fclose(f);
}

TEST(IoVolume, NexusDefaultSignalAndAxes) {
  TempDir dir;
  const auto v = RandomVolume<std::uint16_t>(Shape3{5, 4, 6}, 12);
  WriteNexus(dir / "nx.nxs", v, true);
  const VolumeInfo info = ProbeVolume(dir / "nx.nxs");
  EXPECT_EQ(info.dataset, "/entry/data/volume");
  EXPECT_NEAR(info.voxel_size_m, 0.8e-6, 1e-15);
  const auto back = std::get<VolumeU16>(ReadVolume(dir / "nx.nxs"));
  EXPECT_TRUE(SameVoxels(v, back));  // big-endian on disk, converted
  EXPECT_TRUE(back.origin_m().isApprox(Vec3(30e-6, 20e-6, 10e-6)));
  // Without @default the NXdata @signal still singles the volume out; a spec picks the other one.
  WriteNexus(dir / "nodefault.h5", v, false);
  EXPECT_EQ(ProbeVolume(dir / "nodefault.h5").dataset, "/entry/data/volume");
  ReadOptions opts;
  opts.voxel_size_m = 1e-6;
  EXPECT_EQ(ProbeVolume(dir / "nodefault.h5:/entry/other", opts).voxel_size_m, 1e-6);
}

TEST(IoVolume, Hdf5SeveralDatasetsNeedAPath) {
  TempDir dir;
  const auto v = RandomVolume<std::uint8_t>(Shape3{3, 3, 3}, 13);
  WriteVolume(v, dir / "two.h5:/a");
  WriteOptions append;
  append.append = true;
  WriteVolume(v, dir / "two.h5:/b", append);
  testing::ExpectThrowWith<FileError>([&] { ProbeVolume(dir / "two.h5"); }, {dir / "two.h5", "/a", "/b"});
  EXPECT_TRUE(SameVoxels(v, std::get<VolumeU8>(ReadVolume(dir / "two.h5:/b"))));
}

TEST(IoVolume, NaNIsNotAReadError) {
  TempDir dir;
  auto v = RandomVolume<float>(Shape3{4, 4, 4}, 14);
  v(1, 2, 3) = std::nanf("");
  v(0, 0, 0) = std::numeric_limits<float>::infinity();
  for (const char* name : {"n.tif", "n.h5", "n.raw"}) {
    WriteVolume(v, dir / name);
    const AnyVolume back = ReadVolume(dir / name);
    EXPECT_TRUE(SameVoxels(v, std::get<VolumeF32>(back))) << name;
    const VolumeStats s = ComputeStats(back);
    EXPECT_EQ(s.num_nan, 1) << name;
    EXPECT_EQ(s.num_inf, 1) << name;
  }
}

TEST(IoVolume, ParseShapeAndSpec) {
  EXPECT_EQ(ParseShape("10,20,30"), (Shape3{10, 20, 30}));
  EXPECT_EQ(ParseShape("10x20x30"), (Shape3{10, 20, 30}));
  EXPECT_THROW(ParseShape("10,20"), OptionError);
  EXPECT_THROW(ParseShape("10,-2,3"), OptionError);
  EXPECT_THROW(ParseShape("10,a,3"), OptionError);
  TempDir dir;
  WriteBytes(dir / "f.h5", "x");
  EXPECT_EQ(SplitHdf5Spec(dir / "f.h5:/a/b"), std::make_pair(dir / "f.h5", std::string("/a/b")));
  EXPECT_EQ(SplitHdf5Spec(dir / "missing.h5:/a"), std::make_pair(dir / "missing.h5:/a", std::string()));
}

}  // namespace
}  // namespace tomosinter

namespace tomosinter {
namespace {

TEST(IoVolume, UnsetVoxelSizeIsNotWrittenAsOneMetre) {
  testing::TempDir dir;
  const VolumeU8 v(Shape3{3, 3, 3}, 5);  // voxel size never set (default 1.0)
  ReadOptions opts;
  opts.voxel_size_m = 4e-6;
  for (const char* name : {"u.tif", "u.raw", "u.h5", "u.vol"}) {
    WriteVolume(v, dir / name);
    const VolumeInfo info = ProbeVolume(dir / name);
    EXPECT_FALSE(info.voxel_size_from_file) << name;
    EXPECT_EQ(info.voxel_size_m, 0.0) << name;
    EXPECT_EQ(VoxelSizeOfAny(ReadVolume(dir / name, opts)), 4e-6) << name;
  }
}

// Tiled and LZW/deflate-compressed TIFFs (as other tools write them) read like plain strips.
TEST(IoVolume, TiledAndCompressedTiff) {
  testing::TempDir dir;
  const auto v = testing::RandomVolume<std::uint16_t>(Shape3{40, 35, 3}, 21);
  struct Layout {
    const char* name;
    bool tiled;
    std::uint16_t compression;
  };
  for (const Layout& l : {Layout{"tiled.tif", true, COMPRESSION_NONE}, Layout{"lzw.tif", false, COMPRESSION_LZW},
                          Layout{"tiled_deflate.tif", true, COMPRESSION_ADOBE_DEFLATE}}) {
    const std::string path = dir / l.name;
    TIFF* t = TIFFOpen(path.c_str(), "w");
    ASSERT_NE(t, nullptr);
    for (std::int64_t z = 0; z < v.nz(); ++z) {
      TIFFSetField(t, TIFFTAG_IMAGEWIDTH, static_cast<std::uint32_t>(v.nx()));
      TIFFSetField(t, TIFFTAG_IMAGELENGTH, static_cast<std::uint32_t>(v.ny()));
      TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, 16);
      TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, 1);
      TIFFSetField(t, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
      TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
      TIFFSetField(t, TIFFTAG_COMPRESSION, l.compression);
      const std::uint16_t* slice = v.data() + z * v.nx() * v.ny();
      if (l.tiled) {
        TIFFSetField(t, TIFFTAG_TILEWIDTH, 16);
        TIFFSetField(t, TIFFTAG_TILELENGTH, 16);
        std::vector<std::uint16_t> tile(16 * 16);
        for (std::uint32_t y = 0; y < v.ny(); y += 16) {
          for (std::uint32_t x = 0; x < v.nx(); x += 16) {
            std::fill(tile.begin(), tile.end(), 0);
            for (std::uint32_t r = 0; r < 16 && y + r < v.ny(); ++r) {
              for (std::uint32_t c = 0; c < 16 && x + c < v.nx(); ++c) tile[r * 16 + c] = slice[(y + r) * v.nx() + x + c];
            }
            ASSERT_GE(TIFFWriteTile(t, tile.data(), x, y, 0, 0), 0);
          }
        }
      } else {
        TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, 8);
        for (std::uint32_t y = 0; y < v.ny(); ++y) {
          ASSERT_EQ(TIFFWriteScanline(t, const_cast<std::uint16_t*>(slice + y * v.nx()), y, 0), 1);
        }
      }
      TIFFWriteDirectory(t);
    }
    TIFFClose(t);
    ReadOptions opts;
    opts.voxel_size_m = 1e-6;
    EXPECT_TRUE(testing::SameVoxels(v, std::get<VolumeU16>(ReadVolume(path, opts)))) << l.name;
    EXPECT_TRUE(testing::SameVoxels(testing::Slab(v, 1, 3), std::get<VolumeU16>(ReadVolumeRegion(path, 1, 3, opts))))
        << l.name;
  }
}

TEST(IoVolume, ReaderReadsSlabsOfOneProbe) {
  testing::TempDir dir;
  const auto v = testing::RandomVolume<float>(Shape3{6, 5, 20}, 22);
  std::filesystem::create_directories(dir / "f");
  for (std::int64_t z = 0; z < v.nz(); ++z) WriteVolume(testing::Slab(v, z, z + 1), dir / ("f/s" + std::to_string(z) + ".tiff"));
  const VolumeReader reader(dir / "f");
  EXPECT_EQ(reader.info().shape, v.shape());
  for (std::int64_t z0 = 0; z0 < v.nz(); z0 += 7) {
    const std::int64_t z1 = std::min<std::int64_t>(v.nz(), z0 + 7);
    EXPECT_TRUE(testing::SameVoxels(testing::Slab(v, z0, z1), std::get<VolumeF32>(reader.Read(z0, z1))));
  }
  EXPECT_TRUE(testing::SameVoxels(v, std::get<VolumeF32>(reader.ReadAll())));
  EXPECT_THROW(reader.Read(19, 21), OptionError);
}

}  // namespace
}  // namespace tomosinter
