// Contacts and necks between fitted spheres (voxel units). Candidate pairs come from the centre
// distance (surface gap below ContactOptions::search_gap_vox). For each pair, the voxels inside a
// cylinder of radius 0.75 min(R) about the link, within +-(3 sigma + 2) of the radical plane, are
// binned by axial position (bins of 1 voxel; each bin at its voxels' mean position, their spread
// added to the axial blur) and radius (rings of 0.5 voxel): each bin's area A(t) is the sum of the
// rings' mean solid fractions times their exact areas, out to the bin's first empty ring. Voxels
// within 2.5 sigma + 0.5 of any other fitted sphere are masked out (a common neighbour reaching into
// the cylinder read as neck material), and so are voxels within 2 sigma + 0.5 of a marker hole (a
// deficit against the two blurred spheres, from 0.5 voxel inside a fitted surface). Near a volume
// face each ring is read from its part inside the volume (a bin's cylinder ends at its first ring
// less than a quarter inside). The model cross-section max(r_f(t), r_i(t), r_j(t))
// (discs of the fitted spheres and of the torus fillet of waist a, NeckFilletProfile), blurred in its
// plane (Rice distribution, cut at the cylinder) and along the link (Gaussian) with the data's edge
// sigma (PSF + partial volume), predicts A(t). Two models are fitted to the bins, weighted by their
// noise variances (EstimateNoise), with the pair's position along the link and its centre distance
// free (the fitted spheres' errors): separated (gap g >= 0) and connected (waist a > 0, or
// overlapping spheres); CompareNeckAndGap. A pair is connected when 2 ln B >= 6 (strong evidence);
// a confirmed neck (kContactNeck) also needs a >= min_neck_radius_vox (0.5) and a link solid fraction above
// solid_fraction_min. Connected pairs below those, pairs whose fitted gap is below
// ambiguous_gap_vox, and pairs where the connected model is favoured without strong evidence are
// kContactAmbiguous; the rest are dropped. Where the link itself leaves the volume the neck is not
// measured: a pair overlapping by >= ambiguous_gap_vox with a solid link is kept as a contact
// without kContactNeck, one with a gap below ambiguous_gap_vox is ambiguous.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/types.h"
#include "core/volume.h"
#include "segmentation/filters.h"
#include "segmentation/neck_model.h"
#include "segmentation/options.h"

namespace tomosinter {

struct SphereVox {
  Vec3 centre_vox = Vec3::Zero();
  double radius_vox = 0.0;
  double centre_sigma_vox = 0.0;  // 1-sigma fit uncertainties (0 = unknown: true spheres, tests)
  double radius_sigma_vox = 0.0;
  // Local grey levels of pore and solid about the sphere (its voxel fit; NaN: the scan's levels).
  double pore_grey = std::numeric_limits<double>::quiet_NaN();
  double solid_grey = std::numeric_limits<double>::quiet_NaN();
};

struct PairContact {
  std::int64_t i = 0, j = 0;      // indices into the sphere list, i < j
  double overlap_vox = 0.0;       // R_i + R_j - |c_j - c_i| (> 0 overlapping)
  double neck_radius_vox = 0.0;   // fitted neck radius (0 when not measured or no neck)
  double link_min_fraction = 0.0; // lowest solid fraction along the link between the surfaces
  bool measured = false;          // false: the discs left the volume
  std::uint32_t flags = 0;        // kContactNeck | kContactAmbiguous
  double gap_fit_vox = 0.0;       // surface gap of the best separated model (>= 0; measured pairs)
  double evidence = 0.0;          // 2 ln Bayes factor, connected against separated (measured pairs)
  // 1 for a counted contact; for an ambiguous pair P(h > 0) = Phi(overlap / sigma_h), sigma_h the
  // fitted overlap's standard error (ContactOptions::gap_sigma_floor_vox at least); the weight of the
  // pair in the coordination number (ComputeCoordination).
  double contact_probability = 1.0;
  // Confirmed necks: the waist of the best fillet (the connected model's) and of the plain lens
  // (LinkModelComparison), and ln of their likelihood ratio, (chi2_lens - chi2_fillet) / (2 scale).
  // neck_radius_vox is the one WeighNeckShapes settles on. lens_radius_vox = 0: the spheres do not
  // overlap (a fillet across a gap).
  double fillet_radius_vox = 0.0;
  double lens_radius_vox = 0.0;
  double fillet_log_lr = 0.0;
  int num_bins = 0;
};

// Noise of the voxel data (solid-fraction units) in the solid and in the pore: robust (MAD) scale of
// voxels 3 sigma + 1 to 3 sigma + 3 inside and outside the fitted surfaces of up to 300 spheres, away
// from neighbours. {0, 0} when there are no such voxels.
struct NoiseLevels {
  double pore = 0.0, solid = 0.0;
};
template <typename T>
NoiseLevels EstimateNoise(const Volume<T>& v, const std::vector<SphereVox>& spheres, const GreyLevels& levels,
                          double sigma_vox);

// Edge blur of the data itself (PSF + partial volume, no interpolation): an erf fitted to the voxel
// values against their distance from the fitted surface, over shells of up to 300 spheres.
template <typename T>
double EstimateDataSigma(const Volume<T>& v, const std::vector<SphereVox>& spheres, const GreyLevels& levels,
                         double fallback);

// `sigma_vox`: the data edge blur (EstimateDataSigma).
// Replaces the spheres' local levels (their voxel fits) by a smooth trend across the scan: a
// quadratic in the position fitted to them (robust: one refit without residuals beyond 3 robust
// sigmas), anchored to the scan's levels (the trend's mean is `levels`). Beam hardening (cupping)
// is such a trend; the per-sphere levels themselves carry the fits' model errors (at PSF 1.5 they
// read necks 0.2 voxel wide). Fewer than 30 spheres with levels: all set to NaN (the scan's levels).
void SmoothLocalLevels(std::vector<SphereVox>* spheres, const GreyLevels& levels, const Shape3& shape);

template <typename T>
std::vector<PairContact> MeasureContacts(const Volume<T>& v, const std::vector<SphereVox>& spheres,
                                         const GreyLevels& levels, double sigma_vox,
                                         const ContactOptions& options, double* fillet_share = nullptr);

// The shape of the scan's necks: a sintered neck has a concave fillet, overlapping spheres that are
// not sintered (or a phantom's plain spheres) a sharp lens whose waist is the intersection circle.
// A small fillet adds little solid, so at low SNR the fillet's waist is weakly determined near the
// lens and its fit alone reads a lens ~0.4-0.8 voxel too wide (the constraint a >= the circle, and
// a flat chi-square). `shape` "fillet": the fillet's waist; "lens": the lens's; "auto": each neck's
// posterior mean under a two-component prior (lens with probability pi, fillet with 1 - pi), the
// fillet's Bayes factor in the BIC form (likelihood ratio / sqrt(bins)), and pi the maximum of the
// scan's marginal likelihood (EM; within [0.001, 0.999]). Returns 1 - pi (the share of fillets; 1 for
// "fillet", 0 for "lens"), NaN without confirmed necks.
double WeighNeckShapes(std::vector<PairContact>* contacts, const std::string& shape);

}  // namespace tomosinter
