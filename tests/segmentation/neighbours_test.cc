// The voxel fit with modelled neighbours (segmentation.refine.model_neighbours) on a dense cluster:
// a sphere with six sintered neighbours (necks a/R = 0.4), two marker holes per sphere, where the
// masking of R_k + 3 sigma + 1 about every neighbour leaves almost none of its shell.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "packing_scene.h"
#include "scene.h"
#include "segmentation/segment.h"

namespace tomosinter {
namespace {

testing::LatticeScene MakeCluster(double blur, double snr, unsigned seed) {
  testing::LatticeScene s;
  const double vs = 1e-6, r = 9.0, h = 0.4;  // overlap h, neck a = 0.4 R (> the intersection circle)
  const Vec3 c0(36.3, 35.8, 36.1);
  s.particles.Add(0, c0 * vs, r * vs);
  const Vec3 dirs[6] = {Vec3::UnitX(), -Vec3::UnitX(), Vec3::UnitY(), -Vec3::UnitY(), Vec3::UnitZ(), -Vec3::UnitZ()};
  for (int k = 0; k < 6; ++k) {
    s.particles.Add(k + 1, (c0 + (2.0 * r - h) * dirs[k]) * vs, r * vs);
    s.contacts.Add(0, k + 1, h * vs, 0.4 * r * vs, kContactNeck);
  }
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int id = 0; id < 7; ++id)
    for (int m = 0; m < 2; ++m) s.markers.Add(id, Vec3(g(rng), g(rng), g(rng)).normalized(), 2.5 * vs, 3.5 * vs);
  s.render.shape = {72, 72, 72};
  s.render.voxel_size_m = vs;
  s.render.apply_imaging = true;
  s.render.imaging.pore_grey = 0.1;
  s.render.imaging.solid_grey = 1.0;
  s.render.imaging.psf_sigma_vox = blur;
  s.render.imaging.noise = phantom::NoiseKind::kGaussian;
  s.render.imaging.snr = snr;
  s.render.imaging.seed = seed;
  return s;
}

// Detected spheres against the truth (voxel size 1 um): hits per truth sphere (its nearest detection),
// detections with no truth sphere, and over the detections not flagged (poor fit, cut by a face) the
// worst and RMS centre error and the worst radius error, in voxels.
struct FitErrors {
  std::vector<int> hits;
  int unmatched = 0;
  double worst_centre = 0.0, rms_centre = 0.0, worst_radius = 0.0;
};
FitErrors CompareWithTruth(const ParticleSet& truth, const ParticleSet& det) {
  FitErrors e;
  e.hits.assign(truth.size(), 0);
  double e2 = 0.0;
  int n = 0;
  for (std::int64_t k = 0; k < det.size(); ++k) {
    const auto [t, d] = testing::NearestSphere(truth, det.position_m[k]);
    if (t < 0) {
      ++e.unmatched;
      continue;
    }
    ++e.hits[t];
    if (det.flags[k] & (kParticlePoorFit | kParticleTouchesBorder)) continue;
    e.worst_centre = std::max(e.worst_centre, d / 1e-6);
    e.worst_radius = std::max(e.worst_radius, std::abs(det.radius_m[k] - truth.radius_m[t]) / 1e-6);
    e2 += std::pow(d / 1e-6, 2);
    ++n;
  }
  e.rms_centre = std::sqrt(e2 / std::max(1, n));
  return e;
}

TEST(SegmentationNeighbours, CentralSphereOfADenseClusterIsFitted) {
  double e_c = 0.0, e_r = 0.0;
  int n = 0;
  for (unsigned seed : {3u, 4u}) {
    auto scene = MakeCluster(1.0, 10.0, seed);
    const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
    SegmentationOptions o;
    o.refine.model_neighbours = true;
    const auto res = SegmentScan(v, o);
    ASSERT_EQ(res.scan.particles.size(), 7);
    const auto [k, d] = testing::NearestSphere(res.scan.particles, scene.particles.position_m[0]);
    ASSERT_GE(k, 0);
    e_c += std::pow(d / 1e-6, 2);
    e_r += std::pow((res.scan.particles.radius_m[k] - scene.particles.radius_m[0]) / 1e-6, 2);
    ++n;
  }
  // SNR 10, blur 1: the 0.05 voxel for the centre. The radius is not there yet: measured
  // +0.081 and +0.085 voxel (masking mode: -0.043 and +0.013), an open bias of the neck-zone masking
  // with six necks; the bound only guards against a gross failure.
  EXPECT_LT(std::sqrt(e_c / n), 0.05);
  EXPECT_LT(std::sqrt(e_r / n), 0.15);
}

// A random sintered packing (6-10 Coble necks per sphere, a/R 0.2-0.5, two marker holes each) at
// the worst blur: every sphere is found, at SNR 5 and 20 too (a sphere 1.5 voxels from a face
// with three neighbours was lost: most of its profiles left the volume and the rest gave a fit 26
// voxels away), and a sphere that is not flagged poor fit is within half a voxel (a profile fit from
// 14-30 profiles, 2-4 voxels off, stood unflagged where the voxel fit did not follow it that far; the
// flag was also set on ~40 % of the spheres, whose voxel fits were good, so it told nothing).
TEST(SegmentationNeighbours, BlurredPackingIsFoundWholeAndOffSpheresAreFlagged) {
  for (double snr : {5.0, 10.0, 20.0}) {
    testing::PackingSceneOptions po;
    po.shape = {96, 96, 96};
    po.radius_vox = 10.0;
    po.blur = 1.5;
    po.snr = snr;
    po.seed = 5;
    const auto scene = testing::MakePacking(po);
    const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
    SegmentationOptions o;
    o.refine.model_neighbours = true;
    const auto res = SegmentScan(v, o);
    const ParticleSet& det = res.scan.particles;
    EXPECT_EQ(det.size(), scene.particles.size()) << "SNR " << snr;
    const FitErrors e = CompareWithTruth(scene.particles, det);
    EXPECT_EQ(e.unmatched, 0) << "SNR " << snr;
    for (std::size_t t = 0; t < e.hits.size(); ++t) EXPECT_EQ(e.hits[t], 1) << "truth sphere " << t << " at SNR " << snr;
    EXPECT_LT(e.worst_centre, 0.5) << "SNR " << snr;
    // Measured RMS (unflagged, not cut by a face): 0.097 / 0.058 / 0.036 voxel at SNR 5 / 10 / 20
    // (worst 0.21 / 0.15 / 0.09). The 0.05 at SNR 10 is not met at blur 1.5 here; the bound
    // guards the improvement (0.224 before, with the one 2.1-voxel outlier).
    if (snr == 10.0) {
      EXPECT_LT(e.rms_centre, 0.08);
    }
  }
}

// Solid that no fitted sphere explains (particles whose centres lie outside the volume, cut by its
// faces: they are not sought) lies far from every fitted sphere, where the pore level is read. A dense
// packing leaves little pure pore there, so before the fix that solid and its blurred edge were most
// of the sample: an independent 128^3 phantom at density 0.6 read the pore at half the contrast and
// the grey density 0.22 for 0.60. The pore level must stay the pore's, and the density follow.
TEST(SegmentationNeighbours, PoreLevelIgnoresSolidNoSphereExplains) {
  testing::PackingSceneOptions po;
  po.shape = {96, 96, 96};
  po.radius_vox = 10.0;
  po.seed = 3;
  auto scene = testing::MakePacking(po);
  // Half-buried spheres on every face, centres 0.3 R outside the volume.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(10.0, 86.0);
  ParticleId next = 100000;
  for (int face = 0; face < 6; ++face)
    for (int k = 0; k < 6; ++k) {
      Vec3 c(u(rng), u(rng), u(rng));
      c(face / 2) = face % 2 == 0 ? -3.0 : 98.0;
      scene.particles.Add(next++, c * 1e-6, 10e-6);
    }
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  const auto res = SegmentScan(v, SegmentationOptions{});
  const double contrast = scene.render.imaging.solid_grey - scene.render.imaging.pore_grey;
  EXPECT_NEAR(res.summary.grey.pore, scene.render.imaging.pore_grey, 0.01 * contrast);
  EXPECT_NEAR(res.summary.grey.solid, scene.render.imaging.solid_grey, 0.01 * contrast);
  phantom::RenderOptions ro = scene.render;
  ro.apply_imaging = false;
  const VolumeF32 f = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, ro);
  double fs = 0;
  for (float x : f.span()) fs += x;
  EXPECT_NEAR(res.scan.density_voxels, fs / f.size(), 0.003);
}

