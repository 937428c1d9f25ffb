#include "segmentation/refine.h"

#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "segmentation/candidates.h"
#include "segmentation/segment.h"
#include "segmentation/voxel_fit.h"
#include "test_volumes.h"

namespace tomosinter {
namespace {

using testing::RenderSpheres;
using testing::TestSphere;

TEST(SegmentationRefine, FitSphereExactAndRobust) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n01;
  const Vec3 c(1.3, -2.1, 0.7);
  const double r = 11.5;
  std::vector<Vec3> pts;
  for (const Vec3& d : FibonacciDirections(400)) pts.push_back(c + (r + 0.02 * n01(rng)) * d);
  // 15 % gross outliers (marker holes, necks): points 3 voxels inside.
  for (std::size_t i = 0; i < pts.size(); i += 7) pts[i] = c + (pts[i] - c).normalized() * (r - 3.0);
  for (const std::string loss : {"tukey", "huber"}) {
    const SphereFit fit = FitSphere(pts, loss, 3.0);
    ASSERT_TRUE(fit.ok);
    const double tol = loss == "tukey" ? 0.01 : 0.1;  // Huber keeps a bounded outlier influence
    EXPECT_NEAR((fit.centre - c).norm(), 0.0, tol) << loss;
    EXPECT_NEAR(fit.radius, r, tol) << loss;
  }
  const SphereFit fit = FitSphere(pts, "tukey", 3.0);
  EXPECT_LT(fit.num_inliers, static_cast<int>(pts.size()) - 50);
  EXPECT_GT(fit.centre_sigma, 0.0);
  EXPECT_LT(fit.centre_sigma, 0.01);
}

TEST(SegmentationRefine, SingleSphereSubVoxel) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (double blur : {0.7, 1.0, 1.5}) {
    double e_c = 0, e_r = 0;
    const int trials = 4;
    for (int t = 0; t < trials; ++t) {
      const Vec3 c(24 + u(rng), 24 + u(rng), 24 + u(rng));
      const double r = 10.0 + 4.0 * (u(rng) + 0.5);
      const VolumeF32 v = RenderSpheres({48, 48, 48}, {{c, r}}, blur, 10.0, 100, 200, 7 + t);
      GreyLevels g{100, 200, 150, 0, 0, "manual"};
      RefineOptions o;
      RefineStats st;
      const auto out = RefineSpheres(v, {{c.array().round().matrix(), r - 0.7}}, g, o, &st, nullptr);
      ASSERT_EQ(out.size(), 1u);
      ASSERT_TRUE(out[0].valid);
      e_c += (out[0].centre_vox - c).squaredNorm();
      e_r += std::pow(out[0].radius_vox - r, 2);
    }
    EXPECT_LT(std::sqrt(e_c / trials), 0.05) << blur;
    EXPECT_LT(std::sqrt(e_r / trials), 0.05) << blur;
  }
}


// The voxel fit (tabulated blurred-ball profile, subset IRLS, full-shell Newton/chord steps) on
// noise-free spheres: no curvature bias and no table error beyond the partial-volume model mismatch.
TEST(SegmentationRefine, VoxelFitNoiseFreeIsUnbiased) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (double blur : {0.7, 1.5}) {
    for (int t = 0; t < 2; ++t) {
      const Vec3 c(24 + u(rng), 24 + u(rng), 24 + u(rng));
      const double r = 9.0 + 6.0 * (u(rng) + 0.5);
      const VolumeF32 v = RenderSpheres({48, 48, 48}, {{c, r}}, blur, 0.0, 100, 200, 3 + t);
      GreyLevels g{100, 200, 150, 0, 0, "manual"};
      RefineOptions o;
      // The model itself, without the marker-hole prior (which masks the two most negative residual
      // cells even where no hole is: its cost is bounded below).
      o.markers_per_particle = 0;
      const auto out = RefineSpheres(v, {{c.array().round().matrix(), r - 0.7}}, g, o, nullptr, nullptr);
      ASSERT_TRUE(out[0].valid);
      EXPECT_LT((out[0].centre_vox - c).norm(), 0.005) << blur << " r " << r;
      EXPECT_LT(std::abs(out[0].radius_vox - r), 0.005) << blur << " r " << r;
      // With the default prior of two holes and none there: measured up to 0.0098 voxel.
      o.markers_per_particle = 2;
      const auto prior = RefineSpheres(v, {{c.array().round().matrix(), r - 0.7}}, g, o, nullptr, nullptr);
      ASSERT_TRUE(prior[0].valid);
      EXPECT_LT((prior[0].centre_vox - c).norm(), 0.015) << blur << " r " << r;
      EXPECT_LT(std::abs(prior[0].radius_vox - r), 0.015) << blur << " r " << r;
    }
  }
}

