// Options of the segmentation stage (`tomosinter segment`, scene section [segmentation]).
// One nested struct per step; each field maps 1:1 to a TOML key `segmentation.<step>.<field>`.
// Every length is in voxels of the input volume (suffix _vox); grey values are in the input's units.
// Each struct's Check() throws OptionError naming the value and the violated constraint.
#pragma once

#include <array>
#include <cstdint>
#include <string>

namespace tomosinter {

// Step 1a: region of interest. The box is [lo, hi) in voxel indices; hi = 0 in an axis means "to the
// end". Results are reported in the world frame of the uncropped volume.
struct CropOptions {
  bool enabled = false;                      // crop before anything else
  std::array<std::int64_t, 3> lo{0, 0, 0};   // first voxel kept (x, y, z)
  std::array<std::int64_t, 3> hi{0, 0, 0};   // one past the last voxel kept; 0 = extent
  void Check() const;
};

// Step 1b: denoising of the whole volume (ITK). Costs a float copy of the (cropped) volume.
struct DenoiseOptions {
  std::string method = "none";   // none | median | gaussian
  double sigma_vox = 1.0;        // Gaussian sigma (method = gaussian), > 0
  int median_radius_vox = 1;     // median neighbourhood radius (method = median), 1..5
  void Check() const;
};

// Step 1c: ring-artefact suppression: subtracts, in groups of slices, the ring profile (mean grey vs
// radius about the rotation axis minus its running median over radius).
struct RingOptions {
  bool enabled = false;          // suppress rings (costs a float copy of the volume)
  double centre_x_vox = -1.0;    // rotation axis position in x; < 0 = volume centre
  double centre_y_vox = -1.0;    // rotation axis position in y; < 0 = volume centre
  int median_width_vox = 9;      // running-median window over radius (odd, >= 3)
  int slices_per_group = 32;     // slices averaged for one ring profile, >= 1
  void Check() const;
};

// Step 1d: two-phase grey levels (pore and solid) and polarity.
struct GreyLevelOptions {
  std::string method = "gaussian2";  // otsu | gaussian2 (two-Gaussian fit) | manual
  double pore_grey = 0.0;            // manual: grey level of the pore phase
  double solid_grey = 0.0;           // manual: grey level of the solid phase (!= pore_grey)
  std::string polarity = "bright";   // bright (solid brighter than pores: absorption contrast) |
                                     // dark (pores brighter) | auto (EstimatePolarity: phase
                                     // coverage by distance-maximum balls; opt-in, see below)
  int histogram_bins = 512;          // bins of the grey-level histogram, 16..65536
  bool refine_from_spheres = true;   // re-estimate the pure-phase levels from voxels deep inside
                                     // fitted spheres and far outside all of them
  bool replace_non_finite = false;   // replace NaN/Inf voxels by the pore level (else: InputError)
  void Check() const;
};

// Step 2: candidate centres (maxima of the Euclidean distance transform of the solid phase).
struct CandidateOptions {
  double smoothing_sigma_vox = 1.0;   // Gaussian smoothing before thresholding (0 = none)
  std::int64_t max_hole_voxels = 2000;  // closed pores (6-connected) smaller than this are filled
  double min_radius_vox = 2.5;        // maxima whose radius (distance + 0.5) is smaller are dropped
  double max_radius_vox = 48.0;       // largest expected radius (sets the slab halo), > min_radius
  double suppression_fraction = 0.25;  // drop a maximum j if |c_i - c_j| < r_i + f r_j for a larger i
                                       // (0.5 lost necked R = 8 spheres at SNR 5: docs/segmentation.md)
  int binning = 2;                    // candidates on b x b x b block means (1 = full resolution, 1..4):
                                      // b^3 less work and memory; the refinement is at full resolution
  void Check() const;
};

// Step 3: sub-voxel refinement from radial profiles and a robust sphere fit.
struct RefineOptions {
  int num_directions = 0;           // profiles per sphere; 0 = auto (~ surface area / 2 voxel^2)
  int min_directions = 96;          // auto: lower bound, >= 16
  int max_directions = 1000;        // auto: upper bound, >= min_directions
  int max_start_directions = 300;   // auto with voxel_fit: upper bound, >= min_directions (the
                                    // profiles then only start the voxel fit, which measures the
                                    // sphere from its shell's voxels; docs/segmentation.md)
  std::string interpolation = "trilinear";  // trilinear | cubic (Catmull-Rom)
  int iterations = 2;               // re-centred profile passes, 1..10 (+1 pass to estimate blur)
  double step_vox = 0.25;           // sample spacing along a profile, 0.05..1
  double profile_sigma_vox = -1.0;  // 1-D smoothing of the profile derivative; < 0 = auto
                                    // max(1, 1.2 edge sigma); 0 = none
  double neighbour_margin = 0.1;    // exclude profiles aimed at a neighbour within (Ri+Rj)(1+m)
  double min_edge_strength = 0.35;  // weakest accepted derivative peak / expected peak, 0..1
  std::string robust_loss = "tukey";  // tukey | huber
  double robust_k = 3.0;            // loss scale in robust sigmas (MAD), > 0
  double psf_sigma_vox = -1.0;      // blur of the edge (PSF + partial volume); < 0 = estimate
  bool correct_curvature_bias = true;  // add sigma^2 / R to the maximum-gradient radius
  bool voxel_fit = true;            // finish with a fit of the blurred-ball model to the shell voxels
  bool model_neighbours = true;     // voxel fit: model the neighbours' blurred balls instead of masking
                                    // R_k + 3 sigma + 1 about them, mask necks and marker holes from the
                                    // residuals, keep spheres short of profiles for it (dense packings;
                                    // false: the masking fit, which loses spheres there at blur >= 1)
  int markers_per_particle = 2;     // marker holes drilled per particle (0 = none): with modelled
                                    // neighbours, up to this many residual deficits per sphere below
                                    // -2.5 robust sigmas are masked as holes too (docs/segmentation.md)
  bool model_markers = false;       // experimental: those deficits are modelled as blurred box holes
                                    // fitted with the sphere (direction, width, depth) instead of
                                    // masked; about even with masking (docs/segmentation.md)
  double redo_shift_vox = 0.03;     // voxel fit rounds: refit a sphere where a neighbour's surface facing
                                    // it moved by more; 0.1 (before 2026-12: three rounds at 0.1) is ~7 %
                                    // faster at 1024^3 with centres up to ~10 % worse (docs/segmentation.md)
  double max_residual_vox = 0.75;   // RMS fit residual above which a sphere is flagged poor fit
  double min_profile_fraction = 0.2;  // fewer inlier profiles (fraction) = poor fit; < 0.5x = rejected
  void Check() const;
};

// Step 4: contacts and necks.
struct ContactOptions {
  double search_gap_vox = 2.0;       // pairs with a surface gap below this are examined, >= 0.5
  double ambiguous_gap_vox = 0.5;    // no neck and gap below this: flagged kContactAmbiguous
  double min_neck_radius_vox = 0.5;  // a connected pair whose measured waist is below this is not a
                                     // confirmed neck (ambiguous). Not the 1.5 voxels from which issue 4
                                     // judges recall: small waists read +-0.5 voxel, and a cut there lost
                                     // a third to half of the necks of 1.5-2 voxels (docs/segmentation.md)
  double solid_fraction_min = 0.5;   // solid fraction along the link that confirms a bridge, 0..1
  double gap_sigma_floor_vox = 0.05;  // the fitted spheres' surface gap enters the neck/gap comparison
                                      // with its fit error, floored at this (model errors near necks);
                                      // < 0: not used (centre distance free within +-1 voxel), <= 1
  std::string neck_shape = "fillet";  // fillet, lens or auto: the necks' waist (WeighNeckShapes, necks.h).
                                      // fillet: sintered necks (the physical shape); lens: overlapping
                                      // spheres without a fillet (plain-sphere phantoms, unsintered
                                      // overlaps); auto: chosen per neck from the scan's evidence, which
                                      // reads early Coble necks (a <~ 3.5 voxels) as lenses
                                      // (docs/segmentation.md "Neck shape: fillet or lens")
  void Check() const;
};

// Step 5: per-scan measurements.
struct MeasureOptions {
  std::array<std::int64_t, 3> roi_lo{0, 0, 0};  // density region [lo, hi) in (cropped) voxels
  std::array<std::int64_t, 3> roi_hi{0, 0, 0};  // 0 = extent
  double interior_border_factor = 2.0;  // Z interior: centre >= factor * mean radius inside the hull
  double particle_density_spacing_vox = 0.5;  // sampling spacing for the density from particles
                                              // (coarsened to keep <= 2e6 samples)
  void Check() const;
};

// Step 6: big volumes. Candidate detection works in slabs of z with halos.
struct SlabOptions {
  std::int64_t slab_slices = 0;       // slices per slab (0 = auto: 9 bytes/voxel of slab + halos
                                      // within min(budget, 2 x input bytes, >= 64 MiB))
  std::int64_t memory_budget_bytes = 2LL << 30;  // auto: largest working memory of one slab
  void Check() const;
};

struct SegmentationOptions {
  CropOptions crop;
  DenoiseOptions denoise;
  RingOptions rings;
  GreyLevelOptions grey;
  CandidateOptions candidates;
  RefineOptions refine;
  ContactOptions contacts;
  MeasureOptions measure;
  SlabOptions slabs;
  int threads = 0;  // OpenMP threads; 0 = runtime default
  void Check() const;  // checks every step
};

}  // namespace tomosinter
