// Gap-versus-neck model comparison on the link (MeasureContacts): clear cases on rendered pairs
// (blur 1, SNR 10, R = 11), with the true spheres and with the spheres' centre distance off by
// 0.15 voxel (the nuisance the comparison fits), and the noise estimate against the rendered SNR.
#include <cmath>

#include <gtest/gtest.h>

#include "core/measure.h"
#include "phantom/render.h"
#include "scene.h"
#include "segmentation/necks.h"

namespace tomosinter {
namespace {

struct Pair {
  ParticleSet particles;
  ContactSet contacts;
  std::vector<SphereVox> spheres;  // true spheres
};

// Two spheres of radius r along a tilted link: `neck` > 0 a Coble neck (overlap a^2 / 2r), else
// separated by `gap`.
Pair MakePair(double r, double gap, double neck) {
  Pair p;
  const Vec3 n = Vec3(1.0, 0.23, -0.11).normalized();
  const double d = neck > 0 ? 2.0 * r - neck * neck / (2.0 * r) : 2.0 * r + gap;
  const Vec3 c0(19.7, 20.3, 20.1), c1 = c0 + d * n;
  p.particles.Add(0, c0 * 1e-6, r * 1e-6);
  p.particles.Add(1, c1 * 1e-6, r * 1e-6);
  if (neck > 0) p.contacts.Add(0, 1, (2.0 * r - d) * 1e-6, neck * 1e-6, kContactNeck);
  p.spheres = {{c0, r}, {c1, r}};
  return p;
}

VolumeF32 Render(const Pair& p, unsigned seed) {
  testing::LatticeScene scene = testing::MakeLattice(Shape3{66, 46, 40}, 1, 1, 1, 5.0, 0.0, 0.0, 1.0, 1.0, 0, seed);
  return phantom::RenderScan(p.particles, p.contacts, MarkerSet{}, scene.render);
}

// The pair's contact (or nullptr when dropped).
const PairContact* Find(const std::vector<PairContact>& pcs) {
  for (const auto& pc : pcs)
    if (pc.i == 0 && pc.j == 1) return &pc;
  return nullptr;
}

const GreyLevels kLevels{0.1, 1.0, 0.55, 0.0, 0.0, "manual"};
const double kSigma = std::sqrt(1.0 + 1.0 / 12.0);  // PSF 1 voxel and the partial-volume box

// The spheres as a segmentation might give them: sphere 1 moved along the link by `shift`.
std::vector<SphereVox> Shifted(const Pair& p, double shift) {
  std::vector<SphereVox> s = p.spheres;
  s[1].centre_vox += shift * (s[1].centre_vox - s[0].centre_vox).normalized();
  return s;
}

TEST(SegmentationNeckModel, GapOfOneAndAHalfVoxelIsNoNeck) {
  const Pair p = MakePair(11.0, 1.5, 0.0);
  for (unsigned seed = 1; seed <= 2; ++seed) {
    const VolumeF32 v = Render(p, seed);
    for (const double shift : {0.0, -0.15}) {
      const auto pcs = MeasureContacts(v, Shifted(p, shift), kLevels, kSigma, ContactOptions{});
      const PairContact* pc = Find(pcs);
      if (!pc) continue;  // dropped: a gap
      EXPECT_FALSE(pc->flags & kContactNeck) << "seed " << seed << " shift " << shift << " a " << pc->neck_radius_vox;
      EXPECT_LT(pc->evidence, 6.0);
      EXPECT_NEAR(pc->gap_fit_vox, 1.5, 0.2) << "seed " << seed << " shift " << shift;
    }
  }
}

TEST(SegmentationNeckModel, NeckOfThreeVoxelsIsFoundAndMeasured) {
  const Pair p = MakePair(11.0, 0.0, 3.0);
  for (unsigned seed = 1; seed <= 2; ++seed) {
    const VolumeF32 v = Render(p, seed);
    for (const double shift : {0.0, 0.15}) {
      const auto pcs = MeasureContacts(v, Shifted(p, shift), kLevels, kSigma, ContactOptions{});
      const PairContact* pc = Find(pcs);
      ASSERT_NE(pc, nullptr);
      EXPECT_TRUE(pc->flags & kContactNeck) << "seed " << seed << " shift " << shift << " ev " << pc->evidence;
      EXPECT_NEAR(pc->neck_radius_vox, 3.0, 0.5) << "seed " << seed << " shift " << shift;
      EXPECT_GT(pc->evidence, 6.0);
    }
  }
}

TEST(SegmentationNeckModel, GapOfAFifthVoxelIsNeverANeck) {
  // Below 0.5 voxel a gap and a just-touching neck are not told apart by a blurred image; the pair
  // is flagged ambiguous (or, if the fit clearly says apart, dropped), never counted as a neck.
  const Pair p = MakePair(11.0, 0.2, 0.0);
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const VolumeF32 v = Render(p, seed);
    for (const double shift : {0.0, -0.15}) {
      const auto pcs = MeasureContacts(v, Shifted(p, shift), kLevels, kSigma, ContactOptions{});
      const PairContact* pc = Find(pcs);
      if (!pc) continue;
      EXPECT_FALSE(pc->flags & kContactNeck) << "seed " << seed << " shift " << shift << " a " << pc->neck_radius_vox;
      EXPECT_NEAR(pc->gap_fit_vox, 0.2, 0.15) << "seed " << seed << " shift " << shift;
    }
  }
}

// With the fitted spheres' errors known (SphereVox sigmas, as the segmentation passes them), their
// surface gap is evidence too: a Coble neck of 1.5 voxels (overlap 0.1 voxel) gains evidence over
// the link-only comparison, and a gap of a fifth of a voxel, even read 0.15 voxel too narrow by the
// spheres, is still never a neck.
TEST(SegmentationNeckModel, SphereGapErrorSharpensTheSmallestNecks) {
  auto with_sigmas = [](std::vector<SphereVox> s, double sc) {
    for (auto& x : s) x.centre_sigma_vox = sc, x.radius_sigma_vox = 0.5 * sc;
    return s;
  };
  ContactOptions off, tight;
  off.gap_sigma_floor_vox = -1.0;
  tight.gap_sigma_floor_vox = 0.0;  // the fit errors alone
  const Pair neck = MakePair(11.0, 0.0, 1.5);
  int confirmed = 0;
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const VolumeF32 v = Render(neck, seed);
    const auto on = MeasureContacts(v, with_sigmas(neck.spheres, 0.02), kLevels, kSigma, ContactOptions{});
    ASSERT_NE(Find(on), nullptr);
    confirmed += (Find(on)->flags & kContactNeck) != 0;
    // Spheres known to 0.005 voxel: moving them 0.1 voxel apart costs the separated model ~150.
    const auto sharp = MeasureContacts(v, with_sigmas(neck.spheres, 0.005), kLevels, kSigma, tight);
    const auto link_only = MeasureContacts(v, with_sigmas(neck.spheres, 0.005), kLevels, kSigma, off);
    ASSERT_TRUE(Find(sharp) != nullptr && Find(link_only) != nullptr);
    EXPECT_GT(Find(sharp)->evidence, Find(link_only)->evidence + 20.0) << "seed " << seed;
  }
  EXPECT_EQ(confirmed, 3);
  const Pair gap = MakePair(11.0, 0.2, 0.0);
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const VolumeF32 v = Render(gap, seed);
    for (const double shift : {0.0, -0.15}) {
      const auto pcs = MeasureContacts(v, with_sigmas(Shifted(gap, shift), 0.02), kLevels, kSigma, ContactOptions{});
      const PairContact* pc = Find(pcs);
      if (!pc) continue;
      EXPECT_FALSE(pc->flags & kContactNeck) << "seed " << seed << " shift " << shift << " ev " << pc->evidence;
    }
  }
  ContactOptions bad;
  bad.gap_sigma_floor_vox = 1.5;
  EXPECT_THROW(bad.Check(), OptionError);
}

TEST(SegmentationNeckModel, NoiseEstimateMatchesTheRenderedSnr) {
  // Rendered noise: Gaussian sigma = contrast / SNR = 0.1 in solid-fraction units (scene.h, SNR 10).
  const Pair p = MakePair(11.0, 1.5, 0.0);
  const VolumeF32 v = Render(p, 4);
  const NoiseLevels noise = EstimateNoise(v, p.spheres, kLevels, kSigma);
  EXPECT_NEAR(noise.solid, 0.1, 0.01);
  EXPECT_NEAR(noise.pore, 0.1, 0.01);
  // No sphere: no estimate (the caller falls back).
  const NoiseLevels none = EstimateNoise(v, {}, kLevels, kSigma);
  EXPECT_EQ(none.solid, 0.0);
  EXPECT_EQ(none.pore, 0.0);
}

}  // namespace
}  // namespace tomosinter
