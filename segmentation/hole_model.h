// Blurred marker hole for the voxel fit (voxel_fit.cc): the solid a hole drilled radially into a
// sphere removes, as the scan sees it. Internal to segmentation (refine_detail), header-only so that
// the per-voxel evaluation inlines.
//
// Geometry: a box of cross-section 2a x 2a (axes t1, t2) along the unit direction d from the sphere's
// centre, from s = R - L (the bottom, L below the surface) to s = R (the mouth), with s, x, y the
// coordinates of a point along d, t1, t2 from the centre. Blurred by an isotropic Gaussian sigma the
// box's indicator is separable:
//   m = Bx(x) By(y) Bs(s),  Bx = Phi((x + a)/sigma) - Phi((x - a)/sigma),  By likewise,
//   Bs = Phi((s - R + L)/sigma) - Phi((s - R)/sigma),
// exact for a box with a flat top. The sphere's surface over the mouth sags by a^2 / (2R) (0.1 voxel
// for a = 1.25 at R = 8), inside the blur. A cylinder of diameter w reads as the box of equal
// cross-section (a = w sqrt(pi) / 4) to within its corners, which the blur of a small hole (sigma >~
// a) smooths out; the box's roll about d is fixed by the start (t1, t2), which matters as little.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/types.h"

namespace tomosinter::refine_detail {

// Phi (the standard normal CDF) and its density phi, tabulated over [-kRange, kRange] (linear
// interpolation, step 1/128: error < 4e-6; clamped to 0 / 1 outside).
class GaussCdfTable {
 public:
  static constexpr double kRange = 8.0, kStep = 1.0 / 128.0;
  GaussCdfTable() {
    const int n = static_cast<int>(2.0 * kRange / kStep) + 2;
    cdf_.resize(n);
    pdf_.resize(n);
    for (int k = 0; k < n; ++k) {
      const double z = -kRange + k * kStep;
      cdf_[k] = 0.5 * std::erfc(-z / std::sqrt(2.0));
      pdf_[k] = std::exp(-0.5 * z * z) / std::sqrt(2.0 * 3.14159265358979323846);
    }
  }
  // Phi(z) and phi(z).
  void At(double z, double* cdf, double* pdf) const {
    const double x = (z + kRange) * (1.0 / kStep);
    if (x <= 0.0) {
      *cdf = 0.0, *pdf = 0.0;
      return;
    }
    const int k = static_cast<int>(x);
    if (k >= static_cast<int>(cdf_.size()) - 1) {
      *cdf = 1.0, *pdf = 0.0;
      return;
    }
    const double w = x - k;
    *cdf = cdf_[k] + w * (cdf_[k + 1] - cdf_[k]);
    *pdf = pdf_[k] + w * (pdf_[k + 1] - pdf_[k]);
  }

 private:
  std::vector<double> cdf_, pdf_;
};

// The one table of the segmentation's hole code (built on first use).
inline const GaussCdfTable& Gauss() {
  static const GaussCdfTable table;
  return table;
}

// A hole's box (voxels): the fit's start (both are fitted) and its bounds; a marker is small beside
// its particle (seed 003: 5-8 um wide, 8-12 um deep in spheres of ~50-100 um).
constexpr double kHoleStartHalfWidth = 1.25, kHoleStartDepth = 3.0;
inline double MaxHoleHalfWidth(double r) { return std::max(1.0, 0.25 * r); }
inline double MaxHoleDepth(double r) { return std::max(1.5, 0.5 * r); }

struct MarkerHole {
  Vec3 d = Vec3::UnitX(), t1 = Vec3::UnitY(), t2 = Vec3::UnitZ();  // orthonormal, d from the centre
  double a = 1.0;      // half-width (voxels)
  double depth = 2.0;  // L (voxels)
  // The hole's reach from its box (voxels): beyond this the blurred value is below Phi(-4).
  double Reach(double sigma) const { return 4.0 * sigma + 0.5; }
  // Whether the point e (from the centre) can see the hole: within Reach (+ margin) of its box.
  bool Near(const Vec3& e, double r, double sigma, double margin = 0.0) const {
    const double reach = Reach(sigma) + margin;
    const double s = e.dot(d);
    if (s < r - depth - reach || s > r + reach) return false;
    return std::abs(e.dot(t1)) < a + reach && std::abs(e.dot(t2)) < a + reach;
  }
};

// m and its partial derivatives in the box coordinates s, x, y and in a and L (d m / d R = -d m / d s).
struct HoleValue {
  double m = 0.0, ds = 0.0, dx = 0.0, dy = 0.0, da = 0.0, dl = 0.0;
};

inline HoleValue EvaluateHole(const MarkerHole& h, const Vec3& e, double r, double sigma, const GaussCdfTable& g) {
  const double inv = 1.0 / sigma;
  const double s = e.dot(h.d), x = e.dot(h.t1), y = e.dot(h.t2);
  double cx1, px1, cx2, px2, cy1, py1, cy2, py2, cs1, ps1, cs2, ps2;
  g.At((x + h.a) * inv, &cx1, &px1);
  g.At((x - h.a) * inv, &cx2, &px2);
  g.At((y + h.a) * inv, &cy1, &py1);
  g.At((y - h.a) * inv, &cy2, &py2);
  g.At((s - r + h.depth) * inv, &cs1, &ps1);
  g.At((s - r) * inv, &cs2, &ps2);
  const double bx = cx1 - cx2, by = cy1 - cy2, bs = cs1 - cs2;
  HoleValue v;
  v.m = bx * by * bs;
  v.dx = (px1 - px2) * inv * by * bs;
  v.dy = bx * (py1 - py2) * inv * bs;
  v.ds = bx * by * (ps1 - ps2) * inv;
  v.da = ((px1 + px2) * by + bx * (py1 + py2)) * inv * bs;
  v.dl = bx * by * ps1 * inv;
  return v;
}

// Rotates the hole's frame by the small angles (th1, th2) about t2 and -t1: d' ~ d + th1 t1 + th2 t2
// (so d s / d th1 = x, d x / d th1 = -s, likewise for th2 and y), re-orthonormalised.
inline void RotateHole(MarkerHole* h, double th1, double th2) {
  const Vec3 d = (h->d + th1 * h->t1 + th2 * h->t2).normalized();
  const Vec3 t1 = (h->t1 - d.dot(h->t1) * d).normalized();
  h->d = d;
  h->t1 = t1;
  h->t2 = d.cross(t1);
}

// A hole aimed along the unit direction d, its box axes perpendicular to it.
inline MarkerHole HoleAlong(const Vec3& d, double a, double depth) {
  MarkerHole h;
  h.d = d.normalized();
  const Vec3 ref = std::abs(h.d.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  h.t1 = (ref - h.d.dot(ref) * h.d).normalized();
  h.t2 = h.d.cross(h.t1);
  h.a = a;
  h.depth = depth;
  return h;
}

}  // namespace tomosinter::refine_detail
