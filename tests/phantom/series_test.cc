// Series truth: applied motions, markers, necks, times/temperatures, densities, callback hook.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "core/measure.h"
#include "core/units.h"
#include "phantom/series.h"

namespace tomosinter::phantom {
namespace {

constexpr double kVoxel = 2e-6;

// A 3 x 3 x 3 simple-cubic cluster of touching spheres (radius 10 um) centred in a 64^3 grid.
ParticleSet Cluster() {
  ParticleSet p;
  ParticleId id = 1;
  const Vec3 c = Vec3::Constant(31.5 * kVoxel);
  for (int z = -1; z <= 1; ++z)
    for (int y = -1; y <= 1; ++y)
      for (int x = -1; x <= 1; ++x) p.Add(id++, c + 19.9e-6 * Vec3(x, y, z), 10e-6);
  return p;
}

SeriesOptions Options() {
  SeriesOptions o;
  o.num_scans = 3;
  o.scan_interval_s = 300;
  o.schedule_time_s = {0, 600};
  o.schedule_temperature_K = {1000, 1300};
  o.render.shape = Shape3{64, 64, 64};
  o.render.voxel_size_m = kVoxel;
  o.markers.markers_per_particle = 2;
  o.markers.width_m = 2.5e-6;
  o.markers.depth_m = 4e-6;
  o.markers.second_width_m = 4e-6;
  o.markers.second_depth_m = 6e-6;
  o.motion.shrinkage_per_scan = 0.02;
  o.motion.rotation_max_deg = 5;
  o.motion.drift_per_scan_m = Vec3(1e-6, -0.5e-6, 0.2e-6);
  o.density_margin_vox = 20;
  o.contact_gap_m = 0.5e-6;
  return o;
}

TEST(PhantomSeries, TimesTemperaturesAndGrid) {
  const SeriesTruth t = GenerateSeriesTruth(Cluster(), Options());
  ASSERT_EQ(t.series.size(), 3u);
  for (std::size_t k = 0; k < 3; ++k) {
    const ScanInfo& info = t.series.scans[k].info;
    EXPECT_DOUBLE_EQ(info.time_s, 300.0 * k);
    EXPECT_NEAR(info.temperature_K, 1000 + 300 * (300.0 * k / 600.0), 1e-9);
    EXPECT_DOUBLE_EQ(info.voxel_size_m, kVoxel);
    EXPECT_EQ(info.shape, (Shape3{64, 64, 64}));
  }
  EXPECT_NO_THROW(t.series.Validate("phantom series"));
}

TEST(PhantomSeries, AppliedMotionMatchesTruth) {
  const SeriesOptions o = Options();
  const SeriesTruth t = GenerateSeriesTruth(Cluster(), o);
  const ParticleSet p0 = Cluster();
  Vec3 centre = Vec3::Zero();
  for (const Vec3& x : p0.position_m) centre += x;
  centre /= p0.size();
  for (std::size_t k = 1; k < t.series.size(); ++k) {
    const ParticleSet& a = t.series.scans[k - 1].particles;
    const ParticleSet& b = t.series.scans[k].particles;
    const ScanMotion& m = t.motion[k];
    ASSERT_EQ(m.id.size(), std::size_t(b.size()));
    for (std::int64_t i = 0; i < b.size(); ++i) {
      // Shrinkage towards the centroid plus the drift: x_k = c + 0.98 (x_{k-1} - c) + drift.
      const Vec3 expect = centre + 0.98 * (a.position_m[i] - centre) + o.motion.drift_per_scan_m;
      EXPECT_LT((b.position_m[i] - expect).norm(), 1e-15);
      EXPECT_LT((m.translation_m[i] - (b.position_m[i] - a.position_m[i])).norm(), 1e-18);
      const double angle = RadiansToDegrees(RotationAngle(m.rotation[i]));
      EXPECT_LE(angle, 5.0 + 1e-9);
      // Orientation update is dq * q_{k-1}.
      EXPECT_NEAR(RotationAngle((m.rotation[i] * a.world_from_particle[i]) *
                                b.world_from_particle[i].conjugate()),
                  0.0, 1e-9);
    }
  }
  // Pair distances shrink by 2 % per scan (rigid drift does not change them).
  const auto& s0 = t.series.scans[0].particles;
  const auto& s2 = t.series.scans[2].particles;
  EXPECT_NEAR((s2.position_m[0] - s2.position_m[26]).norm() /
                  (s0.position_m[0] - s0.position_m[26]).norm(),
              0.98 * 0.98, 1e-12);
}

TEST(PhantomSeries, MarkersFollowParticleRotation) {
  // The marker hole seen in the volume points along world_from_particle * direction_body.
  SeriesOptions o = Options();
  o.markers.markers_per_particle = 1;
  o.markers.width_m = 4e-6;
  o.markers.depth_m = 5e-6;
  o.motion.rotation_max_deg = 40;  // large rotation: the hole must move with the particle
  o.motion.shrinkage_per_scan = 0;
  o.motion.drift_per_scan_m = Vec3::Zero();
  ParticleSet single;
  single.Add(1, Vec3::Constant(31.5 * kVoxel), 20e-6);
  o.render.render_necks = false;
  const SeriesTruth t = GenerateSeriesTruth(single, o);
  ASSERT_EQ(t.series.scans[0].markers.size(), 1);
  for (std::size_t k = 0; k < t.series.size(); ++k) {
    const Scan& s = t.series.scans[k];
    const VolumeF32 with = RenderSeriesScan(t, k, o);
    const VolumeF32 without = RenderScan(s.particles, {}, {}, o.render);
    Vec3 centroid = Vec3::Zero();
    double mass = 0;
    for (std::int64_t z = 0; z < 64; ++z)
      for (std::int64_t y = 0; y < 64; ++y)
        for (std::int64_t x = 0; x < 64; ++x) {
          const double dm = without(x, y, z) - with(x, y, z);
          centroid += dm * Vec3(x, y, z);
          mass += dm;
        }
    const Vec3 dir = (centroid / mass - Vec3::Constant(31.5)).normalized();
    const Vec3 truth_dir = s.particles.world_from_particle[0] * s.markers.direction_body[0];
    EXPECT_GT(dir.dot(truth_dir), std::cos(DegreesToRadians(1.0))) << "scan " << k;
  }
  EXPECT_GT(RotationAngle(t.series.scans[2].particles.world_from_particle[0]), 0.0);
}

TEST(PhantomSeries, NecksGrowAndDensityIncreases) {
  const SeriesTruth t = GenerateSeriesTruth(Cluster(), Options());
  // 54 face contacts in a 3x3x3 cubic cluster.
  for (const Scan& s : t.series.scans) EXPECT_EQ(s.contacts.size(), 54);
  for (std::size_t k = 1; k < t.series.size(); ++k) {
    for (std::int64_t c = 0; c < 54; ++c) {
      EXPECT_GE(t.series.scans[k].contacts.neck_radius_m[c],
                t.series.scans[k - 1].contacts.neck_radius_m[c]);
      // Coble: a^2 = 2 R h with R = 10 um for equal spheres.
      const double h = t.series.scans[k].contacts.overlap_m[c];
      EXPECT_NEAR(t.series.scans[k].contacts.neck_radius_m[c], std::sqrt(2 * 10e-6 * h), 1e-12);
    }
    EXPECT_GT(t.series.scans[k].density_voxels, t.series.scans[k - 1].density_voxels);
  }
  // Necks add solid, markers remove some: the geometry fraction differs from the sphere union.
  for (const Scan& s : t.series.scans) {
    EXPECT_GT(s.density_particles, 0.2);
    EXPECT_LT(s.density_particles, 1.0);
  }
}

TEST(PhantomSeries, DensityOfSphereUnionIsExact) {
  // One sphere fully inside the region: fraction = (4/3 pi R^3) / region volume.
  SeriesOptions o = Options();
  o.num_scans = 1;
  o.markers.markers_per_particle = 0;
  o.density_margin_vox = 10;
  ParticleSet single;
  single.Add(1, Vec3(31.2, 32.4, 31.9) * kVoxel, 15e-6);
  const SeriesTruth t = GenerateSeriesTruth(single, o);
  const double region = std::pow(44 * kVoxel, 3);
  const double exact = 4.0 / 3.0 * kPi * std::pow(15e-6, 3) / region;
  EXPECT_NEAR(t.series.scans[0].density_particles / exact, 1.0, 1e-5);
  EXPECT_NEAR(t.series.scans[0].density_voxels / exact, 1.0, 1e-5);
}

TEST(PhantomSeries, CallbackDrivesMotion) {
  SeriesOptions o = Options();
  o.markers.markers_per_particle = 0;
  int calls = 0;
  const MotionCallback dem = [&](const ParticleSet& prev, double t0, double t1) {
    ++calls;
    EXPECT_DOUBLE_EQ(t1 - t0, 300.0);
    ParticleSet next = prev;
    for (Vec3& x : next.position_m) x += Vec3(1e-6, 0, 0);
    return next;
  };
  const SeriesTruth t = GenerateSeriesTruth(Cluster(), o, dem);
  EXPECT_EQ(calls, 2);
  for (std::size_t k = 1; k < 3; ++k)
    for (const Vec3& d : t.motion[k].translation_m) EXPECT_LT((d - Vec3(1e-6, 0, 0)).norm(), 1e-15);
}

TEST(PhantomSeries, RollingKeepsContactDistanceAndSpinsNoSlip) {
  SeriesOptions o = Options();
  o.markers.markers_per_particle = 0;
  o.motion = MotionOptions{};
  o.motion.shrinkage_per_scan = 0;
  o.motion.rotation_max_deg = 0;
  o.motion.rolling_fraction = 1.0;
  o.motion.rolling_angle_deg = 3.0;
  o.num_scans = 2;
  const SeriesTruth t = GenerateSeriesTruth(Cluster(), o);
  const ParticleSet& a = t.series.scans[0].particles;
  const ScanMotion& m = t.motion[1];
  int rolled = 0;
  for (std::size_t i = 0; i < m.id.size(); ++i) {
    if (m.rolled_over[i] == kInvalidParticleId) continue;
    ++rolled;
    const ParticleIndex j = a.IndexOf(m.rolled_over[i]);
    const Vec3 before = a.position_m[i] - a.position_m[j];
    const Vec3 after = a.position_m[i] + m.translation_m[i] - a.position_m[j];
    EXPECT_NEAR(after.norm(), before.norm(), 1e-15);
    EXPECT_NEAR(std::acos(std::clamp(before.normalized().dot(after.normalized()), -1.0, 1.0)),
                DegreesToRadians(3.0), 1e-9);
    // No slip, equal radii: the body turns by 2 theta.
    EXPECT_NEAR(RotationAngle(m.rotation[i]), 2 * DegreesToRadians(3.0), 1e-9);
  }
  EXPECT_EQ(rolled, 27);
}

TEST(PhantomSeries, RejectsBadOptions) {
  SeriesOptions o = Options();
  o.markers.depth_m = 11e-6;  // deeper than the 10 um radius
  o.markers.markers_per_particle = 1;
  try {
    GenerateSeriesTruth(Cluster(), o);
    FAIL() << "marker deeper than the particle radius accepted";
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("radius"), std::string::npos) << e.what();
  }
  o = Options();
  o.motion.shrinkage_per_scan = -0.01;
  EXPECT_THROW(GenerateSeriesTruth(Cluster(), o), OptionError);
  o = Options();
  o.density_margin_vox = 40;  // empty region
  EXPECT_THROW(GenerateSeriesTruth(Cluster(), o), OptionError);
  o = Options();
  o.schedule_temperature_K = {1000};
  EXPECT_THROW(GenerateSeriesTruth(Cluster(), o), OptionError);
}

TEST(PhantomSeries, VolumesAreDeterministic) {
  SeriesOptions o = Options();
  o.num_scans = 2;
  o.render.apply_imaging = true;
  o.render.imaging.noise = NoiseKind::kGaussian;
  o.render.imaging.psf_sigma_vox = 0.7;
  const Series a = GenerateSeries(Cluster(), o);
  const Series b = GenerateSeries(Cluster(), o);
  ASSERT_EQ(a.volumes.size(), 2u);
  EXPECT_EQ(a.volumes[1].storage(), b.volumes[1].storage());
  EXPECT_NE(a.volumes[0].storage(), a.volumes[1].storage());
}

}  // namespace
}  // namespace tomosinter::phantom
