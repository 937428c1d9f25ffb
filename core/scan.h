// Scan metadata and a series of scans, as segmentation produces them and tracking consumes them.
#pragma once

#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "core/contacts.h"
#include "core/markers.h"
#include "core/particles.h"
#include "core/volume.h"

namespace tomosinter {

struct ScanInfo {
  std::string name;               // e.g. "scan_0003"
  double time_s = 0.0;            // time since the start of the heating schedule
  double temperature_K = 0.0;     // 0 = unknown
  double voxel_size_m = 0.0;      // 0 = unknown
  Shape3 shape;                   // volume extent in voxels (0 if none)
  Vec3 origin_m = Vec3::Zero();   // world position of voxel (0,0,0)'s centre
  std::string source;             // file the volume was read from (path or file.h5:/dataset)
};

// One scan: metadata, and what segmentation (or a phantom's truth) says about it.
struct Scan {
  ScanInfo info;
  ParticleSet particles;
  ContactSet contacts;
  MarkerSet markers;  // marker holes (truth for phantoms; found by segmentation in measured scans)
  // Per-scan measurements (NaN = not measured).
  double density_voxels = std::numeric_limits<double>::quiet_NaN();    // grey-level unmixing
  double density_particles = std::numeric_limits<double>::quiet_NaN(); // from the sphere set
  double coordination_all = std::numeric_limits<double>::quiet_NaN();
  double coordination_interior = std::numeric_limits<double>::quiet_NaN();
  // The same without the ambiguous pairs (the coordination above counts each with its contact
  // probability, ContactSet::probability): lower bounds.
  double coordination_all_confirmed = std::numeric_limits<double>::quiet_NaN();
  double coordination_interior_confirmed = std::numeric_limits<double>::quiet_NaN();
};

// Scans ordered by time.
struct ScanSeries {
  std::vector<Scan> scans;
  std::size_t size() const { return scans.size(); }
  // Throws InputError unless times strictly increase.
  void Validate(const std::string& what) const;
};

}  // namespace tomosinter
