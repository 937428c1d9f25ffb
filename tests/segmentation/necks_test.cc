#include "segmentation/necks.h"

#include <cmath>
#include <cstdio>
#include <vector>
#include <initializer_list>

#include <gtest/gtest.h>

#include "core/measure.h"
#include "core/units.h"
#include "phantom/render.h"
#include "scene.h"

namespace tomosinter {
namespace {

TEST(SegmentationNecks, FilletProfileAnalytic) {
  // Equal touching spheres: z_t = d / 2 and rho = a^2 / (2 (R - a)) (tangency, closed form).
  const double r = 10.0, a = 3.0;
  const NeckFilletProfile f(r, r, 2.0 * r, a);
  ASSERT_TRUE(f.valid);
  EXPECT_NEAR(f.z_t, r, 1e-12);
  EXPECT_NEAR(f.rho, a * a / (2.0 * (r - a)), 1e-12);
  EXPECT_NEAR(f.Radius(f.z_t), a, 1e-12);
  // Unequal, overlapping and gapped pairs: the fillet meets each sphere's profile at its tangent point.
  for (const double d : {14.0, 17.0, 19.5}) {
    const double r1 = 8.0, r2 = 11.0;
    const NeckFilletProfile g(r1, r2, d, IntersectionCircleRadius(r1, r2, d) + 1.0);
    ASSERT_TRUE(g.valid) << d;
    EXPECT_NEAR(g.Radius(g.t_lo), std::sqrt(r1 * r1 - g.t_lo * g.t_lo), 1e-9) << d;
    EXPECT_NEAR(g.Radius(g.t_hi), std::sqrt(r2 * r2 - (d - g.t_hi) * (d - g.t_hi)), 1e-9) << d;
    EXPECT_NEAR(std::hypot(g.z_t, g.a + g.rho), r1 + g.rho, 1e-9) << d;
    EXPECT_NEAR(std::hypot(d - g.z_t, g.a + g.rho), r2 + g.rho, 1e-9) << d;
  }
  // No fillet below the intersection circle, nor at a >= the smaller radius.
  EXPECT_FALSE(NeckFilletProfile(r, r, 18.0, 0.9 * IntersectionCircleRadius(r, r, 18.0)).valid);
  EXPECT_FALSE(NeckFilletProfile(8.0, 11.0, 16.0, 8.0).valid);
  EXPECT_EQ(NeckFilletProfile(r, r, 2.0 * r, a).Radius(-1.0), 0.0);
}

// A triangle of spheres: 0-1 separated by `gap`, 2 touching both with necks a_2 (torus fillets). Blur
// 1 voxel, SNR 10. The common neighbour reaches into the 0-1 cylinder and must not read as a neck.
struct Triangle {
  ParticleSet particles;
  ContactSet contacts;
  std::vector<SphereVox> spheres;
};

Triangle MakeTriangle(double r, double gap, double a2) {
  Triangle t;
  const double h = a2 * a2 / (2.0 * r);  // Coble overlap of the necked pairs
  const Vec3 c0(24.3, 30.2, 24.6), c1 = c0 + Vec3(2.0 * r + gap, 0.0, 0.0);
  const double side = 2.0 * r - h, half = 0.5 * (2.0 * r + gap);
  const Vec3 c2 = 0.5 * (c0 + c1) + Vec3(0.0, std::sqrt(side * side - half * half), 0.3);
  const Vec3 c2n = c0 + (c2 - c0).normalized() * side;  // exact distances to both
  int id = 0;
  for (const Vec3& c : {c0, c1, c2n}) {
    t.particles.Add(id++, c * 1e-6, r * 1e-6);
    t.spheres.push_back({c, r});
  }
  t.contacts.Add(0, 2, h * 1e-6, a2 * 1e-6, kContactNeck);
  t.contacts.Add(1, 2, 2.0 * r - (c1 - c2n).norm(), a2 * 1e-6, kContactNeck);
  return t;
}

VolumeF32 Render(const Triangle& t, const Shape3& shape, unsigned seed) {
  testing::LatticeScene scene = testing::MakeLattice(shape, 1, 1, 1, 5.0, 0.0, 0.0, 1.0, 1.0, 0, seed);
  return phantom::RenderScan(t.particles, t.contacts, MarkerSet{}, scene.render);
}

// A pair's volume, the rendered grey levels and the data's edge blur (PSF 1 voxel + partial volume).
const Shape3 kPairShape{64, 40, 40};
const GreyLevels kRenderedLevels{0.1, 1.0, 0.55, 0.0, 0.0, "manual"};
const double kRenderedSigma = std::sqrt(1.0 + 1.0 / 12.0);

// Two spheres R = 11 with a Coble neck of radius a (overlap a^2 / 2R) along x, sphere 0 at c0.
Triangle MakeNeckedPair(const Vec3& c0, double a) {
  Triangle t;
  const double r = 11.0, h = a * a / (2.0 * r);
  const Vec3 c1 = c0 + Vec3(2.0 * r - h, 0.0, 0.0);
  t.particles.Add(0, c0 * 1e-6, r * 1e-6);
  t.particles.Add(1, c1 * 1e-6, r * 1e-6);
  t.contacts.Add(0, 1, h * 1e-6, a * 1e-6, kContactNeck);
  t.spheres = {{c0, r}, {c1, r}};
  return t;
}

// Necked pairs (MakeNeckedPair at c0) of each radius, two noise seeds: measured, each a neck, radius
// RMS <= 0.5 voxel (issue 4).
void ExpectNecksMeasured(const Vec3& c0, std::initializer_list<double> radii) {
  double se = 0.0;
  int n = 0;
  for (const double a : radii)
    for (unsigned seed = 1; seed <= 2; ++seed) {
      const Triangle t = MakeNeckedPair(c0, a);
      const auto pcs = MeasureContacts(Render(t, kPairShape, seed), t.spheres, kRenderedLevels, kRenderedSigma,
                                       ContactOptions{});
      ASSERT_EQ(pcs.size(), 1u);
      EXPECT_TRUE(pcs[0].measured) << a;
      ASSERT_TRUE(pcs[0].flags & kContactNeck) << a << " flags " << pcs[0].flags;
      se += std::pow(pcs[0].neck_radius_vox - a, 2);
      ++n;
    }
  EXPECT_LT(std::sqrt(se / n), 0.5);
}

// Two spheres R = 11 along x from c0 with a gap of one voxel, two noise seeds: never a neck.
void ExpectGapIsNoNeck(const Vec3& c0) {
  Triangle gap;
  const Vec3 c1 = c0 + Vec3(23.0, 0.0, 0.0);
  gap.particles.Add(0, c0 * 1e-6, 11e-6);
  gap.particles.Add(1, c1 * 1e-6, 11e-6);
  gap.spheres = {{c0, 11.0}, {c1, 11.0}};
  for (unsigned seed = 1; seed <= 2; ++seed) {
    const auto pcs = MeasureContacts(Render(gap, kPairShape, seed), gap.spheres, kRenderedLevels, kRenderedSigma,
                                     ContactOptions{});
    for (const auto& pc : pcs) EXPECT_FALSE(pc.flags & kContactNeck) << "gap read as a neck of " << pc.neck_radius_vox;
  }
}

// The data's edge blur (PSF + partial volume) from the fitted spheres' mean radial profile: solid that
// no listed sphere explains (a particle cut by a face and not fitted, touching a listed one) must not
// sharpen it. Here the layer of a necked lattice at one face is left out of the list; before the
// outward probes and the per-bin median over spheres the pooled profile rose again beyond u = 2 and
// the erf fit read a sharper edge (an independent dense phantom: 0.946 voxel for 1.041, and its
// small necks then read ~1 voxel wide). Truth: sqrt(psf^2 + 1/12), a Gaussian PSF after the voxel's box.
TEST(SegmentationNecks, DataSigmaIgnoresSolidNoSphereExplains) {
  auto scene = testing::MakeLattice({96, 96, 96}, 4, 4, 4, 9.0, 0.1, 0.35, 0.0, 0.5, 0, 3);
  scene.render.imaging.snr = 20.0;
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  const GreyLevels levels{0.1, 1.0, 0.55, 0.0, 0.0, "manual"};
  std::vector<SphereVox> all, part;
  for (std::int64_t i = 0; i < scene.particles.size(); ++i) {
    const SphereVox s{scene.particles.position_m[i] * 1e6, scene.particles.radius_m[i] * 1e6};
    all.push_back(s);
    if (s.centre_vox.x() > 30.0) part.push_back(s);  // the layer at the x = 0 face left out
  }
  const double truth = std::sqrt(1.0 + 1.0 / 12.0);
  // Measured: 1.049 with all spheres listed; without the layer 1.021 before, 1.041 now.
  EXPECT_NEAR(EstimateDataSigma(v, all, levels, 0.5), truth, 0.015 * truth);
  EXPECT_NEAR(EstimateDataSigma(v, part, levels, 0.5), truth, 0.015 * truth);
}

TEST(SegmentationNecks, CommonNeighbourIsNotANeck) {
  const Shape3 shape{64, 72, 52};
  const GreyLevels levels{0.1, 1.0, 0.55, 0.0, 0.0, "manual"};
  const double sigma = std::sqrt(1.0 + 1.0 / 12.0);
  ContactOptions o;
  int false_necks = 0, necks = 0;
  double se = 0.0;
  for (unsigned seed = 1; seed <= 3; ++seed)
    for (const double gap : {0.6, 1.0}) {
      const Triangle t = MakeTriangle(11.0, gap, 3.5);
      const VolumeF32 v = Render(t, shape, seed);
      const auto pcs = MeasureContacts(v, t.spheres, levels, sigma, o);
      for (const auto& pc : pcs) {
        if (pc.i == 0 && pc.j == 1) {
          false_necks += (pc.flags & kContactNeck) ? 1 : 0;
          EXPECT_FALSE(pc.flags & kContactNeck) << "gap " << gap << " read a = " << pc.neck_radius_vox;
        } else {
          ASSERT_TRUE(pc.flags & kContactNeck);
          ++necks;
          se += std::pow(pc.neck_radius_vox - 3.5, 2);
        }
      }
    }
  EXPECT_EQ(false_necks, 0);
  EXPECT_EQ(necks, 12);
  EXPECT_LT(std::sqrt(se / std::max(necks, 1)), 0.5);  // issue 4: neck radius RMS <= 0.5 voxel
}

TEST(SegmentationNecks, FilletNecksReadTrue) {
  // Coble necks (overlap h = a^2 / 2R, PHYSICS.md) between two spheres R = 11, blur 1, SNR 10.
  // The blurred-cylinder model read a = 1.8 as 2.3. With the torus fillet, necks whose fillet is
  // resolved (rho = a^2 / 2(R - a) >= ~0.6 voxel, a >= 3.5 here) read within 0.5 voxel; below, the
  // fillet's volume (< 2 voxel^3) is under the noise and the reading tends to the intersection-circle
  // radius a / sqrt(2), never above a + 0.5 (no phantom neck out of the overlap).
  const Shape3 shape = kPairShape;
  const GreyLevels levels = kRenderedLevels;
  const double sigma = kRenderedSigma;
  double se = 0.0;
  int n = 0;
  for (const double a : {1.8, 2.5, 3.5, 4.5, 5.5})
    for (unsigned seed = 1; seed <= 2; ++seed) {
      const double r = 11.0, h = a * a / (2.0 * r);
      const Triangle t = MakeNeckedPair(Vec3(19.6, 20.2, 19.7), a);
      const VolumeF32 v = Render(t, shape, seed);
      ContactOptions o;
      o.min_neck_radius_vox = 0.0;  // report every measured neck
      const auto pcs = MeasureContacts(v, t.spheres, levels, sigma, o);
      ASSERT_EQ(pcs.size(), 1u);
      ASSERT_TRUE(pcs[0].flags & kContactNeck) << a;
      const double read = pcs[0].neck_radius_vox;
      EXPECT_LT(read, a + 0.5) << a;
      EXPECT_GT(read, IntersectionCircleRadius(r, r, 2.0 * r - h) - 0.3) << a;
      if (a >= 3.5) {
        EXPECT_NEAR(read, a, 0.5) << a;
        se += std::pow(read - a, 2);
        ++n;
      }
    }
  EXPECT_LT(std::sqrt(se / n), 0.3);
}

TEST(SegmentationNecks, NeckAtTheVolumeFaceIsMeasuredFromItsRings) {
  // Spheres cut by the volume's faces: the link runs 2 voxels from the y = 0 face, so the 8-voxel
  // cylinder leaves the volume. The rings are read from their part inside (the solid is
  // axisymmetric). Before, the cylinder was shrunk to fit (here under 2.5 voxels: unmeasured), and a
  // Coble neck overlapping by < 0.5 voxel (a = 3: 0.41) was flagged ambiguous, not counted in Z.
  const Shape3 shape = kPairShape;
  const GreyLevels levels = kRenderedLevels;
  const double sigma = kRenderedSigma;
  ExpectNecksMeasured(Vec3(19.6, 2.0, 19.7), {3.0, 4.0});
  ExpectGapIsNoNeck(Vec3(19.6, 2.0, 19.7));  // a gap of one voxel at the face
  // The link itself outside the volume: not measured, and not a neck.
  Triangle out;
  const Vec3 d0(19.6, -1.0, 19.7), d1 = d0 + Vec3(22.0 - 0.41, 0.0, 0.0);
  out.particles.Add(0, d0 * 1e-6, 11e-6);
  out.particles.Add(1, d1 * 1e-6, 11e-6);
  out.contacts.Add(0, 1, 0.41e-6, 3e-6, kContactNeck);
  out.spheres = {{d0, 11.0}, {d1, 11.0}};
  const auto pcs = MeasureContacts(Render(out, shape, 1), out.spheres, levels, sigma, ContactOptions{});
  ASSERT_EQ(pcs.size(), 1u);
  EXPECT_FALSE(pcs[0].measured);
  EXPECT_TRUE(pcs[0].flags & kContactAmbiguous);
}

TEST(SegmentationNecks, NeckWhoseAxisLeavesTheVolumeIsMeasured) {
  // A pair along x whose first sphere's centre lies 6 voxels beyond the x = 0 face: the neck's plane
  // is ~5 voxels inside, but the axial bins reach 3 sigma + 2 beyond it and leave the volume. Those
  // bins are dropped now (the ones within sigma + 1 of the plane must be inside); before, the whole
  // range had to be inside and such a pair was a contact without a measured neck (an independent
  // packing: 20 of 21 missed necks of a >= 1.5 at PSF 1.5, SNR 10).
  ExpectNecksMeasured(Vec3(-6.0, 19.6, 20.3), {2.5, 3.5, 4.5});
  ExpectGapIsNoNeck(Vec3(-6.0, 19.6, 20.3));  // a gap of one voxel there
}

// Two spheres R = 11 that overlap by 0.03-0.15 voxel (lenses of radius 0.6-1.3, no fillet) or stand
// 0.03-0.15 voxel apart: closer than the 0.5-voxel limit, so a gap cannot be claimed, and a lens
// may be too small to claim a neck. Each ambiguous pair carries the probability that its spheres
// overlap, Phi(h / sigma_h), from the fitted overlap and the spheres' uncertainties (it weighs the
// pair in Z); counted contacts carry 1.
TEST(SegmentationNecks, AmbiguousPairsCarryTheirContactProbability) {
  const Vec3 c0(20.3, 19.6, 20.3);
  int ambiguous = 0;
  for (const double h : {0.15, 0.03, -0.03, -0.15}) {
    Triangle t;
    const Vec3 c1 = c0 + Vec3(22.0 - h, 0.0, 0.0);
    t.particles.Add(0, c0 * 1e-6, 11e-6);
    t.particles.Add(1, c1 * 1e-6, 11e-6);
    t.spheres = {{c0, 11.0}, {c1, 11.0}};
    for (auto& sp : t.spheres) sp.centre_sigma_vox = 0.1, sp.radius_sigma_vox = 0.05;
    const double sigma_h = std::sqrt(2.0 * 0.1 * 0.1 + 2.0 * 0.05 * 0.05);
    for (unsigned seed = 1; seed <= 2; ++seed) {
      const auto pcs = MeasureContacts(Render(t, kPairShape, seed), t.spheres, kRenderedLevels, kRenderedSigma,
                                       ContactOptions{});
      ASSERT_EQ(pcs.size(), 1u) << h;
      EXPECT_NEAR(pcs[0].overlap_vox, h, 1e-9);
      if (h > 0.0 && (pcs[0].flags & kContactNeck)) {  // the lens may be resolved: then it counts in full
        EXPECT_EQ(pcs[0].contact_probability, 1.0);
        continue;
      }
      ++ambiguous;
      ASSERT_TRUE(pcs[0].flags & kContactAmbiguous) << h << " flags " << pcs[0].flags;
      EXPECT_NEAR(pcs[0].contact_probability, 0.5 * std::erfc(-h / (std::sqrt(2.0) * sigma_h)), 1e-12) << h;
      EXPECT_EQ(pcs[0].contact_probability > 0.5, h > 0.0) << h;
    }
  }
  EXPECT_GE(ambiguous, 4);  // the gaps at least
  // A confirmed neck counts in full.
  const Triangle necked = MakeNeckedPair(c0, 3.5);
  const auto pcs = MeasureContacts(Render(necked, kPairShape, 1), necked.spheres, kRenderedLevels, kRenderedSigma,
                                   ContactOptions{});
  ASSERT_EQ(pcs.size(), 1u);
  ASSERT_TRUE(pcs[0].flags & kContactNeck);
  EXPECT_EQ(pcs[0].contact_probability, 1.0);
}

// WeighNeckShapes on synthetic necks (fillet waist 3, lens waist 2, 11 bins). A scan whose necks all
// show as little fillet evidence as a lens's (ln LR 0.2, below the BIC's 0.5 ln 11 = 1.2) reads them
// as lenses; one where most fillets are clear (ln LR 8) reads its weak ones as fillets too, so the
// scan's evidence, not each neck's alone, decides. A fillet across a gap (no lens) stays; "fillet"
// and "lens" take that waist whatever the evidence.
TEST(SegmentationNecks, NeckShapeFollowsTheScansEvidence) {
  auto necks = [](int strong, int weak) {
    std::vector<PairContact> v;
    for (int k = 0; k < strong + weak; ++k) {
      PairContact pc;
      pc.flags = kContactNeck;
      pc.neck_radius_vox = pc.fillet_radius_vox = 3.0;
      pc.lens_radius_vox = 2.0;
      pc.fillet_log_lr = k < strong ? 8.0 : 0.2;
      pc.num_bins = 11;
      v.push_back(pc);
    }
    PairContact bridge;  // a fillet across a gap
    bridge.flags = kContactNeck;
    bridge.neck_radius_vox = bridge.fillet_radius_vox = 2.5;
    bridge.num_bins = 11;
    v.push_back(bridge);
    PairContact amb;  // not a neck: untouched
    amb.flags = kContactAmbiguous;
    v.push_back(amb);
    return v;
  };
  auto lens_like = necks(0, 40);
  const double share_lens = WeighNeckShapes(&lens_like, "auto");
  EXPECT_LT(share_lens, 0.1);
  for (int k = 0; k < 40; ++k) EXPECT_LT(lens_like[k].neck_radius_vox, 2.2) << k;
  EXPECT_EQ(lens_like[40].neck_radius_vox, 2.5);
  EXPECT_EQ(lens_like[41].neck_radius_vox, 0.0);
  auto fillet_like = necks(36, 4);
  EXPECT_GT(WeighNeckShapes(&fillet_like, "auto"), 0.85);
  for (int k = 0; k < 40; ++k) EXPECT_GT(fillet_like[k].neck_radius_vox, 2.9) << k;
  auto forced = necks(0, 40);
  EXPECT_EQ(WeighNeckShapes(&forced, "fillet"), 1.0);
  EXPECT_EQ(forced[0].neck_radius_vox, 3.0);
  EXPECT_EQ(WeighNeckShapes(&forced, "lens"), 0.0);
  EXPECT_EQ(forced[0].neck_radius_vox, 2.0);
  EXPECT_EQ(forced[40].neck_radius_vox, 2.5);
  std::vector<PairContact> none;
  EXPECT_TRUE(std::isnan(WeighNeckShapes(&none, "auto")));
  ContactOptions o;
  o.neck_shape = "torus";
  EXPECT_THROW(o.Check(), OptionError);
}

// Plain lenses (overlapping spheres R = 11, no fillet; what a plain-sphere phantom draws) of waist
// 1.5-4.5 at SNR 10: the fillet fit reads them wide (its waist cannot go below the intersection
// circle and the cost is flat just above it: +0.2-0.4 voxel on average at SNR 10, +0.4-0.75 at SNR
// 5 in necks_bench); neck_shape = lens reads the intersection circle, within 0.25 voxel RMS.
TEST(SegmentationNecks, LensNecksReadTrueWithTheLensShape) {
  const Vec3 c0(20.3, 19.6, 20.3);
  ContactOptions lens;
  lens.neck_shape = "lens";
  double se_lens = 0.0, bias_fillet = 0.0;
  int n = 0;
  for (const double a : {1.5, 2.5, 3.5, 4.5})
    for (unsigned seed = 1; seed <= 2; ++seed) {
      Triangle t;
      const double d = 2.0 * std::sqrt(11.0 * 11.0 - a * a);  // equal spheres: the circle's radius is a
      t.particles.Add(0, c0 * 1e-6, 11e-6);
      t.particles.Add(1, (c0 + Vec3(d, 0.0, 0.0)) * 1e-6, 11e-6);
      t.spheres = {{c0, 11.0}, {c0 + Vec3(d, 0.0, 0.0), 11.0}};
      const VolumeF32 v = Render(t, kPairShape, seed);
      const auto pl = MeasureContacts(v, t.spheres, kRenderedLevels, kRenderedSigma, lens);
      const auto pf = MeasureContacts(v, t.spheres, kRenderedLevels, kRenderedSigma, ContactOptions{});
      ASSERT_EQ(pl.size(), 1u);
      ASSERT_EQ(pf.size(), 1u);
      ASSERT_TRUE(pl[0].flags & kContactNeck) << a;
      EXPECT_GE(pf[0].neck_radius_vox, pl[0].neck_radius_vox - 1e-9) << a;  // the lens is the fillet's limit
      se_lens += std::pow(pl[0].neck_radius_vox - a, 2);
      bias_fillet += pf[0].neck_radius_vox - a;
      ++n;
    }
  std::printf("lens RMS %.3f, fillet bias %+.3f voxel\n", std::sqrt(se_lens / n), bias_fillet / n);
  EXPECT_LT(std::sqrt(se_lens / n), 0.25);
}

TEST(SegmentationNecks, HoleOpeningBesideTheNeckIsMasked) {
  // A 4 x 4 x 6 voxel marker hole drilled 20 degrees off the link opens beside a neck of a = 3.5
  // (the bundled sample's larger hole; seed 003's 8 x 8 x 12 um FIB holes at 2 um voxels). Its
  // mouth and blur, unmasked, read as missing neck solid: searched only sigma + 1.5 deep, the hole
  // read such necks 0.5-1.1 voxel small without noise. Blur 1, SNR 10 and noise-free.
  const Shape3 shape = kPairShape;
  const GreyLevels levels = kRenderedLevels;
  const double sigma = kRenderedSigma;
  const double a = 3.5;
  double se = 0.0;
  int n = 0;
  for (const double phi_deg : {20.0, 25.0})
    for (const double turn_deg : {0.0, 90.0, 200.0}) {
      const double phi = phi_deg * kPi / 180.0, turn = turn_deg * kPi / 180.0;
      MarkerSet m;
      m.Add(0, Vec3(std::cos(phi), std::sin(phi) * std::cos(turn), std::sin(phi) * std::sin(turn)), 4e-6, 6e-6);
      const Triangle t = MakeNeckedPair(Vec3(19.6, 20.2, 19.7), a);
      for (const bool noisy : {false, true}) {
        testing::LatticeScene scene = testing::MakeLattice(shape, 1, 1, 1, 5.0, 0.0, 0.0, 1.0, 1.0, 0, 3);
        if (!noisy) scene.render.imaging.noise = phantom::NoiseKind::kNone;
        const VolumeF32 v = phantom::RenderScan(t.particles, t.contacts, m, scene.render);
        const auto pcs = MeasureContacts(v, t.spheres, levels, sigma, ContactOptions{});
        ASSERT_EQ(pcs.size(), 1u);
        ASSERT_TRUE(pcs[0].flags & kContactNeck) << phi_deg << " " << turn_deg;
        const double err = pcs[0].neck_radius_vox - a;
        if (!noisy) {
          EXPECT_LT(std::abs(err), 0.35) << phi_deg << " " << turn_deg;
        }
        se += err * err;
        ++n;
      }
    }
  EXPECT_LT(std::sqrt(se / n), 0.3);
}

TEST(SegmentationNecks, HoleDrilledOnTheLinkLeavesANeck) {
  // A marker hole 3-3.5 voxels wide drilled 5 voxels deep into sphere 0 along the link (0-3 degrees
  // off it), cut from the union (the independent phantom's holes): it takes the middle of a neck of
  // a = 3.5 and leaves a ring, so the link's axis runs through pore while the neck's plane holds
  // solid. Before, the axis alone was tested and such necks (2 ln B of 40-75 on an independent
  // packing) were counted ambiguous, not in Z. Blur 1, noise-free and SNR 50. (At SNR 10 the
  // evidence of such a neck is itself unstable, see docs/segmentation.md.) phantom/'s holes leave the
  // partner's solid, so the fraction is carved here before the imaging.
  const Shape3 shape = kPairShape;
  const GreyLevels levels = kRenderedLevels;
  const double sigma = kRenderedSigma;
  const double a = 3.5, r = 11.0, depth = 5.0;
  for (const double half_width : {1.5, 1.75})
  for (const double phi_deg : {0.0, 3.0})
    for (const bool noisy : {false, true}) {
      const double phi = phi_deg * kPi / 180.0;
      const Vec3 dir(std::cos(phi), std::sin(phi), 0.0);
      const Triangle t = MakeNeckedPair(Vec3(19.6, 20.2, 19.7), a);
      testing::LatticeScene scene = testing::MakeLattice(shape, 1, 1, 1, 5.0, 0.0, 0.0, 1.0, 1.0, 0, 3);
      phantom::RenderOptions ro = scene.render;
      ro.apply_imaging = false;
      VolumeF32 v = phantom::RenderScan(t.particles, t.contacts, MarkerSet{}, ro);
      // The hole's cylinder, [r - depth, r] along dir from sphere 0's centre, 4^3 samples a voxel.
      const Vec3 c0 = t.spheres[0].centre_vox;
      for (std::int64_t z = 0; z < v.nz(); ++z)
        for (std::int64_t y = 0; y < v.ny(); ++y)
          for (std::int64_t x = 0; x < v.nx(); ++x) {
            if ((Vec3(x, y, z) - (c0 + (r - 0.5 * depth) * dir)).norm() > 0.5 * depth + half_width + 1.0) continue;
            int in = 0;
            for (int k = 0; k < 64; ++k) {
              const Vec3 q = Vec3(x + (k % 4 - 1.5) / 4.0, y + (k / 4 % 4 - 1.5) / 4.0, z + (k / 16 - 1.5) / 4.0) - c0;
              const double along = q.dot(dir);
              in += along >= r - depth && along <= r && (q - along * dir).norm() <= half_width;
            }
            v(x, y, z) = std::max(0.0f, v(x, y, z) - in / 64.0f);
          }
      phantom::ImagingOptions im = scene.render.imaging;
      if (!noisy) im.noise = phantom::NoiseKind::kNone;
      im.snr = 50.0;
      phantom::ApplyImaging(im, v);
      const auto pcs = MeasureContacts(v, t.spheres, levels, sigma, ContactOptions{});
      ASSERT_EQ(pcs.size(), 1u);
      EXPECT_LT(pcs[0].link_min_fraction, 0.5) << "the hole does not cut the link: no test";
      EXPECT_TRUE(pcs[0].flags & kContactNeck) << half_width << " " << phi_deg << " " << noisy << " flags " << pcs[0].flags
                                               << " 2 ln B " << pcs[0].evidence;
    }
}

}  // namespace
}  // namespace tomosinter
