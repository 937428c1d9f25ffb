#include "core/markers.h"

namespace tomosinter {

void MarkerSet::clear() {
  particle.clear();
  direction_body.clear();
  width_m.clear();
  depth_m.clear();
  shape.clear();
}

std::int64_t MarkerSet::Add(ParticleId pid, const Vec3& dir, double w, double d, MarkerShape s) {
  particle.push_back(pid);
  direction_body.push_back(dir.normalized());
  width_m.push_back(w);
  depth_m.push_back(d);
  shape.push_back(s);
  return size() - 1;
}

}  // namespace tomosinter