// Rows of R = 8 spheres joined by necks a/R = 0.5 (centres 1.875 R apart) at blur 1.5 and SNR 5: the
// binned distance maxima overstate the radius by ~1.2 voxel and sit up to ~1.7 voxel off centre, and
// with the suppression fraction 0.5 three of the 36 spheres were suppressed by their neighbours.
TEST(SegmentationNeighbours, NeckedSmallSpheresAtLowSnrAreNotSuppressed) {
  const double r = 8.0;
  const auto e = static_cast<std::int64_t>(std::ceil(4 * (2.1 * r + 3.0) + 8.0));
  auto scene = testing::MakeLattice({e, e, e}, 4, 3, 3, r, 0.1, 0.5, 1.0, 3.0, 2, 17);
  scene.render.imaging.psf_sigma_vox = 1.5;
  scene.render.imaging.snr = 5.0;
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  for (bool model : {false, true}) {
    SegmentationOptions o;
    o.refine.model_neighbours = model;
    const auto res = SegmentScan(v, o);
    std::vector<int> hits(scene.particles.size(), 0);
    for (std::int64_t k = 0; k < res.scan.particles.size(); ++k) {
      const auto [t, d] = testing::NearestSphere(scene.particles, res.scan.particles.position_m[k]);
      if (t >= 0 && d < 0.5 * scene.particles.radius_m[t]) ++hits[t];
    }
    for (std::size_t t = 0; t < hits.size(); ++t) EXPECT_EQ(hits[t], 1) << "sphere " << t << ", model " << model;
    EXPECT_EQ(res.scan.particles.size(), scene.particles.size()) << "model " << model;
  }
}