// Its covariance predicts its error: over seeded noisy spheres, the RMS of the centre error per axis
// divided by the reported centre sigma is ~1; and it is at least as accurate as the profile fit.
TEST(SegmentationRefine, VoxelFitErrorMatchesCovariance) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  double z2 = 0.0, e_voxel = 0.0, e_profile = 0.0;
  const int trials = 8;
  for (int t = 0; t < trials; ++t) {
    const Vec3 c(24 + u(rng), 24 + u(rng), 24 + u(rng));
    const double r = 10.0 + 4.0 * (u(rng) + 0.5);
    const VolumeF32 v = RenderSpheres({48, 48, 48}, {{c, r}}, 1.0, 20.0, 100, 200, 40 + t);
    GreyLevels g{100, 200, 150, 0, 0, "manual"};
    RefineOptions o;
    const std::vector<Candidate> cand{{c.array().round().matrix(), r - 0.7}};
    const auto fit = RefineSpheres(v, cand, g, o, nullptr, nullptr);
    o.voxel_fit = false;
    const auto profile = RefineSpheres(v, cand, g, o, nullptr, nullptr);
    ASSERT_TRUE(fit[0].valid && profile[0].valid);
    ASSERT_GT(fit[0].centre_sigma_vox, 0.0);
    z2 += (fit[0].centre_vox - c).squaredNorm() / 3.0 / std::pow(fit[0].centre_sigma_vox, 2);
    e_voxel += (fit[0].centre_vox - c).squaredNorm();
    e_profile += (profile[0].centre_vox - c).squaredNorm();
  }
  const double z = std::sqrt(z2 / trials);
  EXPECT_GT(z, 0.5);
  EXPECT_LT(z, 2.0);
  EXPECT_LT(e_voxel, e_profile);
}

// PropagateNeighbourErrors on a pair with given sensitivities: two sweeps of var_c = s_c^2 + (cc
// s_c,k^2 + cr s_r,k^2) / 3 and var_R = s_r^2 + rc s_c,k^2 + rr s_r,k^2, the neighbour's marginal
// variances from the first sweep in the second; an invalid neighbour and a sphere without
// sensitivities add nothing.
TEST(SegmentationRefine, NeighbourErrorsPropagateInTwoSweeps) {
  std::vector<RefinedSphere> s(3);
  for (auto& r : s) r.valid = true, r.centre_sigma_vox = 0.02, r.radius_sigma_vox = 0.01;
  s[0].sensitivity = {{1, 0.3f, 0.6f, 0.2f, 0.1f}, {2, 1.0f, 1.0f, 1.0f, 1.0f}};
  s[1].sensitivity = {{0, 0.15f, 0.0f, 0.0f, 0.4f}};
  s[2].valid = false;
  PropagateNeighbourErrors(&s);
  const double c2 = 0.02 * 0.02, r2 = 0.01 * 0.01;
  // First sweep.
  const double vc0 = c2 + (0.3 * c2 + 0.6 * r2) / 3.0, vr0 = r2 + 0.2 * c2 + 0.1 * r2;
  const double vc1 = c2 + 0.15 * c2 / 3.0, vr1 = r2 + 0.4 * r2;
  // Second sweep from those.
  EXPECT_NEAR(s[0].centre_sigma_marginal_vox, std::sqrt(c2 + (0.3 * vc1 + 0.6 * vr1) / 3.0), 1e-9);
  EXPECT_NEAR(s[0].radius_sigma_marginal_vox, std::sqrt(r2 + 0.2 * vc1 + 0.1 * vr1), 1e-9);
  EXPECT_NEAR(s[1].centre_sigma_marginal_vox, std::sqrt(c2 + 0.15 * vc0 / 3.0), 1e-9);
  EXPECT_NEAR(s[1].radius_sigma_marginal_vox, std::sqrt(r2 + 0.4 * vr0), 1e-9);
  EXPECT_DOUBLE_EQ(s[2].centre_sigma_marginal_vox, 0.02);  // no sensitivities: its own sigma
}

