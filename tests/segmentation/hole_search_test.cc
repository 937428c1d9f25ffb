// The matched-filter search for marker holes in a voxel fit's residuals (segmentation/hole_search.h).
#include "segmentation/hole_search.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "phantom/render.h"
#include "scene.h"
#include "segmentation/hole_model.h"
#include "segmentation/segment.h"

namespace tomosinter {
namespace {

using refine_detail::EvaluateHole;
using refine_detail::GaussCdfTable;
using refine_detail::HoleAlong;
using refine_detail::HoleCandidate;
using refine_detail::HoleSearchVoxel;
using refine_detail::MarkerHole;
using refine_detail::SearchHoles;

// Residuals of the exact blurred ball over its shell (|u - R| <= 3 sigma + 1): minus the blurred
// holes' solid (contrast 1) plus white noise of `noise`.
std::vector<HoleSearchVoxel> Residuals(double r, double sigma, const std::vector<MarkerHole>& holes, double noise,
                                       unsigned seed) {
  const GaussCdfTable g;
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  const double band = 3.0 * sigma + 1.0;
  const int e = static_cast<int>(std::ceil(r + band));
  // Centre off the grid, as a fitted centre is.
  const Vec3 c(0.31, -0.17, 0.42);
  std::vector<HoleSearchVoxel> out;
  for (int z = -e; z <= e; ++z)
    for (int y = -e; y <= e; ++y)
      for (int x = -e; x <= e; ++x) {
        const Vec3 q = Vec3(x, y, z) - c;
        if (std::abs(q.norm() - r) > band) continue;
        double m = 0.0;
        for (const MarkerHole& h : holes) m += EvaluateHole(h, q, r, sigma, g).m;
        out.push_back({static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z()),
                       static_cast<float>(-m + noise * n01(rng))});
      }
  return out;
}

double AngleDeg(const Vec3& a, const Vec3& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180.0 / M_PI;
}

// Two 2.5 x 3.5 voxel holes in an R 8 sphere at blur 1.5 (the bench's hardest marked case): at SNR
// 10 each is found within a few degrees as one of the two strongest minima (scores -11..-14), far
// beyond the noise extremes (the third minimum, -1.5..-3.5); at SNR 5 still found (-6..-7.5).
TEST(SegmentationHoleSearch, FindsBothHolesOfASmallSphere) {
  const double r = 8.0, sigma = 1.5;
  const std::vector<MarkerHole> holes = {HoleAlong(Vec3(0.2, 0.9, -0.3), 1.25, 3.5),
                                         HoleAlong(Vec3(-0.7, 0.1, 0.6), 1.25, 3.5)};
  for (double snr : {10.0, 5.0}) {
    for (unsigned seed = 1; seed <= 5; ++seed) {
      const auto found = SearchHoles(Residuals(r, sigma, holes, 1.0 / snr, seed), r, sigma, 1.0 / snr, 4);
      ASSERT_GE(found.size(), 2u) << snr << " " << seed;
      for (const MarkerHole& h : holes) {
        const double best = std::min(AngleDeg(found[0].dir, h.d), AngleDeg(found[1].dir, h.d));
        EXPECT_LT(best, 12.0) << "snr " << snr << " seed " << seed;
      }
      EXPECT_LT(found[1].z, snr > 7 ? -9.0 : -5.0) << "snr " << snr << " seed " << seed;
      if (found.size() > 2) {
        EXPECT_GT(found[2].z, -4.0) << "snr " << snr << " seed " << seed;
      }
    }
  }
}

// A large hole (8 x 12 voxels, as seed 003's second marker at 1 um voxels) scores best with the wider template.
TEST(SegmentationHoleSearch, LargeHoleTakesTheWiderTemplate) {
  const double r = 20.0, sigma = 1.0;
  const std::vector<MarkerHole> holes = {HoleAlong(Vec3(0.5, -0.5, 0.7), 2.5, 6.0)};
  const auto found = SearchHoles(Residuals(r, sigma, holes, 0.1, 3), r, sigma, 0.1, 3);
  ASSERT_FALSE(found.empty());
  EXPECT_LT(AngleDeg(found[0].dir, holes[0].d), 5.0);
  EXPECT_GT(found[0].a, 2.0);
  EXPECT_LT(found[0].z, -20.0);
}

// Noise alone: the scores are in robust sigmas, and the strongest minimum over the sphere stays
// above the segmentation's threshold (-3.5) in nearly every sphere.
TEST(SegmentationHoleSearch, NoiseAloneStaysBelowTheThreshold) {
  const double r = 10.0, sigma = 1.2;
  int beyond = 0;
  double sum_min = 0.0;
  constexpr int kTrials = 40;
  for (unsigned seed = 1; seed <= kTrials; ++seed) {
    const auto found = SearchHoles(Residuals(r, sigma, {}, 0.1, 100 + seed), r, sigma, 0.1, 2);
    ASSERT_FALSE(found.empty());
    beyond += found[0].z < -3.5;
    sum_min += found[0].z;
  }
  EXPECT_LE(beyond, 3);
  // The extreme of ~40 nearly independent footprints on the sphere: ~-2.3 on average.
  EXPECT_GT(sum_min / kTrials, -3.2);
  EXPECT_LT(sum_min / kTrials, -1.5);
}

TEST(SegmentationHoleSearch, DegenerateInputsGiveNothing) {
  EXPECT_TRUE(SearchHoles({}, 8.0, 1.0, 0.1, 2).empty());
  const auto vox = Residuals(8.0, 1.0, {}, 0.1, 1);
  EXPECT_TRUE(SearchHoles(vox, 8.0, 1.0, 0.1, 0).empty());
  EXPECT_TRUE(SearchHoles(vox, 8.0, 1.0, 0.0, 2).empty());
  EXPECT_TRUE(SearchHoles(vox, 0.5, 1.0, 0.1, 2).empty());
  EXPECT_TRUE(SearchHoles(std::vector<HoleSearchVoxel>(vox.begin(), vox.begin() + 10), 8.0, 1.0, 0.1, 2).empty());
}

// The whole segmentation reports each sphere's holes (scan.markers, world frame): 16 isolated R 12
// spheres with two 2.5 x 3.5 voxel holes each at blur 1, SNR 10 (measured: 31-32 of 32 within
// 10 degrees, angle RMS 2.3-2.8 degrees, `segmentation_bench cases 2 1 "isolated R 12"`).
TEST(SegmentationHoleSearch, SegmentedScanReportsTheMarkerHoles) {
  testing::LatticeScene scene = testing::MakeLattice({43, 138, 138}, 1, 4, 4, 12.0, 0.1, 0.5, 6.0, 6.0, 2, 17);
  scene.render.imaging.psf_sigma_vox = 1.0;
  scene.render.imaging.snr = 10.0;
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  const auto res = SegmentScan(v, SegmentationOptions{});
  const Scan& scan = res.scan;
  ASSERT_EQ(scan.particles.size(), 16);
  EXPECT_EQ(res.summary.num_markers, scan.markers.size());
  int found = 0, extra = 0;
  double sum2 = 0.0;
  for (std::int64_t k = 0; k < scan.particles.size(); ++k) {
    std::int64_t t = -1;
    for (std::int64_t q = 0; q < scene.particles.size(); ++q)
      if ((scene.particles.position_m[q] - scan.particles.position_m[k]).norm() < 3e-6) t = q;
    ASSERT_GE(t, 0);
    std::vector<Vec3> truth, seen;
    for (std::int64_t m = 0; m < scene.markers.size(); ++m)
      if (scene.markers.particle[m] == scene.particles.id[t]) truth.push_back(scene.markers.direction_body[m]);
    for (std::int64_t m = 0; m < scan.markers.size(); ++m)
      if (scan.markers.particle[m] == scan.particles.id[k]) {
        seen.push_back(scan.markers.direction_body[m]);
        EXPECT_NEAR(scan.markers.direction_body[m].norm(), 1.0, 1e-9);
        EXPECT_GT(scan.markers.width_m[m], 1.5e-6);  // a template's side: 2.5 or 5 voxels
        EXPECT_LT(scan.markers.width_m[m], 6e-6);
      }
    EXPECT_LE(seen.size(), 2u);  // no more than the markers_per_particle default
    for (const Vec3& d : truth) {
      double best = 180.0;
      for (const Vec3& e : seen) best = std::min(best, AngleDeg(d, e));
      if (best < 10.0) ++found, sum2 += best * best;
    }
    for (const Vec3& e : seen) {
      double best = 180.0;
      for (const Vec3& d : truth) best = std::min(best, AngleDeg(d, e));
      extra += best >= 10.0;
    }
  }
  EXPECT_GE(found, 30);
  EXPECT_LE(extra, 2);
  EXPECT_LT(std::sqrt(sum2 / std::max(1, found)), 4.0);
}

}  // namespace
}  // namespace tomosinter