// The hole prior (refine.markers_per_particle): at blur 1.5 and SNR 10 a 2.5 x 3.5 voxel marker hole
// sits below the residual-patch test, yet two of them per R = 8 sphere raise the centre RMS from
// 0.039 to 0.096 voxel. Masking up to two deficits per sphere must cut that, and cost little where
// there are no holes.
double LatticeCentreRms(int holes_drilled, int holes_expected) {
  const double r = 8.0;
  const auto e = static_cast<std::int64_t>(std::ceil(4 * (2.1 * r + 3.0) + 8.0));
  auto scene = testing::MakeLattice({e, e, e}, 4, 3, 3, r, 0.1, 0.5, 1.0, 3.0, holes_drilled, 17);
  scene.render.imaging.psf_sigma_vox = 1.5;
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  SegmentationOptions o;
  o.refine.markers_per_particle = holes_expected;
  const auto res = SegmentScan(v, o);
  EXPECT_EQ(res.scan.particles.size(), scene.particles.size());
  double e2 = 0.0;
  for (std::int64_t k = 0; k < res.scan.particles.size(); ++k)
    e2 += std::pow(testing::NearestSphere(scene.particles, res.scan.particles.position_m[k]).second / 1e-6, 2);
  return std::sqrt(e2 / std::max<std::int64_t>(1, res.scan.particles.size()));
}

TEST(SegmentationNeighbours, ExpectedMarkerHolesAreMasked) {
  const double with_prior = LatticeCentreRms(2, 2), without = LatticeCentreRms(2, 0);
  // Measured 0.074 against 0.096 voxel.
  EXPECT_LT(with_prior, 0.85 * without);
  EXPECT_LT(with_prior, 0.085);
  // No holes drilled: measured 0.040 against 0.039 voxel.
  EXPECT_LT(LatticeCentreRms(0, 2), LatticeCentreRms(0, 0) + 0.01);
}

TEST(SegmentationNeighbours, MarkerCountIsChecked) {
  RefineOptions o;
  o.markers_per_particle = -1;
  EXPECT_THROW(o.Check(), OptionError);
  o.markers_per_particle = 9;
  EXPECT_THROW(o.Check(), OptionError);
}

TEST(SegmentationNeighbours, RedoShiftIsChecked) {
  RefineOptions o;
  EXPECT_NO_THROW(o.Check());
  for (double bad : {0.0, -0.1, 1.5, std::numeric_limits<double>::quiet_NaN()}) {
    o.redo_shift_vox = bad;
    EXPECT_THROW(o.Check(), OptionError) << bad;
  }
}

