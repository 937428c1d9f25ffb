// Matched-filter search for marker holes in the residuals of a sphere's voxel fit (voxel_fit.cc).
// Internal to segmentation (refine_detail).
//
// A marker hole drilled radially into a sphere removes solid over a blurred box; in the residuals
// r = data - model of a fit without it, it is the template g(q) = -B m(q) (hole_model.h). The
// linear matched filter for a hole aimed along d,
//   T(d) = sum_q g_d(q) r(q) / (s sqrt(sum_q g_d(q)^2)),
// is N(0, 1) over white noise of scale s and largest at a hole's direction. Here the sign is that of
// sum m r (a deficit scores negative).
// Its square is the drop of the sum of squared residuals when a hole of that shape is fitted with
// its depth of contrast free: the best linear test for a hole (Neyman-Pearson), against the
// per-cell residual sums it replaces, which split a hole's deficit over 2-4 cells of 3-5 sigmas each.
//
// Evaluation: the template is taken as separable, m ~ l(rho) h(u), with u = |q - c| (depth:
// h(u) = Phi((u - R + L)/sigma) - Phi((u - R)/sigma), the box along its axis) and rho the lateral
// distance from the axis (l: the box's cross-section 2a x 2a blurred by sigma, averaged over the
// box's roll, which is unknown). The voxels are binned once into cells of ~1.5 voxels on the sphere
// (cube map), with S_b = sum h r and E_b = sum h^2; then T(d) = sum_b l(rho_b) S_b /
// (s sqrt(sum_b l^2 E_b)) at every cell's direction (a cell is small beside the blurred footprint
// a + sigma, so the filter loses little by the binning). Two templates are tried (the hole model's
// start, a = 1.25, L = 3 voxels, and twice that, capped by the hole-size bounds): seed 003's markers
// are 5-8 um wide in spheres of 50-100 um.
#pragma once

#include <vector>

#include "core/types.h"

namespace tomosinter::refine_detail {

// A shell voxel for the search: offset from the sphere's centre (voxels) and residual (data - model;
// solid brighter than pore, so missing solid is negative).
struct HoleSearchVoxel {
  float x, y, z, res;
};

struct HoleCandidate {
  Vec3 dir;           // unit direction from the centre (the centroid of the score's peak)
  double z = 0.0;     // matched-filter score in robust sigmas of the scores (negative: missing solid)
  double a = 0.0;     // half-width of the template that scored best (voxels)
  double depth = 0.0;  // its depth L (voxels)
};

// Holes found by greedy matching pursuit on the matched-filter score, most negative first (at most
// max_count): each the score's minimum after the templates of the stronger ones were subtracted,
// at least a + a' from each of them, sought where a cell's own score is below -1.5; the search
// stops at the first score above stop_z (robust sigmas; 0: every negative one). Radius R and sigma in voxels, noise s (the
// residuals' robust scale, in their units). The scores are divided by the robust scale of the
// cells' own scores (floored at 1), which absorbs noise correlated between voxels. Returns nothing
// for fewer than 16 usable cells.
std::vector<HoleCandidate> SearchHoles(const std::vector<HoleSearchVoxel>& vox, double radius, double sigma,
                                       double noise, int max_count, double stop_z = 0.0);

}  // namespace tomosinter::refine_detail
