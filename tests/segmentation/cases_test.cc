// Degenerate inputs, options, and the pre-processing pieces.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "segmentation/filters.h"
#include "segmentation/segment.h"
#include "test_volumes.h"

namespace tomosinter {
namespace {

using testing::RenderSpheres;

TEST(SegmentationCases, EmptyVolumeThrows) {
  EXPECT_THROW(SegmentScan(VolumeF32(), SegmentationOptions{}), InputError);
}

TEST(SegmentationCases, NoiseOnlyVolumeGivesNoParticlesAndAWarning) {
  VolumeF32 v({32, 32, 32}, 100.0f);
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0.0f, 5.0f);
  for (auto& x : v.span()) x += n(rng);
  const auto res = SegmentScan(v, SegmentationOptions{});
  EXPECT_EQ(res.scan.particles.size(), 0);
  EXPECT_FALSE(res.summary.warnings.empty());
  const auto constant = SegmentScan(VolumeF32({16, 16, 16}, 7.0f), SegmentationOptions{});
  EXPECT_EQ(constant.scan.particles.size(), 0);
  EXPECT_FALSE(constant.summary.warnings.empty());
}

TEST(SegmentationCases, AllSolidWithManualLevels) {
  SegmentationOptions o;
  o.grey.method = "manual";
  o.grey.pore_grey = 100;
  o.grey.solid_grey = 200;
  const auto res = SegmentScan(VolumeF32({32, 32, 32}, 200.0f), o);
  EXPECT_EQ(res.scan.particles.size(), 0);
  EXPECT_NEAR(res.scan.density_voxels, 1.0, 1e-9);
  const auto pore = SegmentScan(VolumeF32({32, 32, 32}, 100.0f), o);
  EXPECT_EQ(pore.scan.particles.size(), 0);
  EXPECT_NEAR(pore.scan.density_voxels, 0.0, 1e-9);
}

TEST(SegmentationCases, SolidAboveTheLargestRadiusStaysDropped) {
  // A solid body above candidates.max_radius_vox (a holder, an all-solid region) has its distance
  // maximum dropped with a warning; the search for spheres in unexplained solid (candidates.h) must
  // not fit it after all: it skips solid larger than 1.5x the largest sphere.
  std::vector<testing::TestSphere> spheres{{Vec3(40.2, 40.1, 39.8), 24.0}};
  for (int k = 0; k < 4; ++k) spheres.push_back({Vec3(10.3 + 60.0 * (k % 2), 10.2 + 60.0 * (k / 2), 70.1), 7.0});
  const VolumeF32 v = RenderSpheres({82, 82, 82}, spheres, 1.0, 10.0);
  SegmentationOptions o;
  o.candidates.max_radius_vox = 16.0;
  const auto res = SegmentScan(v, o);
  EXPECT_EQ(res.summary.num_from_solid, 0);
  ASSERT_EQ(res.scan.particles.size(), 4);
  for (std::int64_t k = 0; k < 4; ++k) EXPECT_NEAR(res.scan.particles.radius_m[k], 7.0, 0.2);
  bool warned = false;
  for (const auto& w : res.summary.warnings) warned = warned || w.find("max_radius_vox") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(SegmentationCases, SolidThatIsNoSpheresIsWarnedAbout) {
  // An irregular network (smoothed noise above its median: no spheres at all). Most of its solid is
  // unexplained by whatever spheres are fitted, so the search for missed spheres in it is given up
  // (its lists would grow with the volume: 8 GB at 2048^3) and the scan says why.
  VolumeF32 f({64, 64, 64}, 0.0f);
  std::mt19937 rng(11);
  std::normal_distribution<float> n01(0.0f, 1.0f);
  for (auto& x : f.span()) x = n01(rng);
  GaussianSmooth(f, 3.0);
  for (auto& x : f.span()) x = x > 0.0f ? 1.0f : 0.0f;
  GaussianSmooth(f, 1.0);
  for (auto& x : f.span()) x = 100.0f + 100.0f * x + 5.0f * n01(rng);
  const auto res = SegmentScan(f, SegmentationOptions{});
  bool warned = false;
  for (const auto& w : res.summary.warnings) warned = warned || w.find("no fitted sphere explains") != std::string::npos;
  EXPECT_TRUE(warned);
  EXPECT_EQ(res.summary.num_from_solid, 0);
}

TEST(SegmentationCases, OneSphereInMetres) {
  const Vec3 c(20.3, 21.7, 19.6);
  VolumeF32 v = RenderSpheres({40, 40, 40}, {{c, 9.0}}, 1.0, 5.0);
  v.set_voxel_size_m(2e-6);
  v.set_origin_m(Vec3(1e-3, 0, -1e-3));
  const auto res = SegmentScan(v, SegmentationOptions{});
  ASSERT_EQ(res.scan.particles.size(), 1);
  const Vec3 truth_m = Vec3(1e-3, 0, -1e-3) + 2e-6 * c;
  EXPECT_LT((res.scan.particles.position_m[0] - truth_m).norm(), 0.1 * 2e-6);
  EXPECT_NEAR(res.scan.particles.radius_m[0], 9.0 * 2e-6, 0.1 * 2e-6);
  EXPECT_EQ(res.scan.particles.flags[0] & kParticleTouchesBorder, 0u);
  ASSERT_EQ(res.scan.particles.quality.size(), 1u);
  EXPECT_GT(res.scan.particles.quality[0].num_profiles, 100);
  EXPECT_GT(res.scan.particles.quality[0].centre_sigma_m, 0.0);
  EXPECT_TRUE(res.scan.contacts.empty());
  EXPECT_NEAR(res.scan.coordination_all, 0.0, 1e-12);
}

TEST(SegmentationCases, SpheresCutByTheBorder) {
  // One sphere cut by the x = 0 face (centre 4 voxels inside), one by the z face; one inside.
  const std::vector<testing::TestSphere> s{{{4.0, 24.0, 24.0}, 10.0}, {{30.0, 20.0, 45.0}, 8.0}, {{30.0, 30.0, 16.0}, 8.0}};
  const VolumeF32 v = RenderSpheres({48, 48, 48}, s, 1.0, 8.0);
  const auto res = SegmentScan(v, SegmentationOptions{});
  ASSERT_EQ(res.scan.particles.size(), 3);
  int border = 0;
  for (std::int64_t k = 0; k < 3; ++k) {
    const Vec3 p = res.scan.particles.position_m[k] * 1e6;  // voxel size 1 m? no: default 1.0 m
    (void)p;
    border += (res.scan.particles.flags[k] & kParticleTouchesBorder) ? 1 : 0;
  }
  EXPECT_EQ(border, 2);
  for (const auto& t : s) {
    double best = 1e9, dr = 0;
    for (std::int64_t k = 0; k < 3; ++k) {
      const double d = (res.scan.particles.position_m[k] - t.centre_vox).norm();
      if (d < best) best = d, dr = res.scan.particles.radius_m[k] - t.radius_vox;
    }
    EXPECT_LT(best, 0.2);
    EXPECT_LT(std::abs(dr), 0.2);
  }
}

TEST(SegmentationCases, RadiusThreeSphere) {
  const Vec3 c(12.2, 11.8, 12.4);
  const VolumeF32 v = RenderSpheres({24, 24, 24}, {{c, 3.0}, {{12, 12, 12 + 100}, 1}}, 0.7, 5.0);
  SegmentationOptions o;
  o.grey.method = "manual";  // a single tiny sphere has too few solid voxels for a histogram peak
  o.grey.pore_grey = 100;
  o.grey.solid_grey = 200;
  const auto res = SegmentScan(v, o);
  ASSERT_EQ(res.scan.particles.size(), 1) << res.summary.BriefReport();
  EXPECT_LT((res.scan.particles.position_m[0] - c).norm(), 0.1);
  EXPECT_NEAR(res.scan.particles.radius_m[0], 3.0, 0.15);
}

TEST(SegmentationCases, NaNIsAClearErrorOrReplaced) {
  VolumeF32 v = RenderSpheres({32, 32, 32}, {{{16, 16, 16}, 8.0}}, 1.0, 5.0);
  v(3, 4, 5) = std::numeric_limits<float>::quiet_NaN();
  try {
    SegmentScan(v, SegmentationOptions{});
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("NaN"), std::string::npos);
  }
  SegmentationOptions o;
  o.grey.replace_non_finite = true;
  const auto res = SegmentScan(v, o);
  EXPECT_EQ(res.scan.particles.size(), 1);
}

TEST(SegmentationCases, InvertedGreyLevelsWithDarkPolarity) {
  const Vec3 c(16.4, 15.6, 16.1);
  const VolumeF32 v = RenderSpheres({32, 32, 32}, {{c, 8.0}}, 1.0, 5.0, 200.0, 100.0);  // pores bright
  SegmentationOptions o;
  o.grey.polarity = "dark";
  const auto res = SegmentScan(v, o);
  ASSERT_EQ(res.scan.particles.size(), 1);
  EXPECT_LT((res.scan.particles.position_m[0] - c).norm(), 0.1);
  EXPECT_NEAR(res.scan.particles.radius_m[0], 8.0, 0.1);
  EXPECT_GT(res.summary.grey.pore, res.summary.grey.solid);
}

TEST(SegmentationCases, CropKeepsTheWorldFrame) {
  const std::vector<testing::TestSphere> s{{{14.3, 15.2, 16.1}, 7.0}, {{40.0, 40.0, 40.0}, 7.0}};
  const VolumeF32 v = RenderSpheres({56, 56, 56}, s, 1.0, 5.0);
  SegmentationOptions o;
  o.crop.enabled = true;
  o.crop.lo = {2, 3, 4};
  o.crop.hi = {30, 30, 30};
  const auto res = SegmentScan(v, o);
  ASSERT_EQ(res.scan.particles.size(), 1);
  EXPECT_LT((res.scan.particles.position_m[0] - s[0].centre_vox).norm(), 0.1);
  o.crop.hi = {60, 30, 30};
  EXPECT_THROW(SegmentScan(v, o), InputError);
}

TEST(SegmentationCases, ProgressCallbackStops) {
  const VolumeF32 v = RenderSpheres({32, 32, 32}, {{{16, 16, 16}, 8.0}}, 1.0, 5.0);
  int calls = 0;
  const auto res = SegmentScan(v, SegmentationOptions{}, [&](const ProgressEvent&) { return ++calls < 2; });
  EXPECT_EQ(res.summary.termination, "stopped");
  EXPECT_GE(calls, 2);
  int all = 0;
  const auto full = SegmentScan(v, SegmentationOptions{}, [&](const ProgressEvent& e) {
    EXPECT_LE(e.fraction, 1.0);
    ++all;
    return true;
  });
  EXPECT_EQ(full.summary.termination, "completed");
  EXPECT_GT(all, calls);
}

TEST(SegmentationCases, OptionsCheckNamesTheValue) {
  SegmentationOptions o;
  EXPECT_NO_THROW(o.Check());
  auto expect_bad = [](SegmentationOptions bad, const std::string& key) {
    try {
      bad.Check();
      FAIL() << key;
    } catch (const OptionError& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  { auto b = o; b.denoise.method = "bilateral"; expect_bad(b, "segmentation.denoise.method"); }
  { auto b = o; b.grey.method = "manual"; expect_bad(b, "segmentation.grey.solid_grey"); }
  { auto b = o; b.candidates.min_radius_vox = 0; expect_bad(b, "segmentation.candidates.min_radius_vox"); }
  { auto b = o; b.refine.iterations = 0; expect_bad(b, "segmentation.refine.iterations"); }
  { auto b = o; b.refine.interpolation = "nearest"; expect_bad(b, "segmentation.refine.interpolation"); }
  { auto b = o; b.contacts.search_gap_vox = 0.1; expect_bad(b, "segmentation.contacts.search_gap_vox"); }
  { auto b = o; b.measure.roi_hi = {1, 0, 0}; b.measure.roi_lo = {2, 0, 0}; expect_bad(b, "segmentation.measure.roi_hi"); }
  { auto b = o; b.slabs.slab_slices = -1; expect_bad(b, "segmentation.slabs.slab_slices"); }
  { auto b = o; b.rings.median_width_vox = 4; expect_bad(b, "segmentation.rings.median_width_vox"); }
}

TEST(SegmentationFilters, TwoGaussianLevels) {
  // Histogram of two Gaussian phases plus a uniform partial-volume population between them.
  std::mt19937 rng(2);
  std::normal_distribution<double> pore(1000.0, 40.0), solid(3000.0, 40.0);
  std::uniform_real_distribution<double> mix(1000.0, 3000.0);
  VolumeF32 v({100, 100, 30});
  std::int64_t i = 0;
  for (auto& x : v.span()) {
    const int k = static_cast<int>(i++ % 10);
    x = static_cast<float>(k < 4 ? pore(rng) : k < 9 ? solid(rng) : mix(rng));
  }
  for (const std::string method : {"gaussian2", "otsu"}) {
    GreyLevelOptions o;
    o.method = method;
    const GreyLevels g = EstimateGreyLevels(ComputeHistogramOf(v, 512), o);
    EXPECT_NEAR(g.pore, 1000.0, method == "otsu" ? 8.0 : 3.0) << method;
    EXPECT_NEAR(g.solid, 3000.0, method == "otsu" ? 8.0 : 3.0) << method;
    o.polarity = "dark";
    const GreyLevels d = EstimateGreyLevels(ComputeHistogramOf(v, 512), o);
    EXPECT_NEAR(d.pore, 3000.0, 8.0);
  }
}

TEST(SegmentationFilters, FillSmallHolesKeepsOpenPores) {
  Volume<std::uint8_t> m({20, 20, 20}, 1);
  m(10, 10, 10) = 0;                                  // closed 1-voxel pore
  for (int x = 0; x < 6; ++x) m(x, 5, 5) = 0;         // open channel from the x = 0 face
  for (int k = 0; k < 3; ++k) m(15, 15, 13 + k) = 0;  // closed 3-voxel pore
  EXPECT_EQ(FillSmallHoles(m, 10, {true, true, true, true, true, true}), 4);
  EXPECT_EQ(m(10, 10, 10), 1);
  EXPECT_EQ(m(15, 15, 14), 1);
  EXPECT_EQ(m(3, 5, 5), 0);
  m(10, 10, 10) = 0;
  EXPECT_EQ(FillSmallHoles(m, 1, {true, true, true, true, true, true}), 0);  // size limit is strict
}

// Reference: breadth-first labelling of the zeros, 6-connected.
std::int64_t FillSmallHolesReference(Volume<std::uint8_t>& m, std::int64_t max_voxels) {
  const std::int64_t nx = m.nx(), ny = m.ny(), nz = m.nz();
  Volume<std::int32_t> label(m.shape(), -1);
  std::int64_t filled = 0;
  int next = 0;
  for (std::int64_t z = 0; z < nz; ++z)
    for (std::int64_t y = 0; y < ny; ++y)
      for (std::int64_t x = 0; x < nx; ++x) {
        if (m(x, y, z) != 0 || label(x, y, z) >= 0) continue;
        std::vector<std::array<std::int64_t, 3>> comp{{x, y, z}};
        label(x, y, z) = next;
        bool open = false;
        for (std::size_t h = 0; h < comp.size(); ++h) {
          const auto [a, b, c] = comp[h];
          open = open || a == 0 || b == 0 || c == 0 || a == nx - 1 || b == ny - 1 || c == nz - 1;
          const std::int64_t d[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
          for (const auto& o : d) {
            const std::int64_t p = a + o[0], q = b + o[1], r = c + o[2];
            if (!m.Contains(p, q, r) || m(p, q, r) != 0 || label(p, q, r) >= 0) continue;
            label(p, q, r) = next;
            comp.push_back({p, q, r});
          }
        }
        ++next;
        if (!open && static_cast<std::int64_t>(comp.size()) < max_voxels) {
          for (const auto& v : comp) m(v[0], v[1], v[2]) = 1;
          filled += static_cast<std::int64_t>(comp.size());
        }
      }
  return filled;
}

TEST(SegmentationFilters, FillSmallHolesMatchesReference) {
  std::mt19937 rng(9);
  for (double p : {0.1, 0.3, 0.45}) {
    std::bernoulli_distribution pore(p);
    Volume<std::uint8_t> a({17, 13, 11}, 1);
    for (auto& v : a.span()) v = pore(rng) ? 0 : 1;
    Volume<std::uint8_t> b = a;
    const auto fa = FillSmallHoles(a, 6, {true, true, true, true, true, true});
    const auto fb = FillSmallHolesReference(b, 6);
    EXPECT_EQ(fa, fb) << p;
    EXPECT_GT(fb, 0) << p;
    for (std::int64_t i = 0; i < a.size(); ++i) ASSERT_EQ(a.data()[i], b.data()[i]) << p << " voxel " << i;
  }
}

TEST(SegmentationFilters, DenoiseReducesNoise) {
  VolumeF32 v({24, 24, 24}, 10.0f);
  std::mt19937 rng(4);
  std::normal_distribution<float> n(0.0f, 1.0f);
  for (auto& x : v.span()) x += n(rng);
  auto stddev = [](const VolumeF32& a) {
    double s = 0, s2 = 0;
    for (float x : a.span()) s += x, s2 += x * x;
    const double m = s / a.size();
    return std::sqrt(s2 / a.size() - m * m);
  };
  for (const std::string method : {"median", "gaussian"}) {
    DenoiseOptions o;
    o.method = method;
    const VolumeF32 d = Denoise(v, o);
    ASSERT_EQ(d.shape(), v.shape());
    EXPECT_LT(stddev(d), 0.6 * stddev(v)) << method;
  }
}

TEST(SegmentationFilters, RingSuppressionRemovesARing) {
  VolumeF32 v({48, 48, 8}, 0.0f);
  for (std::int64_t z = 0; z < 8; ++z)
    for (std::int64_t y = 0; y < 48; ++y)
      for (std::int64_t x = 0; x < 48; ++x) {
        const double r = std::hypot(x - 23.5, y - 23.5);
        v(x, y, z) = static_cast<float>(std::exp(-0.5 * (r - 12.0) * (r - 12.0) / 0.5));
      }
  RingOptions o;
  o.enabled = true;
  SuppressRings(v, o);
  double mx = 0;
  for (float x : v.span()) mx = std::max(mx, std::abs(static_cast<double>(x)));
  EXPECT_LT(mx, 0.25);
}

// 16-bit data whose pore noise reaches 0 (clipped) get a warning that names the share and the limit;
// the same scan with an offset that keeps the noise in range gets none, and both still find the sphere;
// a field-of-view mask at 0 gets its own warning.
TEST(SegmentationCases, ClippedDataAreWarnedAboutAndMasksLeftOut) {
  const Vec3 c(20.3, 21.7, 19.6);
  const VolumeF32 f = RenderSpheres({40, 40, 40}, {{c, 9.0}}, 1.0, 10.0, 100.0, 200.0, 3);  // noise sigma 10
  for (double offset : {-85.0, 1000.0}) {  // pore 15 (1.5 sigmas above 0: ~7 % of it clipped) or 1,100
    VolumeU16 v(f.shape());
    for (std::int64_t i = 0; i < f.size(); ++i)
      v.data()[i] = static_cast<std::uint16_t>(std::clamp(std::lround(f.data()[i] + offset), 0L, 65535L));
    const auto res = SegmentScan(AnyVolume(v), SegmentationOptions{});
    EXPECT_EQ(res.scan.particles.size(), 1) << "offset " << offset;
    bool warned = false;
    for (const std::string& w : res.summary.warnings)
      if (w.find("at the data type's limit 0 (clipped)") != std::string::npos) warned = true;
    EXPECT_EQ(warned, offset < 0) << "offset " << offset;
  }
  // A field-of-view mask (the corners outside the reconstruction's circle at 0, noise far from 0) is
  // named as a mask, not as clipping, and the sphere is still found.
  VolumeU16 v(f.shape());
  for (std::int64_t z = 0; z < 40; ++z)
    for (std::int64_t y = 0; y < 40; ++y)
      for (std::int64_t x = 0; x < 40; ++x) {
        const bool outside = std::hypot(x - 19.5, y - 19.5) > 19.5;
        v(x, y, z) = outside ? 0 : static_cast<std::uint16_t>(std::lround(f(x, y, z) + 1000.0));
      }
  const auto res = SegmentScan(AnyVolume(v), SegmentationOptions{});
  EXPECT_EQ(res.scan.particles.size(), 1);
  bool mask = false, clipped = false;
  for (const std::string& w : res.summary.warnings) {
    mask = mask || w.find("in contiguous regions (a mask") != std::string::npos;
    clipped = clipped || w.find("(clipped)") != std::string::npos;
  }
  EXPECT_TRUE(mask);
  EXPECT_FALSE(clipped);
  EXPECT_NEAR(res.summary.grey.pore, 1100.0, 3.0);
  EXPECT_NEAR(res.summary.grey.solid, 1200.0, 3.0);
  // Float data masked at exactly 0, two noise sigmas below the pore: the mask is not a phase, so the
  // pore level stays the data's (100) instead of being pulled toward 0 (the trimmed mean keeps voxels
  // within 4 sigmas).
  VolumeF32 g = RenderSpheres({40, 40, 40}, {{c, 9.0}}, 1.0, 50.0, 100.0, 400.0, 5);
  for (std::int64_t z = 0; z < 40; ++z)
    for (std::int64_t y = 0; y < 40; ++y)
      for (std::int64_t x = 0; x < 40; ++x)
        if (std::hypot(x - 19.5, y - 19.5) > 19.5) g(x, y, z) = 0.0f;
  const auto fres = SegmentScan(g, SegmentationOptions{});
  EXPECT_EQ(fres.scan.particles.size(), 1);
  EXPECT_NEAR(fres.summary.grey.pore, 100.0, 5.0);
}

// Rings on a sphere packing: the suppression removes most of an added ring pattern and leaves the
// spheres alone. The structure's own mean grey per radius is not smooth over a few radius bins (a
// few spheres per bin), and a profile from that mean read it as rings (max change 4.4 % of the
// contrast on the ring-free volume, against 1.8 % now).
TEST(SegmentationFilters, RingSuppressionKeepsTheStructure) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<testing::TestSphere> spheres;
  while (spheres.size() < 40) {
    const Vec3 c(6 + 52 * u(rng), 6 + 52 * u(rng), 6 + 20 * u(rng));
    const double r = 4.0 + 3.0 * u(rng);
    bool ok = true;
    for (const auto& o : spheres) ok = ok && (o.centre_vox - c).norm() > o.radius_vox + r + 0.5;
    if (ok) spheres.push_back({c, r});
  }
  const VolumeF32 clean = RenderSpheres({64, 64, 32}, spheres, 1.0, 5.0, 100.0, 200.0, 9);
  // Rings about the volume centre: bands ~1.5 voxels wide every 4 voxels of radius, of +-8 % of the
  // contrast, alternating in sign.
  auto ring = [](double x, double y) {
    const double r = std::hypot(x - 31.5, y - 31.5);
    double g = 0.0;
    for (int k = 1; k <= 11; ++k) g += (k % 2 ? 8.0 : -8.0) * std::exp(-0.5 * std::pow((r - 4.0 * k) / 0.7, 2));
    return g;
  };
  VolumeF32 ringed = clean;
  for (std::int64_t z = 0; z < 32; ++z)
    for (std::int64_t y = 0; y < 64; ++y)
      for (std::int64_t x = 0; x < 64; ++x) ringed(x, y, z) += static_cast<float>(ring(x, y));
  RingOptions o;
  o.enabled = true;
  VolumeF32 a = clean, b = ringed;
  SuppressRings(a, o);
  SuppressRings(b, o);
  double change = 0.0, before = 0.0, after = 0.0;
  for (std::int64_t i = 0; i < clean.size(); ++i) {
    change = std::max(change, std::abs(static_cast<double>(a.data()[i]) - clean.data()[i]));
    before += std::pow(static_cast<double>(ringed.data()[i]) - clean.data()[i], 2);
    after += std::pow(static_cast<double>(b.data()[i]) - clean.data()[i], 2);
  }
  std::printf("ring-free: max change %.2f; rings RMS %.2f -> %.2f (contrast 100)\n", change,
              std::sqrt(before / clean.size()), std::sqrt(after / clean.size()));
  EXPECT_LT(change, 2.5);           // measured 1.8 (the mean-profile method: 4.4)
  EXPECT_LT(after, 0.25 * before);  // the rings. RMS at least halved (measured 4.47 -> 1.92)
}

}  // namespace
}  // namespace tomosinter
