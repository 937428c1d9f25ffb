// The typed function behind `tomosinter segment` (the CLI only parses into SegmentInputs).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "core/log.h"
#include "core/scan.h"
#include "segmentation/segment.h"

namespace tomosinter::pipeline {

struct SegmentInputs {
  // Volume specs (io/volume_io.h), one per scan, or a single experiment/phantom file whose scans hold
  // volumes (their times and temperatures are then taken from it).
  std::vector<std::string> volumes;
  std::vector<double> times_s;       // one per volume (default: 0, 1, 2, ... s with a warning)
  double voxel_size_m = 0.0;         // where the files carry none
  std::string raw_shape;             // raw volumes: "X,Y,Z"
  std::string raw_dtype;             // raw volumes: uint8|uint16|float32
  std::string scene_path;            // optional TOML with a [segmentation] table
  int threads = 0;
};

struct SegmentedScan {
  Scan scan;
  SegmentationSummary summary;
};

// Segments every scan. `on_scan` (optional) is called after each scan with its volume (for writing
// results and pictures as we go).
std::vector<SegmentedScan> RunSegmentation(
    const SegmentInputs& inputs, const ProgressCallback& progress = {},
    const std::function<void(std::size_t, const SegmentedScan&, const AnyVolume&)>& on_scan = {},
    std::string* options_toml = nullptr);

}  // namespace tomosinter::pipeline
