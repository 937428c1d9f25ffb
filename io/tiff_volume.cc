// TIFF volumes through libtiff: multi-page files and folders of single-slice files; 8/16-bit unsigned
// and 32-bit float, one sample per pixel, stripped or tiled, any libtiff codec. Voxel size from an
// ImageJ-style ImageDescription (unit=...) with XResolution = pixels per unit.
#include <tiffio.h>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <memory>
#include <sstream>

#include "io/internal/formats.h"

namespace tomosinter::io_internal {
namespace {

// Opened TIFF with libtiff's messages captured (never printed).
class TiffFile {
 public:
  TiffFile(const std::string& path, const char* mode) : path_(path) {
    std::unique_ptr<TIFFOpenOptions, void (*)(TIFFOpenOptions*)> opts(TIFFOpenOptionsAlloc(),
                                                                       TIFFOpenOptionsFree);
    TIFFOpenOptionsSetErrorHandlerExtR(opts.get(), &TiffFile::OnError, this);
    TIFFOpenOptionsSetWarningHandlerExtR(opts.get(), &TiffFile::OnWarning, this);
    tif_ = TIFFOpenExt(path.c_str(), mode, opts.get());
    if (tif_ == nullptr) {
      throw FileError(path, std::string(mode[0] == 'r' ? "not a readable TIFF" : "cannot create TIFF") +
                                (error_.empty() ? "" : " (" + error_ + ")"));
    }
  }
  TiffFile(const TiffFile&) = delete;
  TiffFile& operator=(const TiffFile&) = delete;
  ~TiffFile() {
    if (tif_ != nullptr) TIFFClose(tif_);
  }
  TIFF* get() const { return tif_; }
  const std::string& error() const { return error_; }
  [[noreturn]] void Fail(const std::string& what) const {
    throw FileError(path_, what + (error_.empty() ? "" : " (" + error_ + ")"));
  }

 private:
  static int OnError(TIFF*, void* user, const char* module, const char* fmt, va_list ap) {
    char buf[512];
    std::vsnprintf(buf, sizeof(buf), fmt, ap);
    auto* self = static_cast<TiffFile*>(user);
    if (self->error_.empty()) self->error_ = std::string(module != nullptr ? module : "libtiff") + ": " + buf;
    return 1;
  }
  static int OnWarning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