// In a packing each fit holds its neighbours' spheres fixed, so its own sigma leaves out their
// errors (an independent PSF 1.5, SNR 10 packing: the fits spread 1.27x their sigma over four noise
// realisations). The reported (marginal) sigma propagates them (PropagateNeighbourErrors): here a
// 3 x 3 x 3 cluster of touching spheres R ~ 8 (lenses of a ~ 1.6), blur 1.5, SNR 10, six noise
// seeds; the spread per axis about each sphere's mean fit, against the RMS sigma.
TEST(SegmentationRefine, PackingSigmaIncludesTheNeighboursErrors) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  std::vector<TestSphere> truth;
  const double spacing = 15.7;
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i)
        truth.push_back({Vec3(16.3 + spacing * i + 0.2 * u(rng), 16.1 + spacing * j + 0.2 * u(rng),
                              16.2 + spacing * k + 0.2 * u(rng)),
                         8.0 + 0.2 * u(rng)});
  const std::size_t n = truth.size();
  constexpr int kSeeds = 12;
  std::vector<std::vector<Vec3>> fits(n);
  double s2_cond = 0.0, s2_marg = 0.0;
  int count = 0;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    const VolumeF32 v = RenderSpheres({64, 64, 64}, truth, 1.5, 10.0, 100, 200, 300 + seed);
    GreyLevels g{100, 200, 150, 0, 0, "manual"};
    std::vector<Candidate> cand;
    for (const auto& t : truth) cand.push_back({t.centre_vox.array().round().matrix(), t.radius_vox - 0.7});
    const auto fit = RefineSpheres(v, cand, g, RefineOptions{}, nullptr, nullptr);
    ASSERT_EQ(fit.size(), n);
    for (std::size_t i = 0; i < n; ++i) {
      ASSERT_TRUE(fit[i].valid) << i;
      ASSERT_GT(fit[i].centre_sigma_vox, 0.0);
      EXPECT_GE(fit[i].centre_sigma_marginal_vox, fit[i].centre_sigma_vox) << i;
      EXPECT_GE(fit[i].radius_sigma_marginal_vox, fit[i].radius_sigma_vox) << i;
      fits[i].push_back(fit[i].centre_vox);
      s2_cond += std::pow(fit[i].centre_sigma_vox, 2);
      s2_marg += std::pow(fit[i].centre_sigma_marginal_vox, 2);
      ++count;
    }
  }
  double spread2 = 0.0;
  for (const auto& f : fits) {
    Vec3 mean = Vec3::Zero();
    for (const Vec3& c : f) mean += c / kSeeds;
    for (const Vec3& c : f) spread2 += (c - mean).squaredNorm() / (3.0 * (kSeeds - 1));
  }
  const double spread = std::sqrt(spread2 / n);
  const double ratio_cond = spread / std::sqrt(s2_cond / count), ratio_marg = spread / std::sqrt(s2_marg / count);
  std::printf("spread %.4f voxel per axis; / conditional sigma %.3f, / marginal sigma %.3f\n", spread, ratio_cond,
              ratio_marg);
  EXPECT_LT(std::abs(ratio_marg - 1.0), std::abs(ratio_cond - 1.0));
  EXPECT_GT(ratio_marg, 0.8);
  EXPECT_LT(ratio_marg, 1.2);
}

