// Sub-voxel refinement of candidate spheres: radial grey-level profiles along evenly spread
// (Fibonacci) directions, the surface at the strongest grey-level descent of each profile (parabolic
// sub-sample peak), automatic exclusion of profiles that meet a neighbour, the volume border, a weak
// or inverted edge, then a robust geometric sphere fit (algebraic start, Gauss-Newton with Tukey or
// Huber weights), iterated with re-centred profiles. The inward curvature bias of the maximum-gradient
// surface of a blurred sphere (~ sigma^2 / R) is corrected with the edge blur sigma, given or
// estimated from the profiles. Last (RefineOptions::voxel_fit), each sphere is refitted to its shell's
// voxels with the exact blurred-ball model (no curvature bias, every edge voxel used). Voxel units,
// coordinates of the given volume.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "core/log.h"
#include "core/types.h"
#include "core/volume.h"
#include "segmentation/candidates.h"
#include "segmentation/filters.h"
#include "segmentation/options.h"

namespace tomosinter {

// Directions spread evenly on the unit sphere (Fibonacci lattice), deterministic.
std::vector<Vec3> FibonacciDirections(int n);

// Robust geometric sphere fit to surface points.
struct SphereFit {
  bool ok = false;
  Vec3 centre = Vec3::Zero();
  double radius = 0.0;
  double rms_residual = 0.0;   // RMS geometric residual of the inliers
  double centre_sigma = 0.0;   // 1-sigma centre uncertainty (RMS over axes) from the covariance
  double radius_sigma = 0.0;   // 1-sigma radius uncertainty from the covariance
  int num_inliers = 0;         // points with a non-zero robust weight (Tukey) / within k sigma (Huber)
  std::vector<double> weights; // final robust weight of each point
};
// loss: "tukey" or "huber"; k: loss scale in robust sigmas (1.4826 MAD, floored at `min_scale`).
SphereFit FitSphere(const std::vector<Vec3>& points, const std::string& loss, double k,
                    double min_scale = 0.05);

// Width s of the edge f(u) = A + B Phi(-(u - u0) / s) fitted (Gauss-Newton) to samples (u, f);
// `fallback` when there are fewer than 20 samples or the fit fails.
double FitErfWidth(const std::vector<double>& u, const std::vector<double>& f, double fallback);

// A marker hole found by the voxel fit (refine.markers_per_particle > 0 with the modelled fit):
// unit direction from the centre in the volume's axes, the box's half-width and depth (voxels) and
// the matched-filter score (robust sigmas, negative; NaN for a modelled box).
struct DetectedHole {
  Vec3 direction = Vec3::UnitX();
  double half_width_vox = 0.0, depth_vox = 0.0, score = 0.0;
};

// How a sphere's voxel fit moves with one modelled neighbour's sphere, A = d(c, R)/d(c_k, R_k),
// reduced to the four sums of squares that propagate an isotropic neighbour covariance
// (PropagateNeighbourErrors): voxel units.
struct NeighbourSensitivity {
  std::size_t index = 0;  // the neighbour's index into the sphere list
  float cc = 0, cr = 0;   // |dc/dc_k|_F^2, |dc/dR_k|^2
  float rc = 0, rr = 0;   // |dR/dc_k|^2, (dR/dR_k)^2
};

struct RefinedSphere {
  bool valid = false;            // false: rejected (no sphere found at this candidate)
  Vec3 centre_vox = Vec3::Zero();
  double radius_vox = 0.0;       // bias-corrected radius
  double residual_vox = 0.0;     // RMS fit residual
  double centre_sigma_vox = 0.0;   // the fit's, given its neighbours (per axis)
  double radius_sigma_vox = 0.0;
  // With the neighbours' own errors propagated (PropagateNeighbourErrors; the fit's own where it has
  // no sensitivities, i.e. did not model its neighbours): what is reported.
  double centre_sigma_marginal_vox = 0.0;
  double radius_sigma_marginal_vox = 0.0;
  std::vector<NeighbourSensitivity> sensitivity;  // its last voxel fit's (VoxelFit)
  int num_profiles = 0;          // inlier profiles of the final fit
  int num_directions = 0;        // profiles cast
  std::uint32_t flags = 0;       // ParticleFlag bits (border, poor fit)
  std::vector<DetectedHole> holes;  // its marker holes, strongest first (empty: none sought or found)
  // Local grey levels of pore and solid about the sphere from its voxel fit (NaN: none fitted).
  double pore_grey = std::numeric_limits<double>::quiet_NaN();
  double solid_grey = std::numeric_limits<double>::quiet_NaN();
};

struct RefineStats {
  double edge_sigma_vox = 0.0;   // edge blur used for the bias correction (given or estimated)
  bool edge_sigma_estimated = false;
  std::int64_t profiles_cast = 0;
  std::int64_t profiles_used = 0;
  std::int64_t rejected = 0;     // candidates without an acceptable sphere
  std::int64_t from_unexplained_solid = 0;  // spheres found from solid no candidate's sphere explains (appended)
  bool unexplained_search_given_up = false;  // over 2 % of the 2x2x2 blocks unexplained solid: not searched
  std::int64_t outliers_refitted = 0;  // fits over twice the median uncertainty replaced from another start
  bool stopped = false;          // the progress callback asked to stop (results of the last pass)
};

// The reported uncertainties of spheres fitted with their neighbours modelled: each fit holds its
// neighbours' spheres fixed, so its own sigma leaves out their errors, which move it through its
// sensitivity to them (RefinedSphere::sensitivity). First order, neighbours independent and
// isotropic: var_c = sigma_c^2 + (1/3) sum_k (|dc/dc_k|^2 s_c,k^2 + |dc/dR_k|^2 s_r,k^2), var_R
// likewise, with the neighbours' own marginal s (two sweeps from their conditional sigmas). Spheres
// without sensitivities keep their sigmas; invalid neighbours count zero. Fills *_marginal_vox.
void PropagateNeighbourErrors(std::vector<RefinedSphere>* spheres);

// One result per candidate, in order, then one per sphere found in solid that no candidate's sphere
// explains (stats->from_unexplained_solid of them valid; with modelled neighbours only).
template <typename T>
std::vector<RefinedSphere> RefineSpheres(const Volume<T>& v, const std::vector<Candidate>& candidates,
                                         const GreyLevels& levels, const RefineOptions& options,
                                         RefineStats* stats, const ProgressCallback& progress);

}  // namespace tomosinter
