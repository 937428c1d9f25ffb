// Binned candidate detection (candidates.binning): same spheres as the full-resolution pass, candidate
// centres within the block quantisation, odd volume shapes (partial blocks) handled.
#include <cmath>

#include <gtest/gtest.h>

#include "phantom/render.h"
#include "scene.h"
#include "segmentation/candidates.h"
#include "segmentation/segment.h"

namespace tomosinter {
namespace {

using testing::MakeLattice;
using testing::NearestSphere;

// Distance from p (voxels) to the nearest truth centre, and that centre's index.
double Nearest(const ParticleSet& truth, double vs, const Vec3& p, std::int64_t* index) {
  double best = 1e30;
  for (std::int64_t t = 0; t < truth.size(); ++t) {
    const double d = (truth.position_m[t] / vs - p).norm();
    if (d < best) best = d, *index = t;
  }
  return best;
}

TEST(SegmentationBinning, CandidatesWithinTheBlockOfEachSphere) {
  // Odd extents: the last block in every axis is partial.
  const Shape3 shape{67, 61, 65};
  auto scene = MakeLattice(shape, 3, 2, 2, 9.0, 0.1, 0.4, 1.0, 3.0, 1, 31);
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  const GreyLevels levels = EstimateGreyLevels(ComputeHistogramOf(v, 512), GreyLevelOptions{});
  for (int b : {1, 2, 3}) {
    CandidateOptions co;
    co.binning = b;
    CandidateStats cs;
    const auto cands = DetectCandidates(v, levels, co, SlabOptions{}, &cs, {});
    std::vector<int> hits(scene.particles.size(), 0);
    for (const auto& c : cands) {
      std::int64_t t = -1;
      const double d = Nearest(scene.particles, v.voxel_size_m(), c.centre_vox, &t);
      // Quantisation of a block centre (b/2 per axis) plus the full-resolution pass's own ~1 voxel.
      EXPECT_LT(d, 1.0 + 0.5 * std::sqrt(3.0) * b) << "binning " << b;
      EXPECT_NEAR(c.radius_vox, scene.particles.radius_m[t] / v.voxel_size_m(), 1.0 + 0.5 * b) << "binning " << b;
      ++hits[t];
    }
    for (int h : hits) EXPECT_EQ(h, 1) << "binning " << b;
    EXPECT_GT(cs.peak_slab_bytes, 0);
    if (b > 1) {
      EXPECT_LT(cs.peak_slab_bytes, 9 * v.size() / (b * b * b) + 9 * v.nx() * v.ny());
    }
  }
}

TEST(SegmentationBinning, RefinedSpheresDoNotDependOnTheBinning) {
  const Shape3 shape{72, 48, 40};
  auto scene = MakeLattice(shape, 3, 2, 1, 10.0, 0.1, 0.5, 1.0, 3.0, 1, 37);
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  for (bool model : {false, true}) {
    SegmentationOptions full, binned;
    full.candidates.binning = 1;
    binned.candidates.binning = 2;
    full.refine.model_neighbours = binned.refine.model_neighbours = model;
    const auto a = SegmentScan(v, full), b = SegmentScan(v, binned);
    ASSERT_EQ(a.scan.particles.size(), scene.particles.size());
    ASSERT_EQ(b.scan.particles.size(), scene.particles.size());
    // Masking neighbours: the refinement converges from either start to the same fit up to its own
    // iteration tolerance. Modelling them (the default): the neck-zone and marker masks are discrete
    // decisions taken from the first fit, and two starts 1-2 voxels apart can end with different
    // masks, measured 0.032 and 0.039 voxel apart in 2 of these 6 spheres (about the centre's RMS
    // error at R 10, blur 1, SNR 10: 0.045 at R 8 and 0.012 at R 15 in `segmentation_bench cases`);
    // bounded here at 0.05 (open: a start-free mask).
    const double tol = model ? 0.05 : 0.02;
    for (std::int64_t k = 0; k < b.scan.particles.size(); ++k) {
      const auto [j, best] = NearestSphere(a.scan.particles, b.scan.particles.position_m[k]);
      EXPECT_LT(best / v.voxel_size_m(), tol) << "model_neighbours " << model;
      EXPECT_NEAR(a.scan.particles.radius_m[j] / v.voxel_size_m(), b.scan.particles.radius_m[k] / v.voxel_size_m(), tol)
          << "model_neighbours " << model;
    }
    EXPECT_EQ(a.summary.num_contacts, b.summary.num_contacts) << "model_neighbours " << model;
  }
}

TEST(SegmentationBinning, OptionIsChecked) {
  CandidateOptions o;
  o.binning = 0;
  EXPECT_THROW(o.Check(), OptionError);
  o.binning = 5;
  EXPECT_THROW(o.Check(), OptionError);
}

}  // namespace
}  // namespace tomosinter
