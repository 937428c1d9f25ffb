// Spheres cut by the volume faces (issue 4, degenerate cases): every sphere whose centre lies inside
// the volume is found and flagged touches_border, at full resolution and binned.
#include <cmath>

#include <gtest/gtest.h>

#include "packing_scene.h"
#include "phantom/render.h"
#include "scene.h"
#include "test_volumes.h"
#include "segmentation/segment.h"

namespace tomosinter {
namespace {

using testing::MakeLattice;

TEST(SegmentationBorder, LatticeCentresNearTwoFaces) {
  // 3 x 3 x 3 spheres R ~ 20 in 100^3: the outer rows' centres lie ~5 voxels from the y and z faces
  // (and from the x faces: the necked rows are ~ as long as the volume). With the faces as pore in
  // the distance transform 5 of the 27 were lost at binning 1.
  const Shape3 shape{100, 100, 100};
  auto scene = MakeLattice(shape, 3, 3, 3, 20.0, 0.05, 0.3, 1.0, 2.0, 1, 41);
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  for (int b : {1}) {  // the default binning 2: the three-face test below
    SegmentationOptions o;
    o.candidates.binning = b;
    const auto res = SegmentScan(v, o);
    int found = 0;
    for (std::int64_t t = 0; t < scene.particles.size(); ++t) {
      const Vec3 c = scene.particles.position_m[t] * 1e6;
      double best = 1e9;
      std::int64_t k_best = -1;
      for (std::int64_t k = 0; k < res.scan.particles.size(); ++k) {
        const double d = (res.scan.particles.position_m[k] * 1e6 - c).norm();
        if (d < best) best = d, k_best = k;
      }
      if (best < 0.5) {
        ++found;
        EXPECT_NEAR(res.scan.particles.radius_m[k_best] * 1e6, scene.particles.radius_m[t] * 1e6, 0.3);
      }
    }
    EXPECT_EQ(found, scene.particles.size()) << "binning " << b;
    EXPECT_EQ(res.scan.particles.size(), scene.particles.size()) << "binning " << b;
    EXPECT_EQ(res.summary.num_touching_border, 26) << "binning " << b;  // all but the middle one
  }
}

TEST(SegmentationBorder, CentreTwoVoxelsFromOneTwoOrThreeFaces) {
  // Documented limit (docs/segmentation.md): a sphere whose centre lies >= 2 voxels inside every face
  // is found, however many faces cut it (3 faces at h = 2: ~1/5 of the sphere inside the volume).
  const double r = 16.0;
  for (int faces : {1, 2, 3})
    for (double h : {2.0}) {
      const Vec3 c(h + 0.23, faces >= 2 ? h - 0.17 : 24.1, faces >= 3 ? h + 0.31 : 23.8);
      const VolumeF32 v = testing::RenderSpheres({48, 48, 48}, {{c, r}, {{38, 38, 38}, 6.0}}, 1.0, 10.0);
      const auto res = SegmentScan(v, SegmentationOptions{});
      ASSERT_EQ(res.scan.particles.size(), 2) << faces << " faces, h " << h;
      double best = 1e9;
      for (std::int64_t k = 0; k < 2; ++k) {
        const double d = (res.scan.particles.position_m[k] - c).norm();
        if (d < best) {
          best = d;
          EXPECT_NEAR(res.scan.particles.radius_m[k], r, 0.3) << faces << " faces, h " << h;
          EXPECT_TRUE(res.scan.particles.flags[k] & kParticleTouchesBorder);
        }
      }
      EXPECT_LT(best, 0.4) << faces << " faces, h " << h;
    }
}

TEST(SegmentationBorder, SpheresWithTheirCentreOutsideAreFound) {
  // A window cut from a larger packing (the field of view inside the sample): spheres along the faces
  // have their centre outside the volume. Their distance maximum lies inside, several voxels from
  // the centre with a radius several voxels short, beyond the voxel fit's reach from it. Before the
  // starts beyond the face (face_starts.cc, FaceStarts) 3 of the 19 whose centre lies up to 0.3 R
  // outside were found here; 16 with them, 17 with the start from the visible solid's centroid
  // (VisibleSolidStart: a distance maximum pulled sideways by a fat neck; the rest sit in edges and
  // corners). Spheres up to 0.5 R outside
  // are fitted too (30 of 51 at 0.3-0.5 R), their centres extrapolated: median 0.2, worst 2.2 voxels
  // off (flagged touches_border, as every sphere the faces cut). R ~ 10, necks a/R 0.2-0.5, blur 1,
  // SNR 10.
  testing::PackingSceneOptions po;
  po.shape = {104, 104, 104};
  po.seed = 3;
  testing::LatticeScene scene = testing::MakePacking(po);
  const double shift = 16.0;  // voxels cut from every low face (and as much from the high ones)
  scene.render.shape = {72, 72, 72};
  scene.render.origin_m = Vec3::Constant(shift * 1e-6);
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  const auto res = SegmentScan(v, SegmentationOptions{});
  int outside = 0, found = 0;
  for (std::int64_t t = 0; t < scene.particles.size(); ++t) {
    const Vec3 c = scene.particles.position_m[t] * 1e6 - Vec3::Constant(shift);  // voxel coordinates
    const double r = scene.particles.radius_m[t] * 1e6;
    const double beyond = std::max((-0.5 - c.array()).maxCoeff(), (c.array() - 71.5).maxCoeff());
    if (!(beyond > 0.0 && beyond <= 0.3 * r)) continue;
    ++outside;
    double best = 1e9;
    for (std::int64_t k = 0; k < res.scan.particles.size(); ++k)
      best = std::min(best, (res.scan.particles.position_m[k] * 1e6 - Vec3::Constant(shift) - c).norm());
    if (best < 0.5) ++found;
  }
  ASSERT_GE(outside, 10);
  EXPECT_GE(found, 0.85 * outside) << found << " of " << outside;
  // False particles: farther than half their radius from every sphere of the packing (a radius-3
  // sliver in an edge, before and now; without the small-and-mostly-outside rule of the face starts
  // two R ~ 5.5 fits of edge pieces beside R ~ 10 spheres were added).
  int false_particles = 0;
  for (std::int64_t k = 0; k < res.scan.particles.size(); ++k) {
    double best = 1e9;
    for (std::int64_t t = 0; t < scene.particles.size(); ++t)
      best = std::min(best, (res.scan.particles.position_m[k] - scene.particles.position_m[t]).norm());
    false_particles += best > 0.5 * res.scan.particles.radius_m[k];
  }
  EXPECT_LE(false_particles, 1);
}

}  // namespace
}  // namespace tomosinter
