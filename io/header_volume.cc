// Text-header volume formats: NRRD (.nrrd attached or .nhdr detached; raw and gzip encodings) and
// MetaImage (.mha attached, .mhd + data file; raw or zlib CompressedData). Spacings in millimetres
// (MetaImage always; NRRD unless "space units" says otherwise) are converted to metres.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "io/internal/formats.h"

namespace tomosinter::io_internal {
namespace {

std::vector<double> ParseNumbers(std::string text) {
  for (char& c : text) {
    if (c == '(' || c == ')' || c == ',') c = ' ';
  }
  std::istringstream is(text);
  std::vector<double> v;
  std::string tok;
  while (is >> tok) {
    try {
      v.push_back(std::stod(tok));
    } catch (const std::exception&) {
      v.push_back(std::nan(""));  // "none", "nan"
    }
  }
  return v;
}

double UnitScale(const std::string& path, std::string unit) {
  unit = Lower(Trim(unit));
  unit.erase(std::remove(unit.begin(), unit.end(), '"'), unit.end());
  if (unit.empty() || unit == "mm") return 1e-3;
  if (unit == "um" || unit == "micron" || unit == "\xc2\xb5m") return 1e-6;
  if (unit == "nm") return 1e-9;
  if (unit == "cm") return 1e-2;
  if (unit == "m") return 1.0;
  throw FileError(path, "unknown space unit '" + unit + "'");
}

// Sets voxel size from three spacings (in metres): they must agree (cubic voxels).
void SetSpacing(const std::string& path, const std::vector<double>& s_m, Source& src) {
  if (s_m.size() < 2 || !std::isfinite(s_m[0]) || s_m[0] <= 0.0) return;
  for (double s : s_m) {
    if (std::isfinite(s) && std::abs(s - s_m[0]) > 1e-6 * s_m[0]) {
      throw FileError(path, "non-cubic voxels (spacings " + internal::ToString(s_m[0]) + ", " + internal::ToString(s) +
                                " m) are not supported");
    }
  }
  src.info.voxel_size_m = s_m[0];
  src.info.voxel_size_from_file = true;
}

Shape3 ShapeFrom(const std::string& path, const std::vector<double>& sizes, const std::string& key) {
  if (sizes.size() < 2 || sizes.size() > 3) {
    throw FileError(path, key + " has " + std::to_string(sizes.size()) + " entries; expected 2 or 3");
  }
  for (double s : sizes) {
    if (!(s >= 1.0) || s != std::floor(s)) throw FileError(path, key + " entries must be integers >= 1");
  }
  return Shape3{static_cast<std::int64_t>(sizes[0]), static_cast<std::int64_t>(sizes[1]),
                sizes.size() == 3 ? static_cast<std::int64_t>(sizes[2]) : 1};
}

// The header text up to (and the offset just after) the first empty line, or the whole prefix.
std::string ReadHead(const std::string& path, std::size_t max_bytes = 1 << 20) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw FileError(path, "cannot open for reading");
  std::string head(max_bytes, '\0');
  in.read(head.data(), static_cast<std::streamsize>(max_bytes));
  head.resize(static_cast<std::size_t>(in.gcount()));
  return head;
}

std::string RelativeTo(const std::string& header_path, const std::string& file) {
  const std::filesystem::path p(file);
  if (p.is_absolute()) return file;
  return (std::filesystem::path(header_path).parent_path() / p).string();
}

}  // namespace

