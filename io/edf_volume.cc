// ESRF Data Format: an ASCII header "{ key = value ; ... }" (padded to a multiple of 512 bytes) then the
// samples. Keys read: Dim_1 (x), Dim_2 (y), optional Dim_3 (slices in one file), DataType, ByteOrder
// (LowByteFirst/HighByteFirst), Compression (None only), optional PSize_1 (pixel size, m).
#include <fstream>
#include <map>

#include "io/internal/formats.h"

namespace tomosinter::io_internal {
namespace {

struct EdfHeader {
  Shape3 shape;
  DType dtype = DType::kUInt8;
  bool big_endian = false;
  std::int64_t data_offset = 0;
  double pixel_size_m = 0.0;
};

std::int64_t ParseInt(const std::string& path, const std::map<std::string, std::string>& kv,
                      const std::string& key, std::int64_t fallback, bool required) {
  const auto it = kv.find(key);
  if (it == kv.end()) {
    if (required) throw FileError(path, "EDF header has no " + key);
    return fallback;
  }
  try {
    std::size_t used = 0;
    const long long v = std::stoll(it->second, &used);
    if (v > 0) return v;
  } catch (const std::exception&) {
  }
  throw FileError(path, "EDF header " + key + " = '" + it->second + "'. Violated constraint: integer > 0");
}

EdfHeader ReadEdfHeader(const std::string& path) {
  const std::int64_t size = FileSize(path);
  if (size == 0) throw FileError(path, "empty file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw FileError(path, "cannot open for reading");
  std::string head(static_cast<std::size_t>(std::min<std::int64_t>(size, 1 << 20)), '\0');
  in.read(head.data(), static_cast<std::streamsize>(head.size()));
  const std::size_t open = head.find('{');
  if (open == std::string::npos || head.find_first_not_of(" \t\r\n") != open) {
    throw FileError(path, "not an EDF file (no '{' header)");
  }
  const std::size_t close = head.find('}', open);
  if (close == std::string::npos) throw FileError(path, "truncated EDF header (no closing '}')");
  std::map<std::string, std::string> kv;
  std::size_t pos = open + 1;
  while (pos < close) {
    std::size_t end = head.find(';', pos);
    if (end == std::string::npos || end > close) end = close;
    const std::string item = head.substr(pos, end - pos);
    const std::size_t eq = item.find('=');
    if (eq != std::string::npos) kv[Trim(item.substr(0, eq))] = Trim(item.substr(eq + 1));
    pos = end + 1;
  }
  EdfHeader h;
  h.data_offset = static_cast<std::int64_t>(close) + 1;
  if (h.data_offset < size && head[static_cast<std::size_t>(h.data_offset)] == '\n') ++h.data_offset;
  h.shape.nx = ParseInt(path, kv, "Dim_1", 0, true);
  h.shape.ny = ParseInt(path, kv, "Dim_2", 1, false);
  h.shape.nz = ParseInt(path, kv, "Dim_3", 1, false);
  const std::string type = kv.count("DataType") ? kv["DataType"] : "";
  const std::string t = Lower(type);
  if (t == "unsignedbyte" || t == "unsignedchar" || t == "unsignedinteger8" || t == "uint8") {
    h.dtype = DType::kUInt8;
  } else if (t == "unsignedshort" || t == "unsignedinteger16" || t == "uint16" || t == "u16") {
    h.dtype = DType::kUInt16;
  } else if (t == "floatvalue" || t == "float" || t == "floatieee32" || t == "real" || t == "float32") {
    h.dtype = DType::kFloat32;
  } else {
    throw FileError(path, "unsupported EDF DataType '" + type +
                              "'; supported: UnsignedByte, UnsignedShort, FloatValue");
  }
  const std::string order = Lower(kv.count("ByteOrder") ? kv["ByteOrder"] : "LowByteFirst");
  if (order != "lowbytefirst" && order != "highbytefirst") {
    throw FileError(path, "EDF ByteOrder = '" + order + "'. Violated constraint: LowByteFirst or HighByteFirst");
  }
  h.big_endian = order == "highbytefirst";
  if (kv.count("Compression") && Lower(kv["Compression"]) != "none" && !kv["Compression"].empty()) {
    throw FileError(path, "compressed EDF (Compression = " + kv["Compression"] + ") not supported");
  }
  if (kv.count("PSize_1")) {
    try {
      h.pixel_size_m = std::stod(kv["PSize_1"]);
    } catch (const std::exception&) {
      h.pixel_size_m = 0.0;
    }
  }
  const std::int64_t need = h.data_offset + h.shape.NumVoxels() * static_cast<std::int64_t>(DTypeSize(h.dtype));
  if (size < need) {
    throw FileError(path, "truncated EDF: header " + h.shape.ToString() + " " + DTypeName(h.dtype) + " needs " +
                              std::to_string(need) + " bytes, file has " + std::to_string(size));
  }
  return h;
}

}  // namespace

Source ProbeEdf(const std::string& path) {
  const EdfHeader h = ReadEdfHeader(path);
  Source src;
  src.info.shape = h.shape;
  src.info.dtype = h.dtype;
  src.info.voxel_size_m = h.pixel_size_m;
  src.info.voxel_size_from_file = h.pixel_size_m > 0.0;
  src.data_file = path;
  src.data_offset = h.data_offset;
  src.big_endian = h.big_endian;
  return src;
}

Source ProbeEdfFolder(const std::string& folder, const std::vector<std::string>& files) {
  if (files.empty()) throw FileError(folder, "folder has no EDF slices");
  Source src;
  EdfHeader first;
  for (std::size_t k = 0; k < files.size(); ++k) {
    const EdfHeader h = ReadEdfHeader(files[k]);
    if (h.shape.nz != 1) throw FileError(files[k], "EDF with Dim_3 > 1 in a slice folder");
    if (k == 0) {
      first = h;
    } else if (h.shape.nx != first.shape.nx || h.shape.ny != first.shape.ny || h.dtype != first.dtype) {
      throw FileError(folder, "slice " + files[k] + " is " + std::to_string(h.shape.nx) + "x" +
                                  std::to_string(h.shape.ny) + " " + DTypeName(h.dtype) + ", the first is " +
                                  std::to_string(first.shape.nx) + "x" + std::to_string(first.shape.ny) + " " +
                                  DTypeName(first.dtype));
    }
    src.file_offsets.push_back(h.data_offset);
    src.file_big_endian.push_back(h.big_endian);
  }
  src.info.shape = Shape3{first.shape.nx, first.shape.ny, static_cast<std::int64_t>(files.size())};
  src.info.dtype = first.dtype;
  src.info.voxel_size_m = first.pixel_size_m;
  src.info.voxel_size_from_file = first.pixel_size_m > 0.0;
  src.info.files = files;
  return src;
}

void ReadEdfSlab(const Source& src, std::int64_t z0, std::int64_t z1, AnyVolume& out) {
  const Shape3& shape = src.info.shape;
  if (src.info.format == "edf") {
    ReadContiguousSlab(src.data_file, src.data_offset, src.big_endian, Compression::kNone, src.info.dtype, shape,
                       z0, z1, out);
    return;
  }
  // One slice per file: read each as a 1-slice volume into its place.
  const std::size_t slice_bytes = static_cast<std::size_t>(shape.nx * shape.ny) * DTypeSize(src.info.dtype);
  unsigned char* dst = VolumeBytes(out);
  for (std::int64_t z = z0; z < z1; ++z) {
    const auto k = static_cast<std::size_t>(z);
    AnyVolume slice = MakeVolume(src.info.dtype, Shape3{shape.nx, shape.ny, 1});
    ReadContiguousSlab(src.info.files[k], src.file_offsets[k], src.file_big_endian[k], Compression::kNone,
                       src.info.dtype, Shape3{shape.nx, shape.ny, 1}, 0, 1, slice);
    std::copy_n(VolumeBytes(slice), slice_bytes, dst + (z - z0) * slice_bytes);
  }
}

}  // namespace tomosinter::io_internal
