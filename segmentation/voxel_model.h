// The voxel fit's model pieces shared by its files (voxel_fit.cc, anomaly_mask.cc): the blurred
// ball and its table, the shell voxels and the parameter vectors. Internal to segmentation/.
#pragma once

#include <cmath>
#include <vector>

#include <Eigen/Dense>

#include "core/units.h"

namespace tomosinter::refine_detail {

// Grey value (solid fraction) at distance u from the centre of a ball of radius R blurred by an
// isotropic 3-D Gaussian sigma (exact radial integral of the Gaussian over the ball), with its
// derivatives in u, R and sigma.
struct BallValue {
  double f, du, dr, ds;
};
inline BallValue BlurredBall(double u_in, double r, double s) {
  const double u = std::max(u_in, 1e-3);
  const double c = 1.0 / std::sqrt(2.0 * kPi);
  const double k = 1.0 / (std::sqrt(2.0) * s), s2 = s * s;
  const double e1 = std::exp(-0.5 * (u - r) * (u - r) / s2), e2 = std::exp(-0.5 * (u + r) * (u + r) / s2);
  const double g = c * s / u;
  BallValue b;
  b.f = 0.5 * (std::erf((r - u) * k) + std::erf((r + u) * k)) - g * (e1 - e2);
  b.du = c / s * (e2 - e1) + g / u * (e1 - e2) + g * ((u - r) * e1 - (u + r) * e2) / s2;
  b.dr = c * r / (u * s) * (e1 - e2);
  b.ds = -c * ((r - u) * e1 + (r + u) * e2) / s2 - c / u * (e1 - e2) -
         g * (e1 * (u - r) * (u - r) - e2 * (u + r) * (u + r)) / (s2 * s);
  return b;
}

// Radial profile of the blurred ball at fixed (R, sigma) tabulated over t = u - R (step h, linear
// interpolation): one exact evaluation per table node and iteration instead of one per voxel. The
// profile's error (<= h^2 / 8 |f''| ~ 1e-4 of the contrast at h = 1/32, sigma >= 0.2) is far below
// the noise; the derivatives only steer Gauss-Newton, their interpolation error does not move the
// fixed point.
class BallTable {
 public:
  static constexpr double kStep = 1.0 / 32.0;
  void Build(double r, double s, double t_lo, double t_hi) {
    t0_ = t_lo;
    const int n = static_cast<int>(std::ceil((t_hi - t_lo) / kStep)) + 2;
    v_.resize(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) {
      const double u = r + t_lo + k * kStep;
      v_[k] = BlurredBall(u, r, s);
    }
    last_ = n - 1.000001;
  }
  // t must lie in [t_lo, t_hi] of the last Build (clamped otherwise).
  BallValue At(double t) const {
    // Clamped by value (std::clamp returns a reference, which keeps the voxel loops scalar).
    const double y = (t - t0_) * (1.0 / kStep), y0 = y > 0.0 ? y : 0.0, x = y0 < last_ ? y0 : last_;
    const int k = static_cast<int>(x);
    const double w = x - k;
    const BallValue& a = v_[k];
    const BallValue& b = v_[k + 1];
    return {a.f + w * (b.f - a.f), a.du + w * (b.du - a.du), a.dr + w * (b.dr - a.dr), a.ds + w * (b.ds - a.ds)};
  }
  // The nodes (for the vectorised lookup, which repeats At's arithmetic).
  const double* nodes() const { return &v_[0].f; }
  double t0() const { return t0_; }
  double last() const { return last_; }

 private:
  double t0_ = 0.0, last_ = 0.0;
  std::vector<BallValue> v_;
};

// Shell voxel: offset from the fit's starting centre, normalised grey value f and the modelled
// solid g of the neighbours' blurred balls there (fixed during the fit).
struct ShellVoxel {
  float dx, dy, dz, f, g;
};

using Vec7 = Eigen::Matrix<double, 7, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;
using Mat7 = Eigen::Matrix<double, 7, 7>;

}  // namespace tomosinter::refine_detail