Source ProbeNrrd(const std::string& path) {
  const std::string head = ReadHead(path);
  if (head.rfind("NRRD", 0) != 0) throw FileError(path, "not a NRRD file (no NRRD magic)");
  std::map<std::string, std::string> kv;
  std::size_t pos = head.find('\n') + 1, data_offset = std::string::npos;
  while (pos < head.size()) {
    std::size_t end = head.find('\n', pos);
    if (end == std::string::npos) end = head.size();
    std::string line = head.substr(pos, end - pos);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    pos = end + 1;
    if (line.empty()) {
      data_offset = pos;
      break;
    }
    if (line[0] == '#' || line.find(":=") != std::string::npos) continue;
    const auto colon = line.find(": ");
    if (colon != std::string::npos) kv[Lower(Trim(line.substr(0, colon)))] = Trim(line.substr(colon + 2));
  }
  Source src;
  const std::string type = Lower(kv["type"]);
  if (type == "uchar" || type == "unsigned char" || type == "uint8" || type == "uint8_t") {
    src.info.dtype = DType::kUInt8;
  } else if (type == "ushort" || type == "unsigned short" || type == "unsigned short int" || type == "uint16" ||
             type == "uint16_t") {
    src.info.dtype = DType::kUInt16;
  } else if (type == "float") {
    src.info.dtype = DType::kFloat32;
  } else {
    throw FileError(path, "unsupported NRRD type '" + kv["type"] + "'; supported: uint8, uint16, float");
  }
  const auto dim = ParseNumbers(kv["dimension"]);
  if (dim.size() != 1 || (dim[0] != 2.0 && dim[0] != 3.0)) {
    throw FileError(path, "NRRD dimension = '" + kv["dimension"] + "'. Violated constraint: 2 or 3");
  }
  src.info.shape = ShapeFrom(path, ParseNumbers(kv["sizes"]), "NRRD sizes");
  const std::string enc = Lower(kv["encoding"]);
  if (enc == "raw") {
    src.compression = Compression::kNone;
  } else if (enc == "gzip" || enc == "gz") {
    src.compression = Compression::kZlib;
  } else {
    throw FileError(path, "unsupported NRRD encoding '" + kv["encoding"] + "'; supported: raw, gzip");
  }
  src.big_endian = Lower(kv["endian"]) == "big";
  // Units: "space units" where given, else millimetres (the ITK / 3D Slicer convention).
  std::vector<double> scale(3, 1e-3);
  if (kv.count("space units")) {
    std::istringstream is(kv["space units"]);
    std::string u;
    for (int k = 0; k < 3 && is >> u; ++k) scale[static_cast<std::size_t>(k)] = UnitScale(path, u);
  }
  std::vector<double> spacing;
  if (kv.count("spacings")) {
    spacing = ParseNumbers(kv["spacings"]);
  } else if (kv.count("space directions")) {
    const auto d = ParseNumbers(kv["space directions"]);
    for (std::size_t k = 0; k + 2 < d.size(); k += 3) spacing.push_back(std::hypot(d[k], d[k + 1], d[k + 2]));
  }
  for (std::size_t k = 0; k < spacing.size() && k < 3; ++k) spacing[k] *= scale[k];
  SetSpacing(path, spacing, src);
  if (kv.count("space origin")) {
    const auto o = ParseNumbers(kv["space origin"]);
    if (o.size() == 3) src.info.origin_m = Vec3(o[0] * scale[0], o[1] * scale[1], o[2] * scale[2]);
  }
  std::string data_file = kv.count("data file") ? kv["data file"] : kv["datafile"];
  std::int64_t skip = 0;
  if (kv.count("byte skip")) skip = static_cast<std::int64_t>(ParseNumbers(kv["byte skip"]).at(0));
  if (!data_file.empty()) {
    if (data_file.rfind("LIST", 0) == 0 || data_file.find('%') != std::string::npos) {
      throw FileError(path, "NRRD multi-file 'data file' lists are not supported");
    }
    src.data_file = RelativeTo(path, data_file);
    src.data_offset = 0;
  } else {
    if (data_offset == std::string::npos) throw FileError(path, "NRRD header without the empty line before the data");
    src.data_file = path;
    src.data_offset = static_cast<std::int64_t>(data_offset);
  }
  const std::int64_t bytes = src.info.shape.NumVoxels() * static_cast<std::int64_t>(DTypeSize(src.info.dtype));
  if (skip == -1 && src.compression == Compression::kNone) {
    src.data_offset = FileSize(src.data_file) - bytes;
  } else {
    src.data_offset += skip;
  }
  FileSize(src.data_file);  // throws if the data file is missing
  return src;
}

