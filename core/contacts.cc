#include "core/contacts.h"

#include <limits>
#include <utility>

namespace tomosinter {

void ContactSet::clear() {
  i.clear();
  j.clear();
  overlap_m.clear();
  neck_radius_m.clear();
  flags.clear();
  evidence.clear();
  probability.clear();
}

void ContactSet::reserve(std::int64_t n) {
  i.reserve(n);
  j.reserve(n);
  overlap_m.reserve(n);
  neck_radius_m.reserve(n);
  flags.reserve(n);
}

std::int64_t ContactSet::Add(ParticleId pi, ParticleId pj, double overlap, double neck,
                             std::uint32_t f) {
  if (pj < pi) std::swap(pi, pj);
  i.push_back(pi);
  j.push_back(pj);
  overlap_m.push_back(overlap);
  neck_radius_m.push_back(neck);
  flags.push_back(f);
  if (!evidence.empty()) evidence.push_back(std::numeric_limits<double>::quiet_NaN());
  if (!probability.empty()) probability.push_back(std::numeric_limits<double>::quiet_NaN());
  return size() - 1;
}

}  // namespace tomosinter
