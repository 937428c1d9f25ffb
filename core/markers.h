// Marker holes drilled into particles (seed 003: FIB holes 5x5x8 um and 8x8x12 um). A marker is fixed
// in the particle's body frame; its world direction is world_from_particle * direction_body.
#pragma once

#include <cstdint>
#include <vector>

#include "core/types.h"

namespace tomosinter {

enum class MarkerShape : std::int32_t { kBox = 0, kCylinder = 1 };

class MarkerSet {
 public:
  std::int64_t size() const { return static_cast<std::int64_t>(particle.size()); }
  bool empty() const { return particle.empty(); }
  void clear();
  std::int64_t Add(ParticleId pid, const Vec3& direction_body, double width_m, double depth_m,
                   MarkerShape shape = MarkerShape::kBox);

  std::vector<ParticleId> particle;    // owner particle id
  std::vector<Vec3> direction_body;    // unit vector from the particle centre to the hole, body frame
  std::vector<double> width_m;         // hole width (box side or cylinder diameter), m
  std::vector<double> depth_m;         // hole depth measured radially from the surface, m
  std::vector<MarkerShape> shape;
};

}  // namespace tomosinter
