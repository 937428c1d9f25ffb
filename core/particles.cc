#include "core/particles.h"

#include <cmath>
#include <unordered_set>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter {

void ParticleSet::reserve(std::int64_t n) {
  id.reserve(n);
  position_m.reserve(n);
  radius_m.reserve(n);
  material.reserve(n);
  world_from_particle.reserve(n);
  flags.reserve(n);
}

void ParticleSet::clear() {
  id.clear();
  position_m.clear();
  radius_m.clear();
  material.clear();
  world_from_particle.clear();
  flags.clear();
  quality.clear();
  lookup_valid_ = false;
}

ParticleIndex ParticleSet::Add(ParticleId pid, const Vec3& position, double radius,
                               std::int32_t mat) {
  id.push_back(pid);
  position_m.push_back(position);
  radius_m.push_back(radius);
  material.push_back(mat);
  world_from_particle.push_back(Quat::Identity());
  flags.push_back(kParticleNone);
  lookup_valid_ = false;
  return size() - 1;
}

ParticleIndex ParticleSet::IndexOf(ParticleId pid) const {
  if (!lookup_valid_ || static_cast<std::int64_t>(lookup_.size()) != size()) {
    lookup_.clear();
    for (std::int64_t k = 0; k < size(); ++k) lookup_[id[k]] = k;
    lookup_valid_ = true;
  }
  auto it = lookup_.find(pid);
  return it == lookup_.end() ? -1 : it->second;
}

void ParticleSet::Validate(const std::string& what) const {
  const std::size_t n = id.size();
  if (position_m.size() != n || radius_m.size() != n || material.size() != n ||
      world_from_particle.size() != n || flags.size() != n ||
      (!quality.empty() && quality.size() != n)) {
    throw InputError(what + ": particle arrays differ in length");
  }
  std::unordered_set<ParticleId> seen;
  for (std::size_t k = 0; k < n; ++k) {
    if (!seen.insert(id[k]).second)
      throw InputError(what + ": particle id " + std::to_string(id[k]) + " appears twice");
    if (!position_m[k].allFinite())
      throw InputError(what + ": particle " + std::to_string(id[k]) + " has a non-finite position");
    if (!(std::isfinite(radius_m[k]) && radius_m[k] > 0.0))
      throw InputError(what + ": particle " + std::to_string(id[k]) + " radius = " +
                       internal::ToString(radius_m[k]) + "; must be finite and > 0");
    if (std::abs(world_from_particle[k].norm() - 1.0) > 1e-6)
      throw InputError(what + ": particle " + std::to_string(id[k]) +
                       " orientation is not a unit quaternion");
  }
}

void ParticleSet::Filter(const std::vector<bool>& keep) {
  std::size_t w = 0;
  const bool has_q = !quality.empty();
  for (std::size_t r = 0; r < id.size(); ++r) {
    if (!keep[r]) continue;
    id[w] = id[r];
    position_m[w] = position_m[r];
    radius_m[w] = radius_m[r];
    material[w] = material[r];
    world_from_particle[w] = world_from_particle[r];
    flags[w] = flags[r];
    if (has_q) quality[w] = quality[r];
    ++w;
  }
  id.resize(w);
  position_m.resize(w);
  radius_m.resize(w);
  material.resize(w);
  world_from_particle.resize(w);
  flags.resize(w);
  if (has_q) quality.resize(w);
  lookup_valid_ = false;
}

double ParticleSet::SolidVolume() const {
  double v = 0.0;
  for (double r : radius_m) v += 4.0 / 3.0 * kPi * r * r * r;
  return v;
}

}  // namespace tomosinter
