// CSV tables of the CLI contract (DESIGN.md "Contracts"): a header row, SI units (metres, seconds),
// column names documented in docs/cli.md. Writers go to a temporary file renamed into place, so an
// interrupted run never leaves a half-written table over a good one.
#pragma once

#include <string>
#include <vector>

#include "core/contacts.h"
#include "core/curve.h"
#include "core/heating.h"
#include "core/markers.h"
#include "core/particles.h"

namespace tomosinter::pipeline {

// A parsed CSV: header names and rows of numbers. Throws FileError naming the file, line and column
// for a missing file, an empty file, a row with the wrong number of fields or a non-numeric field.
struct CsvTable {
  std::string path;
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  // Index of a column, or throws FileError listing the required and the found columns.
  std::size_t Column(const std::string& name) const;
  bool HasColumn(const std::string& name) const;
};
CsvTable ReadCsv(const std::string& path);

// Particles from `id,x,y,z,r` (metres; extra columns ignored). Validated (positive radii, unique ids).
ParticleSet ReadParticlesCsv(const std::string& path);
// Contacts from `i,j[,overlap][,neck_radius]` (metres).
ContactSet ReadContactsCsv(const std::string& path);
// Heating schedule from `time,temperature` (s, K).
HeatingSchedule ReadScheduleCsv(const std::string& path);

// Writes `text` to `path` atomically (temporary file in the same folder, then rename). Creates the
// parent folder. Throws FileError on failure, leaving any existing file untouched.
void WriteFileAtomic(const std::string& path, const std::string& text);

// Creates the folder that will hold `path` (FileError naming it if that fails).
void EnsureParentFolder(const std::string& path);

// Formatting helpers: numbers as "%.10g".
std::string FormatNumber(double v);
// With a voxel size, also `x_vox,y_vox,z_vox,r_vox`: the centre in voxel indices of the scan's
// volume ((x - origin) / voxel size, `origin_m` the world position of voxel (0,0,0)'s centre, as in
// core/volume.h), which is where a slice viewer shows the sphere, and the radius in voxels.
std::string ParticlesCsv(const ParticleSet& p, double voxel_size_m = 0.0, const Vec3& origin_m = Vec3::Zero());
std::string ContactsCsv(const ContactSet& c);
// `particle,dx,dy,dz,width,depth,shape`: one row per marker hole, direction in the particle's body
// frame (for a segmented scan its world frame), width and depth in metres, shape 0 box, 1 cylinder.
std::string MarkersCsv(const MarkerSet& m);
std::string CurveCsv(const Curve& c);

}  // namespace tomosinter::pipeline
