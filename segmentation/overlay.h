// Pictures of a segmentation: a slice with each sphere's cross-section outline, contact marks and
// particle ids, and the grey-level histogram with the chosen levels. PNG files (OpenCV, private).
#pragma once

#include <string>

#include "core/scan.h"
#include "core/volume.h"
#include "segmentation/filters.h"

namespace tomosinter {

struct OverlayOptions {
  int axis = 2;               // slice normal: 0 = x, 1 = y, 2 = z
  std::int64_t slice = -1;    // slice index along `axis`; < 0 = middle
  double grey_lo = 0.0;       // grey value drawn black (grey_lo == grey_hi: volume min/max)
  double grey_hi = 0.0;       // grey value drawn white
  bool draw_ids = true;       // particle ids at the centres of cut spheres
  bool draw_contacts = true;  // contact points near the slice (green neck, yellow ambiguous)
  int scale = 1;              // integer magnification, 1..8
  void Check() const;
};

// Writes `path` (PNG). Particles and contacts are in metres in the volume's world frame. Throws
// FileError if the file cannot be written, OptionError for a slice outside the volume.
void WriteOverlayPng(const AnyVolume& volume, const Scan& scan, const OverlayOptions& options,
                     const std::string& path);

// Histogram plot (log counts) with vertical lines at pore (blue), solid (red) and threshold (green).
void WriteHistogramPng(const Histogram& histogram, const GreyLevels& levels, const std::string& path,
                       int width = 800, int height = 400);

}  // namespace tomosinter