// The voxel fit's two kernels for its normal equations (AVX2 + FMA, chosen at run time, and the
// portable one) give the same fits: three touching spheres with noise (neighbours modelled, masks),
// so every stage of the fit runs on both.
TEST(SegmentationRefine, VoxelFitKernelsAgree) {
  const std::vector<TestSphere> s{{Vec3(20.3, 24.1, 23.8), 9.6}, {Vec3(39.1, 24.4, 24.2), 9.3}, {Vec3(29.6, 40.2, 24.1), 9.8}};
  const VolumeF32 v = RenderSpheres({60, 60, 48}, s, 1.2, 10.0, 100, 200, 11);
  GreyLevels g{100, 200, 150, 0, 0, "manual"};
  RefineOptions o;
  std::vector<Candidate> cand;
  for (const TestSphere& t : s) cand.push_back({t.centre_vox.array().round().matrix(), t.radius_vox - 0.7});
  const bool available = refine_detail::UseVectorKernel(false);
  const auto portable = RefineSpheres(v, cand, g, o, nullptr, nullptr);
  refine_detail::UseVectorKernel(true);
  // The portable kernel's fits are fits on every CPU; the comparison needs the other kernel.
  ASSERT_EQ(portable.size(), s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    ASSERT_TRUE(portable[i].valid) << i;
    EXPECT_LT((portable[i].centre_vox - s[i].centre_vox).norm(), 0.1) << i;
    EXPECT_NEAR(portable[i].radius_vox, s[i].radius_vox, 0.1) << i;
  }
  if (!available) GTEST_SKIP() << "no AVX2/FMA on this CPU: the portable kernel only (checked above)";
  const auto vector = RefineSpheres(v, cand, g, o, nullptr, nullptr);
  ASSERT_EQ(portable.size(), vector.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    ASSERT_TRUE(vector[i].valid) << i;
    EXPECT_LT((portable[i].centre_vox - vector[i].centre_vox).norm(), 1e-6) << i;
    EXPECT_NEAR(portable[i].radius_vox, vector[i].radius_vox, 1e-6) << i;
    EXPECT_NEAR(portable[i].centre_sigma_vox, vector[i].centre_sigma_vox, 1e-6 * portable[i].centre_sigma_vox) << i;
  }
}

// Auto profile count: 2 pi R^2 within [min_directions, max_directions]; with the voxel fit, which
// measures the sphere from its shell, the profiles only start it and stop at max_start_directions.
// The two modes agree on the sphere: the start's cap does not move the voxel fit's result.
TEST(SegmentationRefine, AutoDirectionsCapWithTheVoxelFit) {
  const Vec3 c(24.3, 23.8, 24.1);
  const double r = 15.0;  // 2 pi R^2 = 1414
  const VolumeF32 v = RenderSpheres({48, 48, 48}, {{c, r}}, 1.0, 20.0, 100, 200, 9);
  GreyLevels g{100, 200, 150, 0, 0, "manual"};
  const std::vector<Candidate> cand{{c.array().round().matrix(), r - 0.7}};
  RefineOptions o;
  const auto capped = RefineSpheres(v, cand, g, o, nullptr, nullptr);
  ASSERT_TRUE(capped[0].valid);
  EXPECT_EQ(capped[0].num_directions, o.max_start_directions);
  o.max_start_directions = o.max_directions;
  const auto full = RefineSpheres(v, cand, g, o, nullptr, nullptr);
  ASSERT_TRUE(full[0].valid);
  EXPECT_EQ(full[0].num_directions, o.max_directions);
  EXPECT_LT((capped[0].centre_vox - full[0].centre_vox).norm(), 0.02);
  EXPECT_LT(std::abs(capped[0].radius_vox - full[0].radius_vox), 0.01);
  o.voxel_fit = false;  // the profile fit is the measurement: max_directions
  o.max_start_directions = 100;
  const auto profile = RefineSpheres(v, cand, g, o, nullptr, nullptr);
  ASSERT_TRUE(profile[0].valid);
  EXPECT_EQ(profile[0].num_directions, o.max_directions);
  o.max_start_directions = o.min_directions - 1;
  EXPECT_THROW(o.Check(), OptionError);
}