// Noise-free sintered packings (6-10 necks per sphere, two marker holes each): every sphere is found
// once and, where the voxel fit converged (not flagged) and the sphere is not cut by a face, its centre
// and radius are within a few hundredths of a voxel. On the noise-free render of the bundled sample the
// robust scale of the residuals fell to ~2e-4 of the contrast, below the blurred-ball model's own
// accuracy; the Tukey loss at that scale is rugged, and a Newton step jumped 0.73 voxel to a fit with
// a tenth of the shell as inliers (centre 0.54, radius -0.42 voxel off). The scale is floored at 1 %
// of the contrast now.
TEST(SegmentationNeighbours, NoiseFreePackingIsFittedToHundredthsOfAVoxel) {
  for (unsigned seed : {2u, 3u}) {
    for (double blur : {0.7, 1.0}) {
      testing::PackingSceneOptions po;
      po.shape = {96, 96, 96};
      po.radius_vox = 10.0;
      po.blur = blur;
      po.seed = seed;
      auto scene = testing::MakePacking(po);
      scene.render.imaging.noise = phantom::NoiseKind::kNone;
      const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
      SegmentationOptions o;
      o.refine.model_neighbours = true;
      const auto res = SegmentScan(v, o);
      const FitErrors e = CompareWithTruth(scene.particles, res.scan.particles);
      std::printf("seed %u blur %.1f: %lld of %lld found, centre rms %.4f worst %.4f, radius worst %.4f voxel\n", seed,
                  blur, static_cast<long long>(res.scan.particles.size()), static_cast<long long>(scene.particles.size()),
                  e.rms_centre, e.worst_centre, e.worst_radius);
      EXPECT_EQ(e.unmatched, 0) << "seed " << seed << " blur " << blur;
      for (std::size_t t = 0; t < e.hits.size(); ++t) EXPECT_EQ(e.hits[t], 1) << "truth sphere " << t << ", seed " << seed;
      // Measured worst centre / radius 0.006-0.055 / 0.005-0.040 voxel (before the floor: 0.013-0.096
      // / 0.005-0.083; seed 2 failed at both blurs).
      EXPECT_LT(e.worst_centre, 0.07) << "seed " << seed << " blur " << blur;
      EXPECT_LT(e.worst_radius, 0.05) << "seed " << seed << " blur " << blur;
      EXPECT_LT(e.rms_centre, 0.02) << "seed " << seed << " blur " << blur;
    }
  }
}

// Beam hardening (cupping): the contrast 25 % lower on the scanner's axis than at the corners. Each
// pair's neck was read with the scan's levels, so near the axis a neck's solid read short and its
// evidence weak. The necks now use a smooth trend of the spheres' own levels (SmoothLocalLevels).
// Necks of a >= 1.5 confirmed on this packing (209; Coble necks, blur 1, SNR 10): 188 without
// cupping; with it 184 (134 before, 75 ambiguous; at 15 % 186 against 172).
TEST(SegmentationNeighbours, CuppingDoesNotHideNecks) {
  testing::PackingSceneOptions po;
  po.shape = {96, 96, 96};
  po.radius_vox = 10.0;
  po.blur = 1.0;
  po.snr = 10.0;
  po.seed = 7;
  auto scene = testing::MakePacking(po);
  phantom::RenderOptions ro = scene.render;
  ro.apply_imaging = false;
  const VolumeF32 fraction = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, ro);
  int found_flat = 0;
  for (const double cupping : {0.0, 0.25}) {
    VolumeF32 v = fraction;
    const double cx = 0.5 * (v.nx() - 1), cy = 0.5 * (v.ny() - 1), r2 = cx * cx + cy * cy;
    for (std::int64_t z = 0; z < v.nz(); ++z)
      for (std::int64_t y = 0; y < v.ny(); ++y)
        for (std::int64_t x = 0; x < v.nx(); ++x)
          v(x, y, z) *= static_cast<float>(1.0 - cupping * (1.0 - ((x - cx) * (x - cx) + (y - cy) * (y - cy)) / r2));
    phantom::ApplyImaging(scene.render.imaging, v);
    const auto res = SegmentScan(v, SegmentationOptions{});
    ASSERT_EQ(res.scan.particles.size(), scene.particles.size()) << "cupping " << cupping;
    int necks = 0, found = 0;
    for (std::int64_t c = 0; c < scene.contacts.size(); ++c) {
      if (scene.contacts.neck_radius_m[c] < 1.5e-6) continue;
      const auto ti = testing::NearestSphere(res.scan.particles, scene.particles.position_m[scene.particles.IndexOf(scene.contacts.i[c])]).first;
      const auto tj = testing::NearestSphere(res.scan.particles, scene.particles.position_m[scene.particles.IndexOf(scene.contacts.j[c])]).first;
      ++necks;
      for (std::int64_t k = 0; k < res.scan.contacts.size(); ++k) {
        const auto a = res.scan.particles.IndexOf(res.scan.contacts.i[k]), b = res.scan.particles.IndexOf(res.scan.contacts.j[k]);
        if (((a == ti && b == tj) || (a == tj && b == ti)) && (res.scan.contacts.flags[k] & kContactNeck)) ++found;
      }
    }
    ASSERT_GT(necks, 150);
    if (cupping == 0.0) found_flat = found;
    else EXPECT_GE(found, found_flat - 8) << found << " of " << necks << " with cupping, " << found_flat << " without";
  }
}

}  // namespace
}  // namespace tomosinter
