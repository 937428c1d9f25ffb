// Volume<T>: a 3-D scalar image, x fastest in memory, then y, then z (slice index).
//
// Geometry (PHYSICS.md): the centre of voxel (i, j, k) is at world position
//   origin_m + voxel_size_m * (i, j, k),
// so voxel (0,0,0) covers [-0.5, 0.5]^3 voxels around origin_m. Voxels are cubic (one voxel size).
// No ITK or OpenCV types appear here: segmentation converts privately.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <variant>
#include <vector>

#include "core/error.h"
#include "core/types.h"

namespace tomosinter {

// Extent of a volume in voxels.
struct Shape3 {
  std::int64_t nx = 0, ny = 0, nz = 0;
  std::int64_t NumVoxels() const { return nx * ny * nz; }
  bool Empty() const { return NumVoxels() == 0; }
  bool operator==(const Shape3&) const = default;
  std::string ToString() const;  // "NXxNYxNZ"
};

// Scalar types a volume may hold on disk and in memory.
enum class DType { kUInt8, kUInt16, kFloat32 };
std::string DTypeName(DType t);            // "uint8", "uint16", "float32"
DType ParseDType(const std::string& name);  // throws OptionError on anything else
std::size_t DTypeSize(DType t);

template <typename T>
struct DTypeOf;
template <>
struct DTypeOf<std::uint8_t> { static constexpr DType value = DType::kUInt8; };
template <>
struct DTypeOf<std::uint16_t> { static constexpr DType value = DType::kUInt16; };
template <>
struct DTypeOf<float> { static constexpr DType value = DType::kFloat32; };

// Owning volume. Copyable and movable; data() is contiguous, x fastest.
template <typename T>
class Volume {
 public:
  using value_type = T;

  Volume() = default;
  explicit Volume(Shape3 shape, T fill = T{}, double voxel_size_m = 1.0)
      : shape_(shape), voxel_size_m_(voxel_size_m) {
    CheckOption(shape.nx >= 0 && shape.ny >= 0 && shape.nz >= 0, "volume shape", shape.ToString(),
                "all extents >= 0");
    data_.assign(static_cast<std::size_t>(shape.NumVoxels()), fill);
  }

  const Shape3& shape() const { return shape_; }
  std::int64_t nx() const { return shape_.nx; }
  std::int64_t ny() const { return shape_.ny; }
  std::int64_t nz() const { return shape_.nz; }
  std::int64_t size() const { return shape_.NumVoxels(); }
  bool empty() const { return data_.empty(); }

  // Edge length of one (cubic) voxel in metres; > 0.
  double voxel_size_m() const { return voxel_size_m_; }
  void set_voxel_size_m(double v) {
    CheckOption(v > 0.0 && v < 1.0, "voxel size (m)", v, "0 < voxel size < 1 m");
    voxel_size_m_ = v;
  }
  // World position (m) of the centre of voxel (0,0,0).
  const Vec3& origin_m() const { return origin_m_; }
  void set_origin_m(const Vec3& o) { origin_m_ = o; }

  std::int64_t Index(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return x + shape_.nx * (y + shape_.ny * z);
  }
  bool Contains(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return x >= 0 && y >= 0 && z >= 0 && x < shape_.nx && y < shape_.ny && z < shape_.nz;
  }
  T& operator()(std::int64_t x, std::int64_t y, std::int64_t z) { return data_[Index(x, y, z)]; }
  const T& operator()(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return data_[Index(x, y, z)];
  }
  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  std::span<T> span() { return data_; }
  std::span<const T> span() const { return data_; }
  std::vector<T>& storage() { return data_; }
  const std::vector<T>& storage() const { return data_; }

  // Voxel coordinates <-> world metres (voxel centres at integers).
  Vec3 VoxelToWorld(const Vec3& p_vox) const { return origin_m_ + voxel_size_m_ * p_vox; }
  Vec3 WorldToVoxel(const Vec3& p_m) const { return (p_m - origin_m_) / voxel_size_m_; }

  // Copies the geometry (voxel size, origin) of another volume.
  template <typename U>
  void CopyGeometryFrom(const Volume<U>& other) {
    voxel_size_m_ = other.voxel_size_m();
    origin_m_ = other.origin_m();
  }

 private:
  Shape3 shape_;
  double voxel_size_m_ = 1.0;
  Vec3 origin_m_ = Vec3::Zero();
  std::vector<T> data_;
};

using VolumeU8 = Volume<std::uint8_t>;
using VolumeU16 = Volume<std::uint16_t>;
using VolumeF32 = Volume<float>;

// A volume of any supported type, as read from a file.
using AnyVolume = std::variant<VolumeU8, VolumeU16, VolumeF32>;
DType DTypeOfAny(const AnyVolume& v);
const Shape3& ShapeOfAny(const AnyVolume& v);
double VoxelSizeOfAny(const AnyVolume& v);
// Converts to float32 (grey values kept, not rescaled); geometry copied.
VolumeF32 ToFloat(const AnyVolume& v);

// Summary statistics of a volume's grey values. NaN voxels are counted, not included in min/max/mean.
struct VolumeStats {
  double min = 0.0, max = 0.0, mean = 0.0, stddev = 0.0;
  std::int64_t num_nan = 0;
  std::int64_t num_inf = 0;
  std::int64_t num_voxels = 0;
};
VolumeStats ComputeStats(const AnyVolume& v);

// Throws InputError naming `what` if a float volume contains NaN or Inf (voxel index of the first).
void CheckFinite(const VolumeF32& v, const std::string& what);

}  // namespace tomosinter
