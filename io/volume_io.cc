#include "io/volume_io.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <zlib.h>

#include "core/log.h"
#include "io/internal/formats.h"

namespace tomosinter {

namespace fs = std::filesystem;
using io_internal::Source;

void ReadOptions::Check() const {
  if (voxel_size_m) {
    CheckOption(*voxel_size_m > 0.0 && *voxel_size_m < 1.0, "ReadOptions::voxel_size_m", *voxel_size_m,
                "0 < voxel size < 1 m");
  }
  if (raw_shape) {
    CheckOption(raw_shape->nx > 0 && raw_shape->ny > 0 && raw_shape->nz > 0, "ReadOptions::raw_shape",
                raw_shape->ToString(), "all extents > 0");
  }
  CheckOption(raw_byte_order == "little" || raw_byte_order == "big", "ReadOptions::raw_byte_order",
              raw_byte_order, "little or big");
  CheckOption(raw_header_bytes >= 0, "ReadOptions::raw_header_bytes", raw_header_bytes, ">= 0");
  static const std::vector<std::string> kFormats = {"",     "tiff", "tiff-folder", "edf", "edf-folder",
                                                    "raw",  "vol",  "hdf5",        "nrrd", "mha"};
  CheckOption(std::find(kFormats.begin(), kFormats.end(), format) != kFormats.end(),
              "ReadOptions::format", format,
              "empty or one of tiff, tiff-folder, edf, edf-folder, raw, vol, hdf5, nrrd, mha");
}

void WriteOptions::Check() const {
  CheckOption(format.empty() || format == "tiff" || format == "raw" || format == "vol" || format == "hdf5",
              "WriteOptions::format", format, "empty or one of tiff, raw, vol, hdf5");
  CheckOption(!dataset.empty() && dataset[0] == '/', "WriteOptions::dataset", dataset,
              "an absolute HDF5 path (starts with /)");
  CheckOption(gzip_level >= 0 && gzip_level <= 9, "WriteOptions::gzip_level", gzip_level, "0..9");
  CheckOption(chunk_edge >= 1, "WriteOptions::chunk_edge", chunk_edge, ">= 1");
}

std::pair<std::string, std::string> SplitHdf5Spec(const std::string& spec) {
  // The last ":/" whose left part is an existing file splits file and dataset.
  for (std::size_t pos = spec.rfind(":/"); pos != std::string::npos && pos > 0;
       pos = spec.rfind(":/", pos - 1)) {
    std::error_code ec;
    const std::string file = spec.substr(0, pos);
    if (fs::is_regular_file(file, ec)) return {file, spec.substr(pos + 1)};
    if (pos == 0) break;
  }
  return {spec, ""};
}

Shape3 ParseShape(const std::string& text) {
  std::string t = text;
  std::replace(t.begin(), t.end(), 'x', ',');
  std::replace(t.begin(), t.end(), 'X', ',');
  std::istringstream is(t);
  std::vector<std::int64_t> v;
  std::string item;
  while (std::getline(is, item, ',')) {
    item = io_internal::Trim(item);
    std::size_t used = 0;
    long long n = 0;
    try {
      n = std::stoll(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    CheckOption(used == item.size() && !item.empty(), "raw shape", text, "X,Y,Z with integers > 0");
    v.push_back(n);
  }
  CheckOption(v.size() == 3 && v[0] > 0 && v[1] > 0 && v[2] > 0, "raw shape", text,
              "X,Y,Z with integers > 0");
  return Shape3{v[0], v[1], v[2]};
}

namespace io_internal {

AnyVolume MakeVolume(DType dtype, const Shape3& shape) {
  switch (dtype) {
    case DType::kUInt8: return VolumeU8(shape);
    case DType::kUInt16: return VolumeU16(shape);
    case DType::kFloat32: return VolumeF32(shape);
  }
  return VolumeU8(shape);
}

unsigned char* VolumeBytes(AnyVolume& v) {
  return std::visit([](auto& vol) { return reinterpret_cast<unsigned char*>(vol.data()); }, v);
}
const unsigned char* VolumeBytes(const AnyVolume& v) {
  return std::visit([](const auto& vol) { return reinterpret_cast<const unsigned char*>(vol.data()); }, v);
}

void SwapBytes(unsigned char* data, std::size_t count, std::size_t elem_size) {
  if (elem_size <= 1) return;
  for (std::size_t i = 0; i < count; ++i) std::reverse(data + i * elem_size, data + (i + 1) * elem_size);
}

bool HostIsBigEndian() {
  const std::uint16_t one = 1;
  unsigned char b = 0;
  std::memcpy(&b, &one, 1);
  return b == 0;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::string Extension(const std::string& path) { return Lower(fs::path(path).extension().string()); }

bool NaturalLess(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    const bool da = std::isdigit(static_cast<unsigned char>(a[i])) != 0;
    const bool db = std::isdigit(static_cast<unsigned char>(b[j])) != 0;
    if (da && db) {
      std::size_t ie = i, je = j;
      while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
      while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
      std::string na = a.substr(i, ie - i), nb = b.substr(j, je - j);
      na.erase(0, std::min(na.find_first_not_of('0'), na.size()));
      nb.erase(0, std::min(nb.find_first_not_of('0'), nb.size()));
      if (na.size() != nb.size()) return na.size() < nb.size();
      if (na != nb) return na < nb;
      i = ie;
      j = je;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  if ((a.size() - i) != (b.size() - j)) return a.size() - i < b.size() - j;
  return a < b;  // same natural key ("a01" vs "a1"): fall back to plain order
}

std::vector<std::string> NaturalSortedFiles(const std::string& folder,
                                            const std::vector<std::string>& extensions) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    if (!entry.is_regular_file(ec)) continue;
    const std::string name = entry.path().filename().string();
    if (name.empty() || name[0] == '.') continue;
    const std::string ext = Extension(name);
    if (std::find(extensions.begin(), extensions.end(), ext) != extensions.end()) names.push_back(name);
  }
  if (ec) throw FileError(folder, "cannot list folder: " + ec.message());
  std::sort(names.begin(), names.end(), NaturalLess);
  std::vector<std::string> files;
  for (const auto& n : names) files.push_back((fs::path(folder) / n).string());
  return files;
}

std::int64_t FileSize(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw FileError(path, "no such file");
  const auto n = fs::file_size(path, ec);
  if (ec) throw FileError(path, "cannot stat: " + ec.message());
  return static_cast<std::int64_t>(n);
}

void ReadContiguousSlab(const std::string& file, std::int64_t offset, bool big_endian,
                        Compression compression, DType dtype, const Shape3& shape, std::int64_t z0,
                        std::int64_t z1, AnyVolume& out) {
  const std::size_t elem = DTypeSize(dtype);
  const std::int64_t slice_bytes = shape.nx * shape.ny * static_cast<std::int64_t>(elem);
  const std::int64_t want = slice_bytes * (z1 - z0);
  unsigned char* dst = VolumeBytes(out);
  if (compression == Compression::kNone) {
    const std::int64_t need = offset + slice_bytes * shape.nz;
    const std::int64_t have = FileSize(file);
    if (have < need) {
      throw FileError(file, "truncated: shape " + shape.ToString() + " " + DTypeName(dtype) + " needs " +
                                std::to_string(need) + " bytes, file has " + std::to_string(have));
    }
    std::ifstream in(file, std::ios::binary);
    if (!in) throw FileError(file, "cannot open for reading");
    in.seekg(offset + slice_bytes * z0);
    in.read(reinterpret_cast<char*>(dst), want);
    if (in.gcount() != want) throw FileError(file, "read failed (file truncated?)");
  } else {
    // zlib or gzip stream (inflateInit2 with 32 + MAX_WBITS detects the header); decompressed in
    // order, slices before z0 are inflated and dropped.
    std::ifstream in(file, std::ios::binary);
    if (!in) throw FileError(file, "cannot open for reading");
    in.seekg(offset);
    std::vector<unsigned char> comp((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    z_stream zs{};
    if (inflateInit2(&zs, 32 + MAX_WBITS) != Z_OK) throw FileError(file, "zlib initialisation failed");
    zs.next_in = comp.data();
    zs.avail_in = static_cast<uInt>(comp.size());
    auto inflate_into = [&zs](unsigned char* buf, std::int64_t n) {
      while (n > 0) {
        const auto step = static_cast<uInt>(std::min<std::int64_t>(n, 1 << 30));
        zs.next_out = buf;
        zs.avail_out = step;
        while (zs.avail_out > 0) {
          const int rc = inflate(&zs, Z_NO_FLUSH);
          if (rc == Z_STREAM_END && zs.avail_out > 0) return false;
          if (rc != Z_OK && rc != Z_STREAM_END) return false;
        }
        buf += step;
        n -= step;
      }
      return true;
    };
    bool ok = true;
    std::vector<unsigned char> skip(static_cast<std::size_t>(std::min<std::int64_t>(slice_bytes, 1 << 26)));
    for (std::int64_t left = slice_bytes * z0; ok && left > 0;) {
      const std::int64_t n = std::min<std::int64_t>(left, static_cast<std::int64_t>(skip.size()));
      ok = inflate_into(skip.data(), n);
      left -= n;
    }
    ok = ok && inflate_into(dst, want);
    inflateEnd(&zs);
    if (!ok) {
      throw FileError(file, "compressed data truncated or corrupt (shape " + shape.ToString() + " " +
                                DTypeName(dtype) + ")");
    }
  }
  if (big_endian != HostIsBigEndian()) SwapBytes(dst, static_cast<std::size_t>(want) / elem, elem);
}

}  // namespace io_internal

namespace {

std::string DetectFormat(const std::string& path, const ReadOptions& options) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    const auto tif = io_internal::NaturalSortedFiles(path, {".tif", ".tiff"});
    const auto edf = io_internal::NaturalSortedFiles(path, {".edf"});
    if (!tif.empty() && !edf.empty()) {
      throw FileError(path, "folder holds both TIFF and EDF slices; give ReadOptions::format");
    }
    if (!tif.empty()) return "tiff-folder";
    if (!edf.empty()) return "edf-folder";
    throw FileError(path, "folder has no .tif/.tiff or .edf slice files");
  }
  const std::string ext = io_internal::Extension(path);
  if (ext == ".tif" || ext == ".tiff") return "tiff";
  if (ext == ".edf") return "edf";
  if (ext == ".vol") return "vol";
  if (ext == ".raw" || ext == ".bin" || ext == ".dat") return "raw";
  if (ext == ".h5" || ext == ".hdf5" || ext == ".hdf" || ext == ".nxs" || ext == ".nx" || ext == ".cxi") {
    return "hdf5";
  }
  if (ext == ".nrrd" || ext == ".nhdr") return "nrrd";
  if (ext == ".mha" || ext == ".mhd") return "mha";
  // Sniff the magic bytes.
  std::ifstream in(path, std::ios::binary);
  char magic[16] = {};
  in.read(magic, sizeof(magic));
  const std::string head(magic, static_cast<std::size_t>(in.gcount()));
  if (head.rfind("II*", 0) == 0 || head.rfind("MM", 0) == 0) return "tiff";
  if (head.rfind("\x89HDF", 0) == 0) return "hdf5";
  if (head.rfind("NRRD", 0) == 0) return "nrrd";
  if (head.rfind("ObjectType", 0) == 0 || head.rfind("NDims", 0) == 0) return "mha";
  if (!head.empty() && head[0] == '{') return "edf";
  if (options.raw_shape) return "raw";
  throw FileError(path, "unknown volume format (extension '" + ext +
                            "'); give ReadOptions::format or raw shape and dtype");
}

Source Probe(const std::string& spec, const ReadOptions& options) {
  options.Check();
  if (spec.empty()) throw OptionError("volume spec = ''. Violated constraint: a file or folder path");
  auto [path, dataset] = SplitHdf5Spec(spec);
  std::error_code ec;
  if (!fs::exists(path, ec)) throw FileError(path, "no such file or folder");
  const bool is_dir = fs::is_directory(path, ec);
  if (!is_dir && fs::file_size(path, ec) == 0) throw FileError(path, "empty file");
  const std::string format = !dataset.empty() ? "hdf5" : (options.format.empty() ? DetectFormat(path, options) : options.format);
  Source src;
  if (format == "tiff") src = io_internal::ProbeTiff(path);
  else if (format == "tiff-folder") src = io_internal::ProbeTiffFolder(path, io_internal::NaturalSortedFiles(path, {".tif", ".tiff"}));
  else if (format == "edf") src = io_internal::ProbeEdf(path);
  else if (format == "edf-folder") src = io_internal::ProbeEdfFolder(path, io_internal::NaturalSortedFiles(path, {".edf"}));
  else if (format == "raw") src = io_internal::ProbeRaw(path, options);
  else if (format == "vol") src = io_internal::ProbeVol(path, options);
  else if (format == "hdf5") src = io_internal::ProbeHdf5(path, dataset);
  else if (format == "nrrd") src = io_internal::ProbeNrrd(path);
  else if (format == "mha") src = io_internal::ProbeMeta(path);
  else throw OptionError("ReadOptions::format = " + format + ". Violated constraint: a known format");
  src.info.path = path;
  src.info.format = format;
  if (src.info.files.empty()) src.info.files = {path};
  src.info.num_files = static_cast<std::int64_t>(src.info.files.size());
  if (src.info.shape.Empty()) throw FileError(path, "volume has no voxels (shape " + src.info.shape.ToString() + ")");
  auto& vs = src.info.voxel_size_m;
  if (src.info.voxel_size_from_file) {
    if (!(vs > 0.0 && vs < 1.0)) {
      throw FileError(path, "voxel size in the file = " + internal::ToString(vs) + " m. Violated constraint: 0 < v < 1 m");
    }
    if (options.voxel_size_m && std::abs(*options.voxel_size_m - vs) > 1e-6 * vs) {
      LogWarn(path + ": voxel size " + internal::ToString(vs) + " m from the file overrides the option " +
              internal::ToString(*options.voxel_size_m) + " m");
    }
  } else {
    vs = options.voxel_size_m.value_or(0.0);
  }
  return src;
}

AnyVolume ReadSlab(const Source& src, std::int64_t z0, std::int64_t z1, const ReadOptions& options) {
  const auto& info = src.info;
  if (!(z0 >= 0 && z0 < z1 && z1 <= info.shape.nz)) {
    throw OptionError("volume region z = [" + std::to_string(z0) + ", " + std::to_string(z1) +
                      "). Violated constraint: 0 <= z0 < z1 <= nz = " + std::to_string(info.shape.nz) +
                      " (" + info.path + ")");
  }
  if (info.voxel_size_m <= 0.0 && !options.allow_unknown_voxel_size) {
    throw FileError(info.path, "the file carries no voxel size; give one (ReadOptions::voxel_size_m, --voxel-size)");
  }
  AnyVolume out = io_internal::MakeVolume(info.dtype, Shape3{info.shape.nx, info.shape.ny, z1 - z0});
  const std::string& f = info.format;
  if (f == "tiff" || f == "tiff-folder") io_internal::ReadTiffSlab(src, z0, z1, out);
  else if (f == "edf" || f == "edf-folder") io_internal::ReadEdfSlab(src, z0, z1, out);
  else if (f == "hdf5") io_internal::ReadHdf5Slab(src, z0, z1, out);
  else {
    io_internal::ReadContiguousSlab(src.data_file, src.data_offset, src.big_endian, src.compression, info.dtype,
                                    info.shape, z0, z1, out);
  }
  std::visit(
      [&](auto& vol) {
        if (info.voxel_size_m > 0.0) vol.set_voxel_size_m(info.voxel_size_m);
        vol.set_origin_m(info.origin_m + Vec3(0.0, 0.0, static_cast<double>(z0) * vol.voxel_size_m()));
      },
      out);
  return out;
}

}  // namespace

VolumeInfo ProbeVolume(const std::string& spec, const ReadOptions& options) {
  return Probe(spec, options).info;
}

AnyVolume ReadVolume(const std::string& spec, const ReadOptions& options) {
  const Source src = Probe(spec, options);
  return ReadSlab(src, 0, src.info.shape.nz, options);
}

AnyVolume ReadVolumeRegion(const std::string& spec, std::int64_t z0, std::int64_t z1,
                           const ReadOptions& options) {
  const Source src = Probe(spec, options);
  return ReadSlab(src, z0, z1, options);
}

struct VolumeReader::Impl {
  Source src;
  ReadOptions options;
};

VolumeReader::VolumeReader(const std::string& spec, const ReadOptions& options)
    : impl_(std::make_unique<Impl>(Impl{Probe(spec, options), options})) {}
VolumeReader::~VolumeReader() = default;
VolumeReader::VolumeReader(VolumeReader&&) noexcept = default;
VolumeReader& VolumeReader::operator=(VolumeReader&&) noexcept = default;
const VolumeInfo& VolumeReader::info() const { return impl_->src.info; }
AnyVolume VolumeReader::Read(std::int64_t z0, std::int64_t z1) const {
  return ReadSlab(impl_->src, z0, z1, impl_->options);
}

void WriteVolume(const AnyVolume& volume, const std::string& spec, const WriteOptions& options) {
  options.Check();
  if (ShapeOfAny(volume).Empty()) throw InputError(spec + ": cannot write an empty volume");
  std::string path = spec, dataset;
  if (const auto pos = spec.rfind(":/"); pos != std::string::npos && pos > 0) {
    const std::string ext = io_internal::Extension(spec.substr(0, pos));
    if (ext == ".h5" || ext == ".hdf5" || ext == ".hdf" || ext == ".nxs") {
      path = spec.substr(0, pos);
      dataset = spec.substr(pos + 1);
    }
  }
  std::string format = options.format;
  if (format.empty()) {
    const std::string ext = io_internal::Extension(path);
    if (!dataset.empty() || ext == ".h5" || ext == ".hdf5" || ext == ".hdf" || ext == ".nxs") format = "hdf5";
    else if (ext == ".tif" || ext == ".tiff") format = "tiff";
    else if (ext == ".raw" || ext == ".bin") format = "raw";
    else if (ext == ".vol") format = "vol";
    else throw FileError(path, "cannot tell the output format from extension '" + ext + "'; give WriteOptions::format");
  }
  if (format == "tiff") io_internal::WriteTiff(volume, path);
  else if (format == "raw") io_internal::WriteRaw(volume, path);
  else if (format == "vol") io_internal::WriteVol(volume, path);
  else io_internal::WriteHdf5(volume, path, dataset.empty() ? options.dataset : dataset, options);
}

}  // namespace tomosinter