  std::string path_;
  std::string error_;
  TIFF* tif_ = nullptr;
};

struct PageInfo {
  std::uint32_t width = 0, height = 0;
  DType dtype = DType::kUInt8;
  double voxel_size_m = 0.0;
};

double UnitToMetres(std::string unit) {
  unit = Lower(Trim(unit));
  if (unit == "micron" || unit == "microns" || unit == "um" || unit == "\xc2\xb5m" || unit == "\\u00b5m") return 1e-6;
  if (unit == "nm" || unit == "nanometer" || unit == "nanometre") return 1e-9;
  if (unit == "mm" || unit == "millimeter" || unit == "millimetre") return 1e-3;
  if (unit == "cm") return 1e-2;
  if (unit == "m" || unit == "meter" || unit == "metre") return 1.0;
  return 0.0;
}

// Reads and checks the current directory's tags; `file_size` to detect truncation.
PageInfo ReadPage(const TiffFile& f, std::int64_t page, std::int64_t file_size) {
  TIFF* t = f.get();
  PageInfo p;
  std::uint16_t bps = 1, spp = 1, sf = SAMPLEFORMAT_UINT, photometric = PHOTOMETRIC_MINISBLACK;
  TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &p.width);
  TIFFGetField(t, TIFFTAG_IMAGELENGTH, &p.height);
  TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &bps);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &spp);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &sf);
  TIFFGetField(t, TIFFTAG_PHOTOMETRIC, &photometric);
  const std::string where = " (page " + std::to_string(page) + ")";
  if (spp != 1 || photometric == PHOTOMETRIC_RGB || photometric == PHOTOMETRIC_PALETTE) {
    f.Fail("unsupported TIFF: " + std::to_string(spp) + " samples per pixel, photometric " +
           std::to_string(photometric) + where + "; supported: one grey sample per pixel");
  }
  if (sf == SAMPLEFORMAT_VOID && bps <= 16) sf = SAMPLEFORMAT_UINT;  // "untyped" 8/16-bit: unsigned
  if (bps == 8 && sf == SAMPLEFORMAT_UINT) p.dtype = DType::kUInt8;
  else if (bps == 16 && sf == SAMPLEFORMAT_UINT) p.dtype = DType::kUInt16;
  else if (bps == 32 && sf == SAMPLEFORMAT_IEEEFP) p.dtype = DType::kFloat32;
  else {
    const char* kind = sf == SAMPLEFORMAT_INT ? "signed int" : sf == SAMPLEFORMAT_IEEEFP ? "float" : sf == SAMPLEFORMAT_UINT ? "unsigned int" : "other";
    f.Fail("unsupported TIFF sample format: " + std::to_string(bps) + "-bit " + kind + where +
           "; supported: 8/16-bit unsigned, 32-bit float");
  }
  if (p.width == 0 || p.height == 0) f.Fail("TIFF page has no pixels" + where);
  // Truncation: every strip or tile must lie inside the file.
  const bool tiled = TIFFIsTiled(t) != 0;
  const std::uint32_t n = tiled ? TIFFNumberOfTiles(t) : TIFFNumberOfStrips(t);
  std::uint64_t* offsets = nullptr;
  std::uint64_t* counts = nullptr;
  if (!TIFFGetField(t, tiled ? TIFFTAG_TILEOFFSETS : TIFFTAG_STRIPOFFSETS, &offsets) ||
      !TIFFGetField(t, tiled ? TIFFTAG_TILEBYTECOUNTS : TIFFTAG_STRIPBYTECOUNTS, &counts)) {
    f.Fail("TIFF page without strip/tile offsets" + where);
  }
  for (std::uint32_t s = 0; s < n; ++s) {
    if (offsets[s] + counts[s] > static_cast<std::uint64_t>(file_size)) {
      f.Fail("truncated TIFF: " + std::string(tiled ? "tile " : "strip ") + std::to_string(s) + where +
             " ends at byte " + std::to_string(offsets[s] + counts[s]) + ", file has " + std::to_string(file_size));
    }
  }
  // Voxel size from an ImageJ description (unit=...) and XResolution (pixels per unit).
  char* desc = nullptr;
  float xres = 0.0f;
  if (TIFFGetField(t, TIFFTAG_IMAGEDESCRIPTION, &desc) && desc != nullptr && TIFFGetField(t, TIFFTAG_XRESOLUTION, &xres) &&
      xres > 0.0f) {
    std::istringstream is(desc);
    std::string line;
    while (std::getline(is, line)) {
      if (line.rfind("unit=", 0) == 0) {
        const double scale = UnitToMetres(line.substr(5));
        if (scale > 0.0) p.voxel_size_m = scale / static_cast<double>(xres);
      }
    }
  }
  return p;
}

void CheckSame(const std::string& path, const PageInfo& a, const PageInfo& b, const std::string& where) {
  if (a.width != b.width || a.height != b.height || a.dtype != b.dtype) {
    throw FileError(path, "slice " + where + " is " + std::to_string(b.width) + "x" + std::to_string(b.height) + " " +
                              DTypeName(b.dtype) + ", the first is " + std::to_string(a.width) + "x" +
                              std::to_string(a.height) + " " + DTypeName(a.dtype));
  }
}

