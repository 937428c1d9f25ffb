#include "segmentation/options.h"

#include "core/error.h"

namespace tomosinter {

void CropOptions::Check() const {
  for (int a = 0; a < 3; ++a) {
    CheckOption(lo[a] >= 0, "segmentation.crop.lo", lo[a], ">= 0");
    CheckOption(hi[a] == 0 || hi[a] > lo[a], "segmentation.crop.hi", hi[a], "0 (extent) or > lo");
  }
}

void DenoiseOptions::Check() const {
  CheckOption(method == "none" || method == "median" || method == "gaussian",
              "segmentation.denoise.method", method, "one of none, median, gaussian");
  CheckOption(sigma_vox > 0.0 && sigma_vox <= 10.0, "segmentation.denoise.sigma_vox", sigma_vox,
              "0 < sigma <= 10");
  CheckOption(median_radius_vox >= 1 && median_radius_vox <= 5,
              "segmentation.denoise.median_radius_vox", median_radius_vox, "1..5");
}

void RingOptions::Check() const {
  CheckOption(median_width_vox >= 3 && median_width_vox % 2 == 1, "segmentation.rings.median_width_vox",
              median_width_vox, "odd and >= 3");
  CheckOption(slices_per_group >= 1, "segmentation.rings.slices_per_group", slices_per_group, ">= 1");
}

void GreyLevelOptions::Check() const {
  CheckOption(method == "otsu" || method == "gaussian2" || method == "manual",
              "segmentation.grey.method", method, "one of otsu, gaussian2, manual");
  CheckOption(polarity == "auto" || polarity == "bright" || polarity == "dark", "segmentation.grey.polarity",
              polarity, "one of auto, bright, dark");
  CheckOption(histogram_bins >= 16 && histogram_bins <= 65536, "segmentation.grey.histogram_bins",
              histogram_bins, "16..65536");
  if (method == "manual") {
    CheckOption(solid_grey != pore_grey, "segmentation.grey.solid_grey", solid_grey,
                "differs from pore_grey for method = manual");
    if (polarity != "auto")  // auto with manual levels: the polarity is the sign of solid - pore
      CheckOption((solid_grey > pore_grey) == (polarity == "bright"), "segmentation.grey.solid_grey",
                  solid_grey, "above pore_grey for polarity bright, below for dark");
  }
}

void CandidateOptions::Check() const {
  CheckOption(smoothing_sigma_vox >= 0.0 && smoothing_sigma_vox <= 5.0,
              "segmentation.candidates.smoothing_sigma_vox", smoothing_sigma_vox, "0..5");
  CheckOption(max_hole_voxels >= 0, "segmentation.candidates.max_hole_voxels", max_hole_voxels, ">= 0");
  CheckOption(min_radius_vox > 0.0, "segmentation.candidates.min_radius_vox", min_radius_vox, "> 0");
  CheckOption(max_radius_vox > min_radius_vox && max_radius_vox <= 1000.0,
              "segmentation.candidates.max_radius_vox", max_radius_vox, "min_radius < max <= 1000");
  CheckOption(suppression_fraction >= 0.0 && suppression_fraction < 1.0,
              "segmentation.candidates.suppression_fraction", suppression_fraction, "0 <= f < 1");
  CheckOption(binning >= 1 && binning <= 4, "segmentation.candidates.binning", binning, "1..4");
}

void RefineOptions::Check() const {
  CheckOption(num_directions == 0 || num_directions >= 16, "segmentation.refine.num_directions",
              num_directions, "0 (auto) or >= 16");
  CheckOption(min_directions >= 16, "segmentation.refine.min_directions", min_directions, ">= 16");
  CheckOption(max_directions >= min_directions, "segmentation.refine.max_directions", max_directions,
              ">= min_directions");
  CheckOption(max_start_directions >= min_directions, "segmentation.refine.max_start_directions",
              max_start_directions, ">= min_directions");
  CheckOption(interpolation == "trilinear" || interpolation == "cubic",
              "segmentation.refine.interpolation", interpolation, "trilinear or cubic");
  CheckOption(iterations >= 1 && iterations <= 10, "segmentation.refine.iterations", iterations, "1..10");
  CheckOption(step_vox >= 0.05 && step_vox <= 1.0, "segmentation.refine.step_vox", step_vox, "0.05..1");
  CheckOption(profile_sigma_vox <= 3.0, "segmentation.refine.profile_sigma_vox", profile_sigma_vox,
              "<= 3 (negative = auto)");
  CheckOption(neighbour_margin >= 0.0 && neighbour_margin <= 1.0, "segmentation.refine.neighbour_margin",
              neighbour_margin, "0..1");
  CheckOption(min_edge_strength >= 0.0 && min_edge_strength < 1.0,
              "segmentation.refine.min_edge_strength", min_edge_strength, "0 <= s < 1");
  CheckOption(robust_loss == "tukey" || robust_loss == "huber", "segmentation.refine.robust_loss",
              robust_loss, "tukey or huber");
  CheckOption(robust_k > 0.0, "segmentation.refine.robust_k", robust_k, "> 0");
  CheckOption(psf_sigma_vox < 10.0, "segmentation.refine.psf_sigma_vox", psf_sigma_vox,
              "< 10 (negative = estimate)");
  CheckOption(max_residual_vox > 0.0, "segmentation.refine.max_residual_vox", max_residual_vox, "> 0");
  CheckOption(min_profile_fraction > 0.0 && min_profile_fraction < 1.0,
              "segmentation.refine.min_profile_fraction", min_profile_fraction, "0 < f < 1");
  CheckOption(markers_per_particle >= 0 && markers_per_particle <= 8, "segmentation.refine.markers_per_particle",
              markers_per_particle, "0..8");
  CheckOption(redo_shift_vox > 0.0 && redo_shift_vox <= 1.0, "segmentation.refine.redo_shift_vox", redo_shift_vox,
              "in (0, 1] voxel");
}

void ContactOptions::Check() const {
  CheckOption(search_gap_vox >= 0.5, "segmentation.contacts.search_gap_vox", search_gap_vox, ">= 0.5");
  CheckOption(ambiguous_gap_vox >= 0.0 && ambiguous_gap_vox <= search_gap_vox,
              "segmentation.contacts.ambiguous_gap_vox", ambiguous_gap_vox, "0..search_gap_vox");
  CheckOption(min_neck_radius_vox >= 0.0, "segmentation.contacts.min_neck_radius_vox",
              min_neck_radius_vox, ">= 0");
  CheckOption(gap_sigma_floor_vox <= 1.0, "segmentation.contacts.gap_sigma_floor_vox", gap_sigma_floor_vox,
              "<= 1 (negative = not used)");
  CheckOption(solid_fraction_min > 0.0 && solid_fraction_min < 1.0,
              "segmentation.contacts.solid_fraction_min", solid_fraction_min, "0 < f < 1");
  CheckOption(neck_shape == "auto" || neck_shape == "fillet" || neck_shape == "lens",
              "segmentation.contacts.neck_shape", neck_shape, "one of auto, fillet, lens");
}

void MeasureOptions::Check() const {
  for (int a = 0; a < 3; ++a) {
    CheckOption(roi_lo[a] >= 0, "segmentation.measure.roi_lo", roi_lo[a], ">= 0");
    CheckOption(roi_hi[a] == 0 || roi_hi[a] > roi_lo[a], "segmentation.measure.roi_hi", roi_hi[a],
                "0 (extent) or > roi_lo");
  }
  CheckOption(interior_border_factor >= 0.0, "segmentation.measure.interior_border_factor",
              interior_border_factor, ">= 0");
  CheckOption(particle_density_spacing_vox > 0.0 && particle_density_spacing_vox <= 2.0,
              "segmentation.measure.particle_density_spacing_vox", particle_density_spacing_vox, "0..2");
}

void SlabOptions::Check() const {
  CheckOption(slab_slices >= 0, "segmentation.slabs.slab_slices", slab_slices, ">= 0 (0 = auto)");
  CheckOption(memory_budget_bytes >= (16LL << 20), "segmentation.slabs.memory_budget_bytes",
              memory_budget_bytes, ">= 16 MiB");
}

void SegmentationOptions::Check() const {
  crop.Check();
  denoise.Check();
  rings.Check();
  grey.Check();
  candidates.Check();
  refine.Check();
  contacts.Check();
  measure.Check();
  slabs.Check();
  CheckOption(threads >= 0, "segmentation.threads", threads, ">= 0");
}

}  // namespace tomosinter
