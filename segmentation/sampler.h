// Interpolated access to a volume's grey values as a normalised solid fraction
// f = (g - pore) / (solid - pore) (1 = solid, 0 = pore, either polarity). Internal to segmentation.
#pragma once

#include <cmath>

#include "core/types.h"
#include "core/volume.h"
#include "segmentation/filters.h"

namespace tomosinter {

// Mean grey value of the 2 x 2 x 2 voxels whose low corner is (x, y, z), leaving out voxels equal
// to `mask` (NaN: none); NaN where the block leaves the volume or holds only masked voxels. A probe
// of the local phase that single-voxel noise does not flip.
template <typename T>
double BlockMean2(const Volume<T>& v, std::int64_t x, std::int64_t y, std::int64_t z, double mask = std::nan("")) {
  if (x < 0 || y < 0 || z < 0 || x + 1 >= v.nx() || y + 1 >= v.ny() || z + 1 >= v.nz()) return std::nan("");
  double sum = 0.0;
  int count = 0;
  for (int k = 0; k < 8; ++k) {
    const double g = static_cast<double>(v(x + (k & 1), y + ((k >> 1) & 1), z + (k >> 2)));
    if (g != mask) sum += g, ++count;
  }
  return count > 0 ? sum / count : std::nan("");
}

template <typename T>
class Sampler {
 public:
  Sampler(const Volume<T>& v, const GreyLevels& levels, bool cubic)
      : d_(v.data()), nx_(v.nx()), ny_(v.ny()), nz_(v.nz()), cubic_(cubic), pore_(levels.pore),
        inv_(1.0 / (levels.solid - levels.pore)) {}

  // True if p (voxel coordinates) lies where interpolation needs no data outside the volume.
  bool Inside(const Vec3& p) const {
    return p.x() >= 0 && p.y() >= 0 && p.z() >= 0 && p.x() <= nx_ - 1 && p.y() <= ny_ - 1 &&
           p.z() <= nz_ - 1;
  }
  // Solid fraction at p; p must be Inside().
  double At(const Vec3& p) const { return ((cubic_ ? Cubic(p) : Linear(p)) - pore_) * inv_; }
  // Grey value of voxel (x, y, z) as a solid fraction.
  double Voxel(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return (static_cast<double>(d_[x + nx_ * (y + ny_ * z)]) - pore_) * inv_;
  }

 private:
  double Get(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return static_cast<double>(d_[x + nx_ * (y + ny_ * z)]);
  }
  double Linear(const Vec3& p) const {
    std::int64_t x0 = std::min<std::int64_t>(static_cast<std::int64_t>(p.x()), nx_ - 2);
    std::int64_t y0 = std::min<std::int64_t>(static_cast<std::int64_t>(p.y()), ny_ - 2);
    std::int64_t z0 = std::min<std::int64_t>(static_cast<std::int64_t>(p.z()), nz_ - 2);
    x0 = std::max<std::int64_t>(x0, 0);
    y0 = std::max<std::int64_t>(y0, 0);
    z0 = std::max<std::int64_t>(z0, 0);
    const double tx = p.x() - x0, ty = p.y() - y0, tz = p.z() - z0;
    const std::int64_t sx = nx_ > 1 ? 1 : 0, sy = ny_ > 1 ? nx_ : 0, sz = nz_ > 1 ? nx_ * ny_ : 0;
    const T* b = d_ + x0 + nx_ * (y0 + ny_ * z0);
    const double c00 = b[0] + tx * (static_cast<double>(b[sx]) - b[0]);
    const double c10 = b[sy] + tx * (static_cast<double>(b[sy + sx]) - b[sy]);
    const double c01 = b[sz] + tx * (static_cast<double>(b[sz + sx]) - b[sz]);
    const double c11 = b[sz + sy] + tx * (static_cast<double>(b[sz + sy + sx]) - b[sz + sy]);
    const double c0 = c00 + ty * (c10 - c00), c1 = c01 + ty * (c11 - c01);
    return c0 + tz * (c1 - c0);
  }
  static void Weights(double t, double w[4]) {  // Catmull-Rom
    const double t2 = t * t, t3 = t2 * t;
    w[0] = -0.5 * t3 + t2 - 0.5 * t;
    w[1] = 1.5 * t3 - 2.5 * t2 + 1.0;
    w[2] = -1.5 * t3 + 2.0 * t2 + 0.5 * t;
    w[3] = 0.5 * t3 - 0.5 * t2;
  }
  double Cubic(const Vec3& p) const {
    const std::int64_t x0 = static_cast<std::int64_t>(std::floor(p.x()));
    const std::int64_t y0 = static_cast<std::int64_t>(std::floor(p.y()));
    const std::int64_t z0 = static_cast<std::int64_t>(std::floor(p.z()));
    double wx[4], wy[4], wz[4];
    Weights(p.x() - x0, wx);
    Weights(p.y() - y0, wy);
    Weights(p.z() - z0, wz);
    std::int64_t ix[4], iy[4], iz[4];
    for (int k = 0; k < 4; ++k) {
      ix[k] = std::clamp<std::int64_t>(x0 - 1 + k, 0, nx_ - 1);
      iy[k] = std::clamp<std::int64_t>(y0 - 1 + k, 0, ny_ - 1);
      iz[k] = std::clamp<std::int64_t>(z0 - 1 + k, 0, nz_ - 1);
    }
    double s = 0.0;
    for (int c = 0; c < 4; ++c) {
      double sy = 0.0;
      for (int b = 0; b < 4; ++b) {
        double sx = 0.0;
        for (int a = 0; a < 4; ++a) sx += wx[a] * Get(ix[a], iy[b], iz[c]);
        sy += wy[b] * sx;
      }
      s += wz[c] * sy;
    }
    return s;
  }

  const T* d_;
  std::int64_t nx_, ny_, nz_;
  bool cubic_;
  double pore_, inv_;
};

}  // namespace tomosinter