// Reads the current directory's pixels into `dst` (width*height samples, host order).
void ReadPagePixels(const TiffFile& f, const PageInfo& p, unsigned char* dst, std::int64_t page) {
  TIFF* t = f.get();
  const std::size_t elem = DTypeSize(p.dtype);
  const std::size_t row_bytes = p.width * elem;
  const std::string where = " (page " + std::to_string(page) + ")";
  if (TIFFIsTiled(t)) {
    std::uint32_t tw = 0, th = 0;
    TIFFGetField(t, TIFFTAG_TILEWIDTH, &tw);
    TIFFGetField(t, TIFFTAG_TILELENGTH, &th);
    std::vector<unsigned char> buf(static_cast<std::size_t>(TIFFTileSize(t)));
    for (std::uint32_t y = 0; y < p.height; y += th) {
      for (std::uint32_t x = 0; x < p.width; x += tw) {
        if (TIFFReadTile(t, buf.data(), x, y, 0, 0) < 0) f.Fail("cannot read TIFF tile" + where);
        const std::uint32_t w = std::min(tw, p.width - x), h = std::min(th, p.height - y);
        for (std::uint32_t r = 0; r < h; ++r) {
          std::copy_n(buf.data() + r * tw * elem, w * elem, dst + (y + r) * row_bytes + x * elem);
        }
      }
    }
    return;
  }
  std::uint32_t rows_per_strip = p.height;
  TIFFGetFieldDefaulted(t, TIFFTAG_ROWSPERSTRIP, &rows_per_strip);
  rows_per_strip = std::min(std::max<std::uint32_t>(rows_per_strip, 1), p.height);
  const std::uint32_t strips = TIFFNumberOfStrips(t);
  for (std::uint32_t s = 0; s < strips; ++s) {
    const std::uint32_t y0 = s * rows_per_strip;
    if (y0 >= p.height) break;
    const std::uint32_t rows = std::min(rows_per_strip, p.height - y0);
    const tmsize_t want = static_cast<tmsize_t>(rows * row_bytes);
    if (TIFFReadEncodedStrip(t, s, dst + y0 * row_bytes, want) < want) {
      f.Fail("truncated or corrupt TIFF strip " + std::to_string(s) + where);
    }
  }
}

}  // namespace

Source ProbeTiff(const std::string& path) {
  const std::int64_t size = FileSize(path);
  TiffFile f(path, "rm");
  const PageInfo first = ReadPage(f, 0, size);
  std::int64_t pages = 1;
  while (!TIFFLastDirectory(f.get())) {
    if (!TIFFReadDirectory(f.get())) f.Fail("truncated or corrupt TIFF: cannot read page " + std::to_string(pages));
    CheckSame(path, first, ReadPage(f, pages, size), "page " + std::to_string(pages));
    ++pages;
  }
  Source src;
  src.info.shape = Shape3{first.width, first.height, pages};
  src.info.dtype = first.dtype;
  src.info.voxel_size_m = first.voxel_size_m;
  src.info.voxel_size_from_file = first.voxel_size_m > 0.0;
  return src;
}

Source ProbeTiffFolder(const std::string& folder, const std::vector<std::string>& files) {
  if (files.empty()) throw FileError(folder, "folder has no TIFF slices");
  PageInfo first;
  for (std::size_t k = 0; k < files.size(); ++k) {
    const std::int64_t size = FileSize(files[k]);
    if (size == 0) throw FileError(files[k], "empty file (slice " + std::to_string(k) + " of folder " + folder + ")");
    TiffFile f(files[k], "rm");
    const PageInfo p = ReadPage(f, 0, size);
    if (!TIFFLastDirectory(f.get())) {
      throw FileError(files[k], "has several pages; a slice folder must hold single-page TIFFs");
    }
    if (k == 0) first = p;
    else CheckSame(folder, first, p, files[k]);
  }
  Source src;
  src.info.shape = Shape3{first.width, first.height, static_cast<std::int64_t>(files.size())};
  src.info.dtype = first.dtype;
  src.info.voxel_size_m = first.voxel_size_m;
  src.info.voxel_size_from_file = first.voxel_size_m > 0.0;
  src.info.files = files;
  return src;
}

void ReadTiffSlab(const Source& src, std::int64_t z0, std::int64_t z1, AnyVolume& out) {
  const Shape3& shape = src.info.shape;
  PageInfo p;
  p.width = static_cast<std::uint32_t>(shape.nx);
  p.height = static_cast<std::uint32_t>(shape.ny);
  p.dtype = src.info.dtype;
  const std::size_t slice_bytes = static_cast<std::size_t>(shape.nx * shape.ny) * DTypeSize(p.dtype);
  unsigned char* dst = VolumeBytes(out);
  if (src.info.format == "tiff-folder") {
    for (std::int64_t z = z0; z < z1; ++z) {
      TiffFile f(src.info.files[static_cast<std::size_t>(z)], "rm");
      CheckSame(src.info.path, p, ReadPage(f, 0, FileSize(src.info.files[static_cast<std::size_t>(z)])),
                src.info.files[static_cast<std::size_t>(z)]);
      ReadPagePixels(f, p, dst + (z - z0) * slice_bytes, 0);
    }
    return;
  }
  TiffFile f(src.info.path, "rm");
  if (!TIFFSetDirectory(f.get(), static_cast<tdir_t>(z0))) f.Fail("cannot seek to page " + std::to_string(z0));
  for (std::int64_t z = z0; z < z1; ++z) {
    if (z > z0 && !TIFFReadDirectory(f.get())) f.Fail("truncated TIFF: cannot read page " + std::to_string(z));
    ReadPagePixels(f, p, dst + (z - z0) * slice_bytes, z);
  }
}

