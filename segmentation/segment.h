// SegmentScan: every sphere (centre, radius, sub-voxel, with quality), every contact (overlap, neck
// radius), the relative density (grey-level unmixing and from the spheres) and the coordination number
// of one tomography scan. Steps and options: segmentation/options.h; method: docs/segmentation.md.
//
// Output frame: particles and contacts in metres in the world frame of the input volume (voxel centre
// (i,j,k) at origin_m + voxel_size_m (i,j,k)); cropping does not change the frame.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/log.h"
#include "core/scan.h"
#include "core/volume.h"
#include "segmentation/filters.h"
#include "segmentation/options.h"

namespace tomosinter {

struct SegmentationSummary {
  std::string termination = "completed";  // completed | stopped (progress callback returned false)
  std::map<std::string, double> timings_s;  // per step: preprocess, grey, candidates, refine, ...
  std::map<std::string, double> cpu_s;      // CPU seconds of the process (all threads) per step
  std::int64_t num_voxels = 0;
  std::int64_t num_local_maxima = 0;   // distance-transform maxima before suppression
  std::int64_t num_candidates = 0;     // after suppression
  std::int64_t num_particles = 0;
  std::int64_t num_rejected = 0;       // candidates without an acceptable sphere fit
  std::int64_t num_from_solid = 0;     // spheres found in solid no candidate's sphere explains
  std::int64_t num_outliers_refitted = 0;  // fits over twice the median uncertainty replaced from another start
  std::int64_t num_poor_fit = 0;
  std::int64_t num_touching_border = 0;
  std::int64_t num_contacts = 0;       // confirmed necks
  std::int64_t num_ambiguous = 0;      // kContactAmbiguous pairs
  double neck_fillet_share = std::numeric_limits<double>::quiet_NaN();  // WeighNeckShapes (necks.h)
  std::int64_t num_markers = 0;        // marker holes found (refine.markers_per_particle > 0)
  std::string polarity;                // bright | dark: the polarity used
  std::string polarity_source;         // given | manual levels | auto (EstimatePolarity)
  double polarity_coverage_bright = 0.0;  // auto: EstimatePolarity's phase coverages
  double polarity_coverage_dark = 0.0;
  GreyLevels grey_histogram;           // levels from the histogram (or manual)
  GreyLevels grey;                     // levels used for density and necks (refined if enabled)
  Histogram histogram;                 // of the (pre-processed) volume
  double edge_sigma_vox = 0.0;         // edge blur used for the curvature-bias correction
  bool edge_sigma_estimated = false;
  double data_sigma_vox = 0.0;         // blur of the voxel data (PSF + partial volume), for the necks
  std::int64_t slabs = 0, slab_slices = 0, halo_slices = 0;
  std::int64_t peak_working_bytes = 0; // largest working buffer (slab or pre-processed copy)
  std::vector<std::string> warnings;
  // Multi-line human-readable report (Ceres BriefReport style).
  std::string BriefReport() const;
};

struct SegmentationResult {
  Scan scan;                    // info, particles (+quality), contacts, density, coordination
  SegmentationSummary summary;
};

// Segments one scan. Throws OptionError for bad options, InputError for an empty volume, a volume
// with NaN/Inf (unless grey.replace_non_finite), a crop or ROI outside the volume, or a volume
// without two-phase contrast when the levels are automatic. A scan without spheres is not an error:
// the result has no particles and a warning.
SegmentationResult SegmentScan(const AnyVolume& volume, const SegmentationOptions& options,
                               const ProgressCallback& progress = {});
SegmentationResult SegmentScan(const VolumeF32& volume, const SegmentationOptions& options,
                               const ProgressCallback& progress = {});

}  // namespace tomosinter