Source ProbeMeta(const std::string& path) {
  const std::string head = ReadHead(path);
  std::map<std::string, std::string> kv;
  std::size_t pos = 0, data_offset = std::string::npos;
  while (pos < head.size()) {
    std::size_t end = head.find('\n', pos);
    if (end == std::string::npos) end = head.size();
    std::string line = head.substr(pos, end - pos);
    pos = end + 1;
    const auto eq = line.find('=');
    if (eq == std::string::npos) {
      if (Trim(line).empty()) continue;
      throw FileError(path, "not a MetaImage header (line without '=')");
    }
    const std::string key = Trim(line.substr(0, eq));
    kv[key] = Trim(line.substr(eq + 1));
    if (key == "ElementDataFile") {
      data_offset = pos;
      break;
    }
  }
  if (data_offset == std::string::npos) throw FileError(path, "MetaImage header without ElementDataFile");
  Source src;
  const auto ndims = ParseNumbers(kv["NDims"]);
  if (ndims.size() != 1 || (ndims[0] != 2.0 && ndims[0] != 3.0)) {
    throw FileError(path, "MetaImage NDims = '" + kv["NDims"] + "'. Violated constraint: 2 or 3");
  }
  src.info.shape = ShapeFrom(path, ParseNumbers(kv["DimSize"]), "DimSize");
  const std::string type = kv["ElementType"];
  if (type == "MET_UCHAR") src.info.dtype = DType::kUInt8;
  else if (type == "MET_USHORT") src.info.dtype = DType::kUInt16;
  else if (type == "MET_FLOAT") src.info.dtype = DType::kFloat32;
  else throw FileError(path, "unsupported MetaImage ElementType '" + type + "'; supported: MET_UCHAR, MET_USHORT, MET_FLOAT");
  if (kv.count("ElementNumberOfChannels") && ParseNumbers(kv["ElementNumberOfChannels"]) != std::vector<double>{1.0}) {
    throw FileError(path, "multi-channel MetaImage not supported");
  }
  auto spacing = ParseNumbers(kv.count("ElementSpacing") ? kv["ElementSpacing"] : kv["ElementSize"]);
  for (double& s : spacing) s *= 1e-3;  // mm -> m
  SetSpacing(path, spacing, src);
  for (const char* key : {"Offset", "Position", "Origin"}) {
    const auto o = ParseNumbers(kv[key]);
    if (o.size() == 3) {
      src.info.origin_m = 1e-3 * Vec3(o[0], o[1], o[2]);
      break;
    }
  }
  auto is_true = [&](const std::string& key) { return Lower(kv[key]) == "true" || kv[key] == "1"; };
  src.big_endian = is_true("BinaryDataByteOrderMSB") || is_true("ElementByteOrderMSB");
  src.compression = is_true("CompressedData") ? Compression::kZlib : Compression::kNone;
  const std::string file = kv["ElementDataFile"];
  if (file == "LIST" || file.find('%') != std::string::npos) {
    throw FileError(path, "MetaImage ElementDataFile lists are not supported");
  }
  const std::int64_t bytes = src.info.shape.NumVoxels() * static_cast<std::int64_t>(DTypeSize(src.info.dtype));
  if (file == "LOCAL") {
    src.data_file = path;
    src.data_offset = static_cast<std::int64_t>(data_offset);
  } else {
    src.data_file = RelativeTo(path, file);
    FileSize(src.data_file);
    const auto hs = ParseNumbers(kv["HeaderSize"]);
    if (!hs.empty() && hs[0] == -1.0 && src.compression == Compression::kNone) {
      src.data_offset = FileSize(src.data_file) - bytes;
    } else if (!hs.empty() && hs[0] > 0.0) {
      src.data_offset = static_cast<std::int64_t>(hs[0]);
    }
  }
  return src;
}

}  // namespace tomosinter::io_internal
