// The final stage of sphere refinement (RefineSpheres, refine.h): a Gauss-Newton fit of the exact
// blurred-ball model to each sphere's shell voxels, the touching neighbours masked or modelled
// (RefineOptions::model_neighbours). Internal to segmentation: refine.cc, face_starts.h and their tests.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/types.h"
#include "core/volume.h"
#include "segmentation/refine.h"
#include "segmentation/robust_stats.h"
#include "segmentation/sampler.h"

namespace tomosinter::refine_detail {


struct Neighbour {
  Vec3 centre;
  double radius;
  std::size_t index;  // into the sphere list
};

// Blurred ball of one neighbour, tabulated once per particle over t = u - R (step 1/16 voxel, value
// only: the neighbours are fixed during a sphere's fit); 1 below the table, 0 beyond it.
class NeighbourBall {
 public:
  static constexpr double kStep = 1.0 / 16.0;
  NeighbourBall() = default;
  NeighbourBall(double r, double s);  // tabulated over |t| <= 4 s + 0.5
  double reach() const { return reach_; }  // |t| beyond which the value is 1 (inside) or 0
  double Slope(double t) const { return (At(t + kStep) - At(t - kStep)) * (0.5 / kStep); }  // d/dt
  double At(double t) const {
    const double x = (t - t0_) * (1.0 / kStep);
    if (x <= 0) return 1.0;
    const int k = static_cast<int>(x);
    if (k >= static_cast<int>(f_.size()) - 1) return 0.0;
    const double w = x - k;
    return f_[k] + w * (f_[k + 1] - f_[k]);
  }

 private:
  double reach_ = 0.0, t0_ = 0.0;
  std::vector<float> f_;
};

// Final sub-voxel fit of the blurred-ball model A + B (ball(|q - c|; R, sigma) + g) to the voxels of
// the sphere's shell (|q - c| - R within 3 sigma + 1), Gauss-Newton with Tukey weights; g is the
// neighbours' blurred balls (their spheres from the profile fit, fixed), so the voxels next to a
// neighbour are modelled rather than masked: in a random packing with 6-10 contacts a mask of
// R_k + 3 sigma + 1 about every neighbour left too little of the shell. Lenses, neck fillets and
// marker holes, which the model lacks, are found from the residuals after a first fit on a subset
// (with the model, up to `expected_holes` deficits per sphere even below the outlier test)
// and removed (MaskAnomalies), then the fit is finished on the rest.
// Uses every voxel of the edge, not one sample per profile: the noise-limited error shrinks to
// about the Cramer-Rao bound of the shell, and the model has no curvature bias.
// Cost: the profile (R, sigma) go into a tabulated radial profile per iteration (BallTable, no
// exp/erf per voxel); the IRLS iterations from the profile fit's start run on a regular subset of
// ~kSubset voxels (7 parameters; the start is within a few 0.1 voxel); then, on the whole shell, one
// Newton step of the Tukey M-estimator at a fixed scale and chord steps until the centre/radius
// update (or the next one predicted) is below 1e-4 voxel: typically 1.5 passes over the shell.
// Test hook: false makes the voxel fit use its portable kernel for the normal equations even where the
// CPU has AVX2 and FMA (its vectorised kernel is chosen at run time then); true restores the choice.
// Returns whether the vectorised kernel is available on this CPU. Not for use while fits run.
bool UseVectorKernel(bool enable);

// A marker hole the fit found (masked or modelled): unit direction from the centre (the volume's
// axes), half-width a and depth L of its box (voxels; the best template's with masking, the fitted
// box's with model_holes) and its matched-filter score (robust sigmas, negative; NaN when modelled).
struct FoundHole {
  Vec3 dir = Vec3::UnitX();
  double a = 0.0, depth = 0.0, z = 0.0;
};

// The fit's settings.
struct VoxelFitSettings {
  double sigma = 1.0;          // the data's edge blur (voxels)
  bool model = true;           // model the neighbours' blurred balls (else mask them)
  int expected_holes = 0;      // marker holes per sphere
  bool model_holes = false;    // fit them as blurred boxes with the sphere (else mask them)
  bool report_holes = true;    // return the holes found (VoxelFitResult::holes)
  // With modelled neighbours the fit may end up to max(2, reach R) voxels from its start (R: the
  // start's radius), collecting a new shell up to max_shells times as it goes.
  double reach = 0.5;
  int max_shells = 3;
};
// What a fit that converged gives.
struct VoxelFitResult {
  Vec3 centre = Vec3::Zero();
  double radius = 0.0;
  double centre_sigma = 0.0, radius_sigma = 0.0;  // 1-sigma, given the neighbours (per axis for the centre)
  // The sphere's holes, up to expected_holes, strongest first: with masking the matched-filter holes
  // of the last anomaly search below -3.5 (hole_search.h; beside a neck zone too: reported, though a
  // box is not modelled there), with model_holes the fitted boxes.
  std::vector<FoundHole> holes;
  // The fitted local levels A and A + B as solid fractions of the sampler's levels (the model is
  // A + B (ball + neighbours - holes)).
  double pore = 0.0, solid = 1.0;
  // With modelled neighbours and no modelled holes: how the fit moves with each neighbour's sphere
  // (NeighbourSensitivity, refine.h), d(c, R)/d(c_k, R_k) = -H^-1 C_k, H this fit's curvature,
  // C_k = sum psi' J (d residual / d(c_k, R_k))^T; else empty.
  std::vector<NeighbourSensitivity> sensitivity;
};
// Fits the sphere started at (centre, radius); false where the fit does not converge near its start
// (*out is then unspecified).
template <typename T>
bool VoxelFit(const Volume<T>& v, const Sampler<T>& smp, const std::vector<Neighbour>& nb,
              const std::vector<NeighbourBall>& balls, const VoxelFitSettings& settings, const Vec3& centre,
              double radius, VoxelFitResult* out);

}  // namespace tomosinter::refine_detail
