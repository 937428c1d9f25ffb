// Raw volumes (shape and dtype from options or a `<file>.json` sidecar) and ESRF PyHST `.vol` volumes
// with their `.vol.info` text header (NUM_X, NUM_Y, NUM_Z, voxelSize in micrometres, BYTEORDER).
#include <cmath>
#include <filesystem>
#include <optional>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#include "io/internal/formats.h"

namespace tomosinter::io_internal {
namespace {

// Minimal reader of the flat JSON objects WriteRaw produces: string, number and number-array values.
std::map<std::string, std::string> ReadFlatJson(const std::string& path) {
  std::ifstream in(path);
  const std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::map<std::string, std::string> kv;
  std::size_t pos = 0;
  while ((pos = s.find('"', pos)) != std::string::npos) {
    const std::size_t kend = s.find('"', pos + 1);
    if (kend == std::string::npos) break;
    const std::string key = s.substr(pos + 1, kend - pos - 1);
    std::size_t colon = s.find_first_not_of(" \t\r\n", kend + 1);
    if (colon == std::string::npos || s[colon] != ':') {
      pos = kend + 1;
      continue;
    }
    std::size_t v = s.find_first_not_of(" \t\r\n", colon + 1);
    if (v == std::string::npos) break;
    std::size_t vend;
    std::string value;
    if (s[v] == '"') {
      vend = s.find('"', v + 1);
      value = s.substr(v + 1, vend - v - 1);
      ++vend;
    } else if (s[v] == '[') {
      vend = s.find(']', v);
      value = s.substr(v + 1, vend - v - 1);
      ++vend;
    } else {
      vend = s.find_first_of(",}", v);
      value = Trim(s.substr(v, vend - v));
    }
    kv[key] = value;
    if (vend == std::string::npos) break;
    pos = vend;
  }
  return kv;
}

std::vector<double> Numbers(const std::string& text) {
  std::string t = text;
  for (char& c : t) {
    if (c == ',') c = ' ';
  }
  std::istringstream is(t);
  std::vector<double> v;
  double x = 0.0;
  while (is >> x) v.push_back(x);
  return v;
}

void CheckRawSize(const std::string& path, const Shape3& shape, DType dtype, std::int64_t header) {
  const std::int64_t need = header + shape.NumVoxels() * static_cast<std::int64_t>(DTypeSize(dtype));
  const std::int64_t have = FileSize(path);
  if (have < need) {
    throw FileError(path, "truncated raw volume: shape " + shape.ToString() + " " + DTypeName(dtype) +
                              (header > 0 ? " + " + std::to_string(header) + " header bytes" : "") + " needs " +
                              std::to_string(need) + " bytes, file has " + std::to_string(have));
  }
  if (have > need) {
    throw FileError(path, "wrong raw shape: " + shape.ToString() + " " + DTypeName(dtype) + " needs " +
                              std::to_string(need) + " bytes, file has " + std::to_string(have));
  }
}

void WriteSamples(const AnyVolume& v, const std::string& path) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw FileError(path, "cannot create file");
  const std::size_t elem = DTypeSize(DTypeOfAny(v));
  const std::size_t n = static_cast<std::size_t>(ShapeOfAny(v).NumVoxels());
  if (HostIsBigEndian()) {
    std::vector<unsigned char> tmp(VolumeBytes(v), VolumeBytes(v) + n * elem);
    SwapBytes(tmp.data(), n, elem);
    out.write(reinterpret_cast<const char*>(tmp.data()), static_cast<std::streamsize>(tmp.size()));
  } else {
    out.write(reinterpret_cast<const char*>(VolumeBytes(v)), static_cast<std::streamsize>(n * elem));
  }
  out.close();
  if (!out) throw FileError(path, "write failed (disk full?)");
}

}  // namespace

Source ProbeRaw(const std::string& path, const ReadOptions& options) {
  Source src;
  std::optional<Shape3> shape = options.raw_shape;
  std::optional<DType> dtype = options.raw_dtype;
  bool big = options.raw_byte_order == "big";
  const std::string sidecar = path + ".json";
  std::error_code ec;
  if ((!shape || !dtype) && std::filesystem::exists(sidecar, ec)) {
    auto kv = ReadFlatJson(sidecar);
    const auto dims = Numbers(kv["shape_xyz"]);
    if (!shape && dims.size() == 3) {
      shape = Shape3{static_cast<std::int64_t>(dims[0]), static_cast<std::int64_t>(dims[1]),
                     static_cast<std::int64_t>(dims[2])};
    }
    if (!dtype && !kv["dtype"].empty()) {
      try {
        dtype = ParseDType(kv["dtype"]);
      } catch (const OptionError&) {
        throw FileError(sidecar, "dtype '" + kv["dtype"] + "' not one of uint8, uint16, float32");
      }
    }
    if (!options.raw_shape) big = kv["byte_order"] == "big";
    const auto vs = Numbers(kv["voxel_size_m"]);
    if (vs.size() == 1 && vs[0] > 0.0) {
      src.info.voxel_size_m = vs[0];
      src.info.voxel_size_from_file = true;
    }
    const auto origin = Numbers(kv["origin_m"]);
    if (origin.size() == 3) src.info.origin_m = Vec3(origin[0], origin[1], origin[2]);
  }
  if (!shape || !dtype) {
    throw FileError(path, "raw volume needs its shape and dtype (ReadOptions::raw_shape/raw_dtype, "
                          "--raw-shape X,Y,Z --raw-dtype uint8|uint16|float32) or a " + sidecar + " sidecar");
  }
  if (shape->nx <= 0 || shape->ny <= 0 || shape->nz <= 0) {
    throw FileError(path, "raw shape " + shape->ToString() + ". Violated constraint: all extents > 0");
  }
  CheckRawSize(path, *shape, *dtype, options.raw_header_bytes);
  src.info.shape = *shape;
  src.info.dtype = *dtype;
  src.data_file = path;
  src.data_offset = options.raw_header_bytes;
  src.big_endian = big;
  return src;
}

