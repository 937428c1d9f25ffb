// Candidate sphere centres: maxima of the exact Euclidean distance transform of the solid phase,
// computed in z-slabs with halos (results do not depend on the slab size), then non-maximum
// suppression by sphere inclusion. Voxel units, coordinates of the given volume.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "core/log.h"
#include "core/types.h"
#include "core/volume.h"
#include "segmentation/filters.h"
#include "segmentation/options.h"

namespace tomosinter {

struct Candidate {
  Vec3 centre_vox = Vec3::Zero();  // voxel centre of the distance maximum
  double radius_vox = 0.0;         // distance value + 0.5 (radius of the thresholded sphere)
};

struct CandidateStats {
  std::int64_t local_maxima = 0;        // maxima before suppression
  std::int64_t hole_voxels_filled = 0;  // closed-pore voxels filled (summed over slabs, halos included)
  std::int64_t slabs = 0;
  std::int64_t slab_slices = 0;
  std::int64_t halo_slices = 0;
  std::int64_t peak_slab_bytes = 0;     // working memory of the largest slab
  bool stopped = false;                 // the progress callback asked to stop
};

// Normalised solid fraction of a grey value: (g - pore) / (solid - pore); 1 = solid for either polarity.
inline float SolidFractionOf(double g, const GreyLevels& levels) {
  return static_cast<float>((g - levels.pore) / (levels.solid - levels.pore));
}

// Candidates sorted by decreasing radius. Returns an empty set (stats->stopped) if the progress
// callback asks to stop.
template <typename T>
std::vector<Candidate> DetectCandidates(const Volume<T>& v, const GreyLevels& levels,
                                        const CandidateOptions& options, const SlabOptions& slabs,
                                        CandidateStats* stats, const ProgressCallback& progress);

// Automatic polarity (segmentation.grey.polarity = auto). For each polarity the candidates of that
// phase are detected on a coarse binning (<= ~1 Mvoxel), and `coverage` is the fraction of the phase
// (on a grid of <= ~2.5e5 voxels, threshold at the levels' midpoint) inside the union of its candidate
// balls (radius + b/2). A phase of spheres - separate, touching or sintered, at any volume fraction -
// is covered by the inscribed balls of its distance maxima almost completely (0.98-1.0 measured on
// spheres at solid fractions 0.06-0.6, necks up to a/R = 0.55); the pore space between them is not
// (0.87-0.93: tetrahedral and octahedral holes joined by throats, open space about a few spheres).
// The solid is the phase with the larger coverage; `confident` when they differ by >= 0.03.
// Limit: isolated rounded pores (final-stage sintering) are the sphere-like phase; set the polarity.
struct PolarityEstimate {
  double coverage_bright = 0.0;  // coverage of the bright phase by its candidate balls
  double coverage_dark = 0.0;
  bool bright = true;            // decision: the solid is the bright phase
  bool confident = false;
};
// `levels`: the histogram's levels for the bright polarity (pore = low, solid = high).
template <typename T>
PolarityEstimate EstimatePolarity(const Volume<T>& v, const GreyLevels& levels, const CandidateOptions& options);

// Non-maximum suppression by sphere inclusion: candidate j is dropped when a larger accepted
// candidate i has |c_i - c_j| < (r_i - s) + f (r_j - s), s = `radius_slack` (the quantisation error
// of binned candidates' radii, which would otherwise suppress a smaller sintered neighbour). Input in
// any order; output sorted by decreasing radius.
std::vector<Candidate> SuppressNonMaxima(std::vector<Candidate> candidates, double fraction,
                                         double radius_slack = 0.0);

// Starts for spheres the distance maxima miss: a small sphere between fat lenses to larger ones has
// no maximum of its own (its distance ridge rises into a neighbour), so no candidate. Solid that
// none of `spheres` (centre, radius; voxels) explains: 2x2x2 blocks that read >= 0.75 solid more
// than 1 voxel outside every sphere, grouped into 26-connected components; a component of at least
// a radius-3 ball's volume, off the volume's faces and no larger than 1.5x the largest sphere gives
// a start at its centroid with the radius of a ball of its volume + 1. Blocks are scanned in slabs
// of 16 block layers (spheres rasterised per slab: ~ nx ny / 4 bytes a slab and thread). Where
// over 2 % of the blocks are such solid the search is given up (*gave_up set, no starts): a powder
// that is not spherical, whose lists would take up to 16 bytes a block.
struct SolidStart {
  Vec3 centre = Vec3::Zero();
  double radius = 0.0;
  std::vector<Vec3> blocks;  // the component's block centres (voxels)
};

template <typename T>
std::vector<SolidStart> UnexplainedSolidStarts(const Volume<T>& v, const GreyLevels& levels,
                                              const std::vector<std::pair<Vec3, double>>& spheres, bool* gave_up);

}  // namespace tomosinter
