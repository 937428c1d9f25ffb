// The typed function behind `tomosinter phantom`.
#pragma once

#include <string>

#include "core/log.h"

namespace tomosinter::pipeline {

struct PhantomRunOptions {
  std::string scene_path;   // TOML with a [phantom] table (pipeline/scene_options.h)
  std::string output_path;  // series file: /scans (volumes), /truth (particles, necks, markers, motion)
  std::string tiff_dir;     // optional: one multi-page TIFF per scan
  std::string csv_dir;      // optional: truth tables per scan
  int threads = 0;
};

// Generates, renders and writes the series; returns a short report. Throws OptionError / InputError.
std::string RunPhantom(const PhantomRunOptions& options, const ProgressCallback& progress = {});

}  // namespace tomosinter::pipeline
