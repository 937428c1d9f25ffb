// ParticleSet: spheres of one scan or one simulation frame, struct of arrays, SI units.
#pragma once

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/types.h"

namespace tomosinter {

// Per-particle quality columns from segmentation (all optional; NaN / 0 when unknown).
struct ParticleQuality {
  double fit_residual_m = 0.0;   // RMS geometric residual of the sphere fit
  double centre_sigma_m = 0.0;   // 1-sigma centre uncertainty from the fit covariance
  double radius_sigma_m = 0.0;   // 1-sigma radius uncertainty from the fit covariance
  std::int32_t num_profiles = 0; // radial profiles used by the fit
};

class ParticleSet {
 public:
  ParticleSet() = default;

  std::int64_t size() const { return static_cast<std::int64_t>(id.size()); }
  bool empty() const { return id.empty(); }
  void reserve(std::int64_t n);
  void clear();

  // Appends a particle with identity orientation, material 0 and no flags; returns its index.
  // `quality` is not touched: it is either empty or kept aligned by the caller (one push_back per Add).
  ParticleIndex Add(ParticleId pid, const Vec3& position_m, double radius_m,
                    std::int32_t material = 0);

  // Index of a particle id, or -1. Rebuilds the lookup lazily after changes.
  ParticleIndex IndexOf(ParticleId pid) const;
  // Throws InputError if arrays differ in length, ids repeat, radii are not finite and > 0,
  // positions are not finite, or orientations are not unit quaternions (tolerance 1e-6).
  void Validate(const std::string& what) const;
  // Keeps only the particles for which keep[k] is true (arrays compacted, order preserved).
  void Filter(const std::vector<bool>& keep);

  // Total solid volume sum 4/3 pi r^3 (no overlap correction), m^3.
  double SolidVolume() const;

  // Arrays, one entry per particle. Positions in metres (world frame), radii in metres.
  std::vector<ParticleId> id;
  std::vector<Vec3> position_m;
  std::vector<double> radius_m;
  std::vector<std::int32_t> material;   // index into the scene's material table
  std::vector<Quat> world_from_particle;  // orientation, body -> world
  std::vector<std::uint32_t> flags;     // ParticleFlag bits
  std::vector<ParticleQuality> quality; // segmentation quality: empty, or one entry per particle

 private:
  mutable std::unordered_map<ParticleId, ParticleIndex> lookup_;
  mutable bool lookup_valid_ = false;
};

}  // namespace tomosinter