// A second candidate inside a sphere (from a fat neck or lens: seen on the noise-free render of the
// bundled sample, a radius-9 fit standing 8.5 voxels from the centre of a radius-14 sphere) gives no
// second particle: a fit whose centre lies inside another sphere is a duplicate, whatever its radius.
TEST(SegmentationRefine, CandidateInsideASphereIsNoSecondParticle) {
  const Vec3 c(30.2, 29.7, 30.4);
  const double r = 14.0;
  for (double off : {4.0, 8.5, 11.0}) {
    for (double snr : {0.0, 10.0}) {
      const VolumeF32 v = RenderSpheres({60, 60, 60}, {{c, r}}, 1.0, snr, 100, 200, 5);
      GreyLevels g{100, 200, 150, 0, 0, "manual"};
      RefineOptions o;
      const std::vector<Candidate> cand{{c.array().round().matrix(), r - 0.7},
                                        {(c + Vec3(off, 0.5, -0.3)).array().round().matrix(), 9.0}};
      const auto out = RefineSpheres(v, cand, g, o, nullptr, nullptr);
      int valid = 0;
      for (const auto& s : out) {
        if (!s.valid) continue;
        ++valid;
        EXPECT_LT((s.centre_vox - c).norm(), 0.1) << "offset " << off << " SNR " << snr;
      }
      EXPECT_EQ(valid, 1) << "offset " << off << " SNR " << snr;
    }
  }
}

TEST(SegmentationRefine, SphereWithoutADistanceMaximumIsFoundInUnexplainedSolid) {
  // A sphere of R 8.2 joined to five larger neighbours by plain lenses of a = 3.7-4.9 (a/R
  // 0.45-0.6; the geometry of the independent phantom's 96^3 render, seed 1, where it was the one
  // sphere missed): the distance transform has no maximum of its own there, so no candidate. The
  // solid no fitted sphere explains gives it a start (candidates.h, UnexplainedSolidStarts); before, the
  // scan had five particles. Blur 1.5, noise-free and SNR 10.
  const Vec3 o(30.0, 46.0, 10.0);
  const std::vector<TestSphere> spheres{{Vec3(58.72, 82.23, 34.15) - o, 8.16}, {Vec3(52.28, 76.17, 51.37) - o, 13.69},
                                        {Vec3(43.61, 83.40, 32.29) - o, 8.80}, {Vec3(53.90, 66.06, 28.37) - o, 11.99},
                                        {Vec3(60.56, 97.63, 27.00) - o, 10.74}, {Vec3(69.31, 72.81, 41.28) - o, 9.34}};
  for (double noise : {0.0, 10.0}) {
    const VolumeF32 v = RenderSpheres({60, 70, 64}, spheres, 1.5, noise, 100, 200, 3);
    const auto res = SegmentScan(v, SegmentationOptions{});
    EXPECT_EQ(res.summary.num_from_solid, 1) << "noise " << noise;
    ASSERT_EQ(res.scan.particles.size(), 6) << "noise " << noise;
    double best = 1e9, r_best = 0.0;
    for (std::int64_t k = 0; k < 6; ++k) {
      const double e = (res.scan.particles.position_m[k] - spheres[0].centre_vox).norm();
      if (e < best) best = e, r_best = res.scan.particles.radius_m[k];
    }
    // Five fat lenses leave little of its shell: noise-free 0.12 voxel off, at SNR 10 0.34 off and
    // 0.21 small (its neighbours within 0.1).
    EXPECT_LT(best, noise > 0 ? 0.5 : 0.15) << "noise " << noise;
    EXPECT_NEAR(r_best, spheres[0].radius_vox, noise > 0 ? 0.3 : 0.1) << "noise " << noise;
  }
}

}  // namespace
}  // namespace tomosinter
