// Automatic polarity (segmentation.grey.polarity = auto): the phase whose distance-maximum balls
// cover it best is the solid, whatever the volume fraction; the same scan in both polarities gives
// the same spheres.
#include <cmath>

#include <gtest/gtest.h>

#include "phantom/render.h"
#include "scene.h"
#include "segmentation/candidates.h"
#include "segmentation/segment.h"
#include "test_volumes.h"

namespace tomosinter {
namespace {

using testing::MakeLattice;
using testing::NearestSphere;

// g -> (pore + solid) - g: the same scan with bright pores.
VolumeF32 Inverted(const VolumeF32& v, double pore, double solid) {
  VolumeF32 out = v;
  for (auto& x : out.span()) x = static_cast<float>(pore + solid - x);
  return out;
}

TEST(SegmentationPolarity, CoverageFollowsTheSolidNotTheVolumeFraction) {
  // Two spheres in a large pore space (solid fraction ~0.06), and a cubic array of sintered spheres,
  // necks a/R = 0.55 (solid fraction 0.6: the solid is the majority phase).
  const VolumeF32 sparse = testing::RenderSpheres({48, 48, 48}, {{{20.3, 24.1, 23.7}, 8.0}, {{36, 30, 28}, 6.0}}, 1.0, 10.0);
  std::vector<testing::TestSphere> dense;
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i) dense.push_back({{10.2 + 14.0 * i, 9.9 + 14.0 * j, 10.1 + 14.0 * k}, 8.4});
  const VolumeF32 packed = testing::RenderSpheres({62, 62, 62}, dense, 1.0, 10.0);
  GreyLevels levels;  // bright polarity: pore low
  levels.pore = 100.0;
  levels.solid = 200.0;
  levels.threshold = 150.0;
  for (const VolumeF32* v : {&sparse, &packed}) {
    double fraction = 0;
    for (float x : v->span()) fraction += (x - 100.0) / 100.0;
    fraction /= static_cast<double>(v->size());
    const PolarityEstimate bright = EstimatePolarity(*v, levels, CandidateOptions{});
    const PolarityEstimate dark = EstimatePolarity(Inverted(*v, 100.0, 200.0), levels, CandidateOptions{});
    EXPECT_TRUE(bright.confident && bright.bright)
        << "solid fraction " << fraction << ": coverage " << bright.coverage_bright << " / " << bright.coverage_dark;
    EXPECT_TRUE(dark.confident && !dark.bright)
        << "solid fraction " << fraction << ": coverage " << dark.coverage_bright << " / " << dark.coverage_dark;
    EXPECT_GT(bright.coverage_bright, 0.85) << fraction;
    EXPECT_NEAR(bright.coverage_bright, dark.coverage_dark, 0.05) << fraction;  // noise flips sign only
  }
  // No phases: no confident decision.
  EXPECT_FALSE(EstimatePolarity(VolumeF32({32, 32, 32}, 150.0f), levels, CandidateOptions{}).confident);
}

TEST(SegmentationPolarity, AutoGivesTheSameSpheresInBothPolarities) {
  const Shape3 shape{72, 56, 56};
  auto scene = MakeLattice(shape, 3, 2, 2, 9.0, 0.1, 0.5, 1.0, 3.0, 1, 17);
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  const VolumeF32 inv = Inverted(v, scene.render.imaging.pore_grey, scene.render.imaging.solid_grey);
  SegmentationOptions o;
  o.grey.polarity = "auto";
  const auto a = SegmentScan(v, o), b = SegmentScan(inv, o);
  EXPECT_EQ(a.summary.polarity, "bright");
  EXPECT_EQ(b.summary.polarity, "dark");
  EXPECT_EQ(b.summary.polarity_source, "auto");
  EXPECT_NE(b.summary.BriefReport().find("polarity: solid dark (auto"), std::string::npos) << b.summary.BriefReport();
  ASSERT_EQ(a.scan.particles.size(), scene.particles.size());
  ASSERT_EQ(b.scan.particles.size(), scene.particles.size());
  for (std::int64_t k = 0; k < a.scan.particles.size(); ++k) {
    const auto [j, best] = NearestSphere(b.scan.particles, a.scan.particles.position_m[k]);
    // Inversion maps the noise to its negative: the fits agree to their noise, ~0.05 voxel.
    EXPECT_LT(best / v.voxel_size_m(), 0.1);
    EXPECT_NEAR(a.scan.particles.radius_m[k] / v.voxel_size_m(), b.scan.particles.radius_m[j] / v.voxel_size_m(), 0.1);
  }
  EXPECT_EQ(a.summary.num_contacts, b.summary.num_contacts);
  EXPECT_NEAR(a.scan.density_voxels, b.scan.density_voxels, 0.003);
  // A given polarity is kept: the inverted scan read as bright finds none of the spheres.
  SegmentationOptions forced = o;
  forced.grey.polarity = "bright";
  const auto wrong = SegmentScan(inv, forced);
  EXPECT_EQ(wrong.summary.polarity_source, "given");
  int matched = 0;
  for (std::int64_t k = 0; k < wrong.scan.particles.size(); ++k)
    for (std::int64_t t = 0; t < scene.particles.size(); ++t)
      matched += (wrong.scan.particles.position_m[k] - scene.particles.position_m[t]).norm() < 0.5 * scene.particles.radius_m[t];
  EXPECT_LT(matched, scene.particles.size());
  // ... and says so: its "spheres" (inscribed in the pores) fill far less than the bright phase.
  const auto says = [](const SegmentationSummary& s) {
    for (const std::string& w : s.warnings)
      if (w.find("fitted spheres fill only") != std::string::npos && w.find("polarity = dark") != std::string::npos)
        return true;
    return false;
  };
  EXPECT_TRUE(says(wrong.summary)) << wrong.scan.density_particles << " of " << wrong.scan.density_voxels;
  EXPECT_FALSE(says(a.summary)) << a.scan.density_particles << " of " << a.scan.density_voxels;
  EXPECT_FALSE(says(b.summary)) << b.scan.density_particles << " of " << b.scan.density_voxels;
}

TEST(SegmentationPolarity, ManualLevelsSetThePolarity) {
  const VolumeF32 v = testing::RenderSpheres({32, 32, 32}, {{{16.2, 15.8, 16.1}, 8.0}}, 1.0, 5.0, 200.0, 100.0);
  SegmentationOptions o;
  o.grey.method = "manual";
  o.grey.pore_grey = 200;
  o.grey.solid_grey = 100;
  o.grey.polarity = "auto";
  const auto res = SegmentScan(v, o);
  EXPECT_EQ(res.summary.polarity, "dark");
  EXPECT_EQ(res.summary.polarity_source, "manual levels");
  ASSERT_EQ(res.scan.particles.size(), 1);
  o.grey.polarity = "bright";
  EXPECT_THROW(o.Check(), OptionError);
  o.grey.polarity = "sideways";
  try {
    o.Check();
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("segmentation.grey.polarity"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace tomosinter
