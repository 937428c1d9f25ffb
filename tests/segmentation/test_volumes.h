// Small analytic test volumes for segmentation tests: partial-volume spheres (supersampled), blur,
// Gaussian noise. Independent of the phantom library so unit tests stay small and self-contained.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "core/volume.h"
#include "segmentation/filters.h"

namespace tomosinter::testing {

struct TestSphere {
  Vec3 centre_vox;
  double radius_vox;
};

// Solid fraction of the union of spheres per voxel (sub-sampled 8^3 near surfaces), then Gaussian
// blur `blur_vox`, mapped to grey pore + (solid - pore) f plus N(0, noise) noise.
inline VolumeF32 RenderSpheres(Shape3 shape, const std::vector<TestSphere>& spheres, double blur_vox,
                               double noise, double pore = 100.0, double solid = 200.0,
                               unsigned seed = 1) {
  VolumeF32 f(shape, 0.0f);
  constexpr int kSub = 8;
  for (const auto& s : spheres) {
    const double r = s.radius_vox;
    const std::int64_t x0 = std::max<std::int64_t>(0, std::floor(s.centre_vox.x() - r - 1));
    const std::int64_t x1 = std::min<std::int64_t>(shape.nx - 1, std::ceil(s.centre_vox.x() + r + 1));
    const std::int64_t y0 = std::max<std::int64_t>(0, std::floor(s.centre_vox.y() - r - 1));
    const std::int64_t y1 = std::min<std::int64_t>(shape.ny - 1, std::ceil(s.centre_vox.y() + r + 1));
    const std::int64_t z0 = std::max<std::int64_t>(0, std::floor(s.centre_vox.z() - r - 1));
    const std::int64_t z1 = std::min<std::int64_t>(shape.nz - 1, std::ceil(s.centre_vox.z() + r + 1));
    for (std::int64_t z = z0; z <= z1; ++z)
      for (std::int64_t y = y0; y <= y1; ++y)
        for (std::int64_t x = x0; x <= x1; ++x) {
          const double d = (Vec3(x, y, z) - s.centre_vox).norm() - r;
          double frac;
          if (d < -0.9) {
            frac = 1.0;
          } else if (d > 0.9) {
            frac = 0.0;
          } else {
            int in = 0;
            for (int c = 0; c < kSub; ++c)
              for (int b = 0; b < kSub; ++b)
                for (int a = 0; a < kSub; ++a) {
                  const Vec3 p(x - 0.5 + (a + 0.5) / kSub, y - 0.5 + (b + 0.5) / kSub, z - 0.5 + (c + 0.5) / kSub);
                  in += (p - s.centre_vox).squaredNorm() <= r * r ? 1 : 0;
                }
            frac = static_cast<double>(in) / (kSub * kSub * kSub);
          }
          f(x, y, z) = std::max(f(x, y, z), static_cast<float>(frac));
        }
  }
  GaussianSmooth(f, blur_vox);
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (auto& v : f.span()) v = static_cast<float>(pore + (solid - pore) * v + noise * n01(rng));
  return f;
}

}  // namespace tomosinter::testing
