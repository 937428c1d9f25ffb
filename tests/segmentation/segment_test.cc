#include "segmentation/segment.h"

#include <cmath>

#include <gtest/gtest.h>

#include "core/measure.h"
#include "phantom/render.h"
#include "scene.h"

namespace tomosinter {
namespace {

using testing::MakeLattice;

struct Match {
  int found = 0, missed = 0, extra = 0;
  double centre_rms = 0, radius_rms = 0;
  std::vector<std::int64_t> truth_of;  // detected index -> truth index (-1)
};

Match MatchParticles(const ParticleSet& truth, const ParticleSet& det, bool interior_only, Shape3 shape) {
  Match m;
  m.truth_of.assign(det.size(), -1);
  std::vector<int> hits(truth.size(), 0);
  double se_c = 0, se_r = 0;
  int n = 0;
  for (std::int64_t k = 0; k < det.size(); ++k) {
    std::int64_t best = -1;
    double bd = 1e30;
    for (std::int64_t t = 0; t < truth.size(); ++t) {
      const double d = (det.position_m[k] - truth.position_m[t]).norm();
      if (d < bd) bd = d, best = t;
    }
    if (best >= 0 && bd < 0.5 * truth.radius_m[best]) {
      m.truth_of[k] = best;
      ++hits[best];
      const Vec3 c = truth.position_m[best] * 1e6;
      const double r = truth.radius_m[best] * 1e6;
      const bool inside = (c.array() - r > 0).all() && (c.array() + r < Eigen::Array3d(shape.nx, shape.ny, shape.nz) - 1).all();
      if (!interior_only || inside) {
        se_c += (det.position_m[k] - truth.position_m[best]).squaredNorm() * 1e12;
        se_r += std::pow((det.radius_m[k] - truth.radius_m[best]) * 1e6, 2);
        ++n;
      }
    } else {
      ++m.extra;
    }
  }
  for (int h : hits) {
    if (h == 0) ++m.missed;
    if (h >= 1) ++m.found;
    if (h > 1) m.extra += h - 1;
  }
  m.centre_rms = n ? std::sqrt(se_c / n) : 0;
  m.radius_rms = n ? std::sqrt(se_r / n) : 0;
  return m;
}

TEST(SegmentationScan, NeckedLatticeAccuracy) {
  const Shape3 shape{96, 96, 96};
  auto scene = MakeLattice(shape, 4, 3, 3, 10.0, 0.1, 0.5, 1.0, 3.0, 1, 11);
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  SegmentationOptions o;
  const auto res = SegmentScan(v, o);
  std::printf("%s", res.summary.BriefReport().c_str());
  const Match m = MatchParticles(scene.particles, res.scan.particles, true, shape);
  std::printf("found %d missed %d extra %d centre rms %.4f radius rms %.4f\n", m.found, m.missed, m.extra,
              m.centre_rms, m.radius_rms);
  EXPECT_EQ(m.missed, 0);
  EXPECT_EQ(m.extra, 0);
  EXPECT_LT(m.centre_rms, 0.05);
  EXPECT_LT(m.radius_rms, 0.05);
  // Contacts.
  int tp = 0, fp = 0, amb = 0;
  double se_a = 0;
  for (std::int64_t c = 0; c < res.scan.contacts.size(); ++c) {
    const auto a = m.truth_of[res.scan.particles.IndexOf(res.scan.contacts.i[c])];
    const auto b = m.truth_of[res.scan.particles.IndexOf(res.scan.contacts.j[c])];
    if (res.scan.contacts.flags[c] & kContactAmbiguous) {
      ++amb;
      continue;
    }
    bool truth = false;
    double a_true = 0;
    for (std::int64_t t = 0; t < scene.contacts.size(); ++t) {
      const auto ti = scene.particles.IndexOf(scene.contacts.i[t]), tj = scene.particles.IndexOf(scene.contacts.j[t]);
      if ((ti == a && tj == b) || (ti == b && tj == a)) truth = true, a_true = scene.contacts.neck_radius_m[t];
    }
    if (truth) {
      ++tp;
      se_a += std::pow((res.scan.contacts.neck_radius_m[c] - a_true) * 1e6, 2);
    } else {
      ++fp;
    }
  }
  std::printf("contacts tp %d fp %d ambiguous %d of %lld; neck rms %.3f\n", tp, fp, amb,
              static_cast<long long>(scene.contacts.size()), tp ? std::sqrt(se_a / tp) : 0.0);
  EXPECT_EQ(tp, scene.contacts.size());
  EXPECT_EQ(fp, 0);
  EXPECT_LT(std::sqrt(se_a / std::max(tp, 1)), 0.5);
  // Each contact carries the evidence its decision rests on (a neck needs 2 ln B >= 6; an ambiguous
  // pair has less, or a waist under the counting limit; NaN where the link was not measured).
  ASSERT_EQ(res.scan.contacts.evidence.size(), static_cast<std::size_t>(res.scan.contacts.size()));
  for (std::int64_t c = 0; c < res.scan.contacts.size(); ++c)
    if (res.scan.contacts.flags[c] & kContactNeck) {
      EXPECT_GE(res.scan.contacts.evidence[c], 6.0) << c;
    }
  // Density in the ROI: truth from the rendered solid fraction.
  phantom::RenderOptions ro = scene.render;
  ro.apply_imaging = false;
  const VolumeF32 f = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, ro);
  double fs = 0;
  for (float x : f.span()) fs += x;
  const double density_true = fs / f.size();
  std::printf("density voxels %.5f particles %.5f true %.5f; Z %.3f\n", res.scan.density_voxels,
              res.scan.density_particles, density_true, res.scan.coordination_all);
  EXPECT_NEAR(res.scan.density_voxels, density_true, 0.003);
}

TEST(SegmentationScan, SlabSizeDoesNotChangeResults) {
  const Shape3 shape{64, 64, 72};
  auto scene = MakeLattice(shape, 3, 3, 3, 8.0, 0.15, 0.4, 1.0, 3.0, 2, 23);
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  SegmentationOptions whole, slabs;
  slabs.slabs.slab_slices = 10;
  slabs.candidates.max_radius_vox = 12.0;
  whole.candidates.max_radius_vox = 12.0;
  const auto a = SegmentScan(v, whole), b = SegmentScan(v, slabs);
  EXPECT_EQ(a.summary.slabs, 1);
  EXPECT_EQ(b.summary.slabs, 8);
  ASSERT_EQ(a.scan.particles.size(), b.scan.particles.size());
  ASSERT_EQ(a.scan.particles.size(), scene.particles.size());
  for (std::int64_t k = 0; k < a.scan.particles.size(); ++k) {
    EXPECT_EQ(a.scan.particles.position_m[k], b.scan.particles.position_m[k]);
    EXPECT_EQ(a.scan.particles.radius_m[k], b.scan.particles.radius_m[k]);
  }
  EXPECT_EQ(a.scan.contacts.size(), b.scan.contacts.size());
  EXPECT_NEAR(a.scan.density_voxels, b.scan.density_voxels, 1e-12);  // summation order only
}

TEST(SegmentationScan, CoordinationMatchesTruth) {
  const Shape3 shape{80, 80, 80};
  auto scene = MakeLattice(shape, 3, 3, 3, 9.0, 0.1, 0.3, 1.5, 3.0, 1, 5);
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  const auto res = SegmentScan(v, SegmentationOptions{});
  ASSERT_EQ(res.scan.particles.size(), scene.particles.size());
  const Coordination z_true = ComputeCoordination(scene.particles, scene.contacts, 0.0);
  EXPECT_NEAR(res.scan.coordination_all, z_true.all, 0.05);
  EXPECT_EQ(res.summary.num_ambiguous, 0);
}

}  // namespace
}  // namespace tomosinter
