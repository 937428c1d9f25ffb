#include "core/volume.h"

#include <cmath>
#include <limits>

namespace tomosinter {

std::string Shape3::ToString() const {
  return std::to_string(nx) + "x" + std::to_string(ny) + "x" + std::to_string(nz);
}

std::string DTypeName(DType t) {
  switch (t) {
    case DType::kUInt8: return "uint8";
    case DType::kUInt16: return "uint16";
    case DType::kFloat32: return "float32";
  }
  return "unknown";
}

DType ParseDType(const std::string& name) {
  if (name == "uint8") return DType::kUInt8;
  if (name == "uint16") return DType::kUInt16;
  if (name == "float32") return DType::kFloat32;
  throw OptionError("dtype = " + name + ". Violated constraint: one of uint8, uint16, float32");
}

std::size_t DTypeSize(DType t) {
  switch (t) {
    case DType::kUInt8: return 1;
    case DType::kUInt16: return 2;
    case DType::kFloat32: return 4;
  }
  return 0;
}

DType DTypeOfAny(const AnyVolume& v) {
  return std::visit([](const auto& vol) { return DTypeOf<typename std::decay_t<decltype(vol)>::value_type>::value; }, v);
}
const Shape3& ShapeOfAny(const AnyVolume& v) {
  return std::visit([](const auto& vol) -> const Shape3& { return vol.shape(); }, v);
}
double VoxelSizeOfAny(const AnyVolume& v) {
  return std::visit([](const auto& vol) { return vol.voxel_size_m(); }, v);
}

VolumeF32 ToFloat(const AnyVolume& v) {
  return std::visit(
      [](const auto& vol) {
        VolumeF32 out(vol.shape(), 0.0f, vol.voxel_size_m());
        out.set_origin_m(vol.origin_m());
        const auto* src = vol.data();
        float* dst = out.data();
        const std::int64_t n = vol.size();
        for (std::int64_t i = 0; i < n; ++i) dst[i] = static_cast<float>(src[i]);
        return out;
      },
      v);
}

VolumeStats ComputeStats(const AnyVolume& v) {
  return std::visit(
      [](const auto& vol) {
        VolumeStats s;
        s.num_voxels = vol.size();
        double mn = std::numeric_limits<double>::infinity(), mx = -mn, sum = 0.0, sum2 = 0.0;
        std::int64_t n = 0;
        for (const auto x : vol.span()) {
          const double d = static_cast<double>(x);
          if (std::isnan(d)) { ++s.num_nan; continue; }
          if (std::isinf(d)) { ++s.num_inf; continue; }
          mn = std::min(mn, d);
          mx = std::max(mx, d);
          sum += d;
          sum2 += d * d;
          ++n;
        }
        if (n > 0) {
          s.min = mn;
          s.max = mx;
          s.mean = sum / n;
          s.stddev = std::sqrt(std::max(0.0, sum2 / n - s.mean * s.mean));
        }
        return s;
      },
      v);
}

void CheckFinite(const VolumeF32& v, const std::string& what) {
  const float* d = v.data();
  for (std::int64_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(d[i])) {
      const std::int64_t x = i % v.nx(), y = (i / v.nx()) % v.ny(), z = i / (v.nx() * v.ny());
      throw InputError(what + ": voxel (" + std::to_string(x) + "," + std::to_string(y) + "," +
                       std::to_string(z) + ") is " + (std::isnan(d[i]) ? "NaN" : "Inf") +
                       "; float volumes must be finite (mask or replace such voxels first)");
    }
  }
}

}  // namespace tomosinter