void WriteTiff(const AnyVolume& v, const std::string& path) {
  const Shape3& shape = ShapeOfAny(v);
  const DType dtype = DTypeOfAny(v);
  const std::size_t elem = DTypeSize(dtype);
  const std::size_t slice_bytes = static_cast<std::size_t>(shape.nx * shape.ny) * elem;
  const bool big = static_cast<double>(slice_bytes) * static_cast<double>(shape.nz) > 3.9e9;
  TiffFile f(path, big ? "w8" : "w");
  TIFF* t = f.get();
  const double vs = VoxelSizeOfAny(v);
  std::ostringstream desc;
  desc << "ImageJ=1.11a\nimages=" << shape.nz << "\nslices=" << shape.nz << "\nunit=micron\nspacing="
       << vs * 1e6 << "\nloop=false\n";
  const std::string desc_text = desc.str();
  const auto rows_per_strip =
      static_cast<std::uint32_t>(std::max<std::size_t>(1, std::min<std::size_t>(shape.ny, 65536 / (shape.nx * elem) + 1)));
  const unsigned char* src = VolumeBytes(v);
  for (std::int64_t z = 0; z < shape.nz; ++z) {
    TIFFSetField(t, TIFFTAG_IMAGEWIDTH, static_cast<std::uint32_t>(shape.nx));
    TIFFSetField(t, TIFFTAG_IMAGELENGTH, static_cast<std::uint32_t>(shape.ny));
    TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, static_cast<std::uint16_t>(8 * elem));
    TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, static_cast<std::uint16_t>(1));
    TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, dtype == DType::kFloat32 ? SAMPLEFORMAT_IEEEFP : SAMPLEFORMAT_UINT);
    TIFFSetField(t, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
    TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
    TIFFSetField(t, TIFFTAG_COMPRESSION, COMPRESSION_NONE);
    TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, rows_per_strip);
    if (vs > 0.0 && vs < 1.0) {
      TIFFSetField(t, TIFFTAG_XRESOLUTION, static_cast<float>(1.0 / (vs * 1e6)));
      TIFFSetField(t, TIFFTAG_YRESOLUTION, static_cast<float>(1.0 / (vs * 1e6)));
      TIFFSetField(t, TIFFTAG_RESOLUTIONUNIT, RESUNIT_NONE);
      if (z == 0) TIFFSetField(t, TIFFTAG_IMAGEDESCRIPTION, desc_text.c_str());
    }
    if (shape.nz > 1) {
      TIFFSetField(t, TIFFTAG_SUBFILETYPE, FILETYPE_PAGE);
      TIFFSetField(t, TIFFTAG_PAGENUMBER, static_cast<std::uint16_t>(std::min<std::int64_t>(z, 65535)),
                   static_cast<std::uint16_t>(std::min<std::int64_t>(shape.nz, 65535)));
    }
    const unsigned char* slice = src + z * slice_bytes;
    for (std::uint32_t y = 0; y < shape.ny; y += rows_per_strip) {
      const std::uint32_t rows = std::min<std::uint32_t>(rows_per_strip, static_cast<std::uint32_t>(shape.ny) - y);
      const tmsize_t n = static_cast<tmsize_t>(rows * shape.nx * elem);
      if (TIFFWriteEncodedStrip(t, y / rows_per_strip, const_cast<unsigned char*>(slice + y * shape.nx * elem), n) != n) {
        f.Fail("cannot write TIFF strip (disk full?)");
      }
    }
    if (!TIFFWriteDirectory(t)) f.Fail("cannot write TIFF page " + std::to_string(z));
  }
}

}  // namespace tomosinter::io_internal
