// Human-readable summary of a file for `tomosinter info FILE`.
#pragma once

#include <string>

#include "io/volume_io.h"

namespace tomosinter {

// For a volume spec: format, files, shape, dtype, voxel size, value range (min/max/mean/stddev, NaN and
// Inf counts; read slab by slab). For an experiment store: schema, metadata, scans with particle,
// contact and marker counts, truth, tracks, simulations, curves, calibration, stage options.
// Multi-line text ending in a newline. Throws FileError / OptionError like ProbeVolume.
std::string DescribeFile(const std::string& path, const ReadOptions& options = {});

}  // namespace tomosinter