Source ProbeVol(const std::string& path, const ReadOptions& options) {
  const std::string info_path = path + ".info";
  std::error_code ec;
  if (!std::filesystem::exists(info_path, ec)) {
    if (options.raw_shape) return ProbeRaw(path, options);
    throw FileError(path, "ESRF .vol without its " + info_path + " header (or give raw shape and dtype)");
  }
  std::ifstream in(info_path);
  std::map<std::string, std::string> kv;
  std::string line;
  while (std::getline(in, line)) {
    const auto eq = line.find('=');
    if (line.empty() || line[0] == '!' || line[0] == '#' || eq == std::string::npos) continue;
    kv[Lower(Trim(line.substr(0, eq)))] = Trim(line.substr(eq + 1));
  }
  auto get_int = [&](const std::string& key) {
    try {
      const long long v = std::stoll(kv.at(key));
      if (v > 0) return static_cast<std::int64_t>(v);
    } catch (const std::exception&) {
    }
    throw FileError(info_path, "missing or bad " + key + " (integer > 0)");
  };
  Source src;
  src.info.shape = Shape3{get_int("num_x"), get_int("num_y"), get_int("num_z")};
  src.info.dtype = options.raw_dtype.value_or(DType::kFloat32);
  if (kv.count("voxelsize")) {
    try {
      const double um = std::stod(kv["voxelsize"]);
      if (um > 0.0) {
        src.info.voxel_size_m = um * 1e-6;
        src.info.voxel_size_from_file = true;
      }
    } catch (const std::exception&) {
      throw FileError(info_path, "voxelSize = '" + kv["voxelsize"] + "' is not a number (micrometres)");
    }
  }
  const std::string order = Lower(kv.count("byteorder") ? kv["byteorder"] : "lowbytefirst");
  if (order != "lowbytefirst" && order != "highbytefirst") {
    throw FileError(info_path, "BYTEORDER = '" + order + "'. Violated constraint: LOWBYTEFIRST or HIGHBYTEFIRST");
  }
  src.big_endian = order == "highbytefirst";
  CheckRawSize(path, src.info.shape, src.info.dtype, 0);
  src.data_file = path;
  return src;
}

void WriteRaw(const AnyVolume& v, const std::string& path) {
  WriteSamples(v, path);
  const Shape3& s = ShapeOfAny(v);
  const Vec3 origin = std::visit([](const auto& vol) { return vol.origin_m(); }, v);
  const bool valid_size = VoxelSizeOfAny(v) > 0.0 && VoxelSizeOfAny(v) < 1.0;  // 1.0 = never set
  std::ofstream js(path + ".json", std::ios::trunc);
  js << std::setprecision(17);
  js << "{\n  \"format\": \"tomosinter-raw\",\n  \"shape_xyz\": [" << s.nx << ", " << s.ny << ", " << s.nz
     << "],\n  \"dtype\": \"" << DTypeName(DTypeOfAny(v)) << "\",\n  \"byte_order\": \"little\",\n"
     << "  \"voxel_size_m\": " << (valid_size ? VoxelSizeOfAny(v) : 0.0) << ",\n  \"origin_m\": [" << origin.x() << ", " << origin.y()
     << ", " << origin.z() << "]\n}\n";
  js.close();
  if (!js) throw FileError(path + ".json", "cannot write sidecar");
}

void WriteVol(const AnyVolume& v, const std::string& path) {
  const VolumeF32 f = ToFloat(v);  // PyHST volumes are float32
  WriteSamples(AnyVolume(f), path);
  const VolumeStats st = ComputeStats(AnyVolume(f));
  std::ofstream info(path + ".info", std::ios::trunc);
  info << std::setprecision(10);
  info << "! PyHST_SLAVE VOLUME INFO FILE\nNUM_X =  " << f.nx() << "\nNUM_Y =  " << f.ny() << "\nNUM_Z =  " << f.nz()
       << "\nvoxelSize =  " << (f.voxel_size_m() < 1.0 ? f.voxel_size_m() * 1e6 : 0.0) << "\nBYTEORDER = LOWBYTEFIRST\nValMin =  " << st.min
       << "\nValMax =  " << st.max << "\n";
  info.close();
  if (!info) throw FileError(path + ".info", "cannot write header");
}

}  // namespace tomosinter::io_internal
