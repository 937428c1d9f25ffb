// The blurred marker-hole model of the voxel fit (segmentation/hole_model.h) and the fit with modelled
// holes (refine.model_markers).
#include "segmentation/hole_model.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "phantom/render.h"
#include "scene.h"
#include "segmentation/segment.h"

namespace tomosinter {
namespace {

using refine_detail::EvaluateHole;
using refine_detail::GaussCdfTable;
using refine_detail::HoleAlong;
using refine_detail::HoleValue;
using refine_detail::MarkerHole;
using refine_detail::RotateHole;

TEST(SegmentationHoleModel, GaussTableMatchesErf) {
  const GaussCdfTable g;
  for (double z = -9.0; z <= 9.0; z += 0.0137) {
    double cdf = 0.0, pdf = 0.0;
    g.At(z, &cdf, &pdf);
    EXPECT_NEAR(cdf, 0.5 * std::erfc(-z / std::sqrt(2.0)), 1e-5) << z;
    EXPECT_NEAR(pdf, std::exp(-0.5 * z * z) / std::sqrt(2.0 * M_PI), 1e-5) << z;
  }
}

// The box's blurred indicator: ~1 deep inside a large sharp box, ~0 far from it, and the separable
// product of the three 1-D blurred intervals.
TEST(SegmentationHoleModel, ValueOfABlurredBox) {
  const GaussCdfTable g;
  MarkerHole h = HoleAlong(Vec3(1, 2, 2), 4.0, 6.0);
  const double r = 12.0, sigma = 0.3;
  EXPECT_NEAR(EvaluateHole(h, (r - 3.0) * h.d, r, sigma, g).m, 1.0, 1e-5);
  EXPECT_NEAR(EvaluateHole(h, (r - 3.0) * h.d + 6.0 * h.t1, r, sigma, g).m, 0.0, 1e-5);
  EXPECT_NEAR(EvaluateHole(h, (r + 2.0) * h.d, r, sigma, g).m, 0.0, 1e-5);
  // At the mouth's centre half the blurred interval along d; at an edge of the cross-section half across.
  EXPECT_NEAR(EvaluateHole(h, r * h.d, r, sigma, g).m, 0.5, 1e-4);
  EXPECT_NEAR(EvaluateHole(h, (r - 3.0) * h.d + 4.0 * h.t2, r, sigma, g).m, 0.5, 1e-4);
}

// Partial derivatives against central differences: along d, t1, t2 (s, x, y), in a and L, and the
// frame's rotations (d m / d th1 = x dm/ds - s dm/dx).
TEST(SegmentationHoleModel, DerivativesMatchFiniteDifferences) {
  const GaussCdfTable g;
  const double r = 10.0, sigma = 1.2, eps = 4e-3;  // eps spans several table steps (1/128 sigma)
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const MarkerHole h0 = HoleAlong(Vec3(0.3, -0.8, 0.5), 1.3, 3.0);
  for (int trial = 0; trial < 40; ++trial) {
    const Vec3 e = (r - 2.0 + 3.0 * u(rng)) * h0.d + 3.0 * u(rng) * h0.t1 + 3.0 * u(rng) * h0.t2;
    const HoleValue v = EvaluateHole(h0, e, r, sigma, g);
    const auto m_at = [&](const MarkerHole& h, const Vec3& q, double rr) { return EvaluateHole(h, q, rr, sigma, g).m; };
    const double tol = 2e-3 * (std::abs(v.ds) + std::abs(v.dx) + std::abs(v.dy) + 1e-3);
    EXPECT_NEAR((m_at(h0, e + eps * h0.d, r) - m_at(h0, e - eps * h0.d, r)) / (2 * eps), v.ds, tol);
    EXPECT_NEAR((m_at(h0, e + eps * h0.t1, r) - m_at(h0, e - eps * h0.t1, r)) / (2 * eps), v.dx, tol);
    EXPECT_NEAR((m_at(h0, e + eps * h0.t2, r) - m_at(h0, e - eps * h0.t2, r)) / (2 * eps), v.dy, tol);
    EXPECT_NEAR((m_at(h0, e, r + eps) - m_at(h0, e, r - eps)) / (2 * eps), -v.ds, tol);
    MarkerHole hp = h0, hm = h0;
    hp.a += eps, hm.a -= eps;
    EXPECT_NEAR((m_at(hp, e, r) - m_at(hm, e, r)) / (2 * eps), v.da, tol);
    hp = h0, hm = h0;
    hp.depth += eps, hm.depth -= eps;
    EXPECT_NEAR((m_at(hp, e, r) - m_at(hm, e, r)) / (2 * eps), v.dl, tol);
    const double s = e.dot(h0.d), x = e.dot(h0.t1), y = e.dot(h0.t2);
    hp = h0, hm = h0;
    RotateHole(&hp, eps, 0.0);
    RotateHole(&hm, -eps, 0.0);
    EXPECT_NEAR((m_at(hp, e, r) - m_at(hm, e, r)) / (2 * eps), v.ds * x - v.dx * s, tol);
    hp = h0, hm = h0;
    RotateHole(&hp, 0.0, eps);
    RotateHole(&hm, 0.0, -eps);
    EXPECT_NEAR((m_at(hp, e, r) - m_at(hm, e, r)) / (2 * eps), v.ds * y - v.dy * s, tol);
  }
}

TEST(SegmentationHoleModel, RotationKeepsAnOrthonormalFrame) {
  MarkerHole h = HoleAlong(Vec3(-0.2, 0.1, 0.97), 1.0, 2.0);
  for (int k = 0; k < 50; ++k) RotateHole(&h, 0.13, -0.07);
  EXPECT_NEAR(h.d.norm(), 1.0, 1e-12);
  EXPECT_NEAR(h.t1.norm(), 1.0, 1e-12);
  EXPECT_NEAR(h.d.dot(h.t1), 0.0, 1e-12);
  EXPECT_LT((h.t2 - h.d.cross(h.t1)).norm(), 1e-12);
}

// Whole segmentation of spheres with two box holes each, nearly noise-free: with the holes modelled
// the fits are as exact as the blurred-ball model (the box model is exact for these holes but for
// their roll and the sphere's sag over the mouth).
TEST(SegmentationHoleModel, ModelledHolesFitSpheresWithMarkers) {
  auto scene = testing::MakeLattice({40, 112, 112}, 1, 4, 4, 9.0, 0.1, 0.5, 6.0, 6.0, 2, 17);
  scene.render.imaging.psf_sigma_vox = 1.2;
  scene.render.imaging.snr = 200.0;
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  double masked_rms = 0.0;
  for (bool model : {false, true}) {
    SegmentationOptions o;
    o.refine.model_markers = model;
    const auto res = SegmentScan(v, o);
    ASSERT_EQ(res.scan.particles.size(), scene.particles.size()) << model;
    double e2 = 0.0;
    for (std::int64_t i = 0; i < scene.particles.size(); ++i) {
      double best = 1e9;
      for (std::int64_t j = 0; j < res.scan.particles.size(); ++j)
        best = std::min(best, (res.scan.particles.position_m[j] - scene.particles.position_m[i]).norm() * 1e6);
      e2 += best * best;
    }
    const double rms = std::sqrt(e2 / scene.particles.size());
    std::printf("model_markers %d: centre RMS %.4f voxel\n", model ? 1 : 0, rms);
    if (!model) {
      masked_rms = rms;
      EXPECT_LT(rms, 0.01);
    } else {
      EXPECT_LT(rms, 0.003);  // measured 0.0010 (masked: 0.0038)
      EXPECT_LT(rms, masked_rms);
    }
  }
}

}  // namespace
}  // namespace tomosinter
