// ContactSet: pairwise contacts of one scan or frame, struct of arrays, SI units.
// Kinematics (PHYSICS.md): overlap h = R_i + R_j - |x_j - x_i| (> 0 in contact); the neck radius a is
// the radius of the solid disc between the two particles.
#pragma once

#include <cstdint>
#include <vector>

#include "core/types.h"

namespace tomosinter {

class ContactSet {
 public:
  std::int64_t size() const { return static_cast<std::int64_t>(i.size()); }
  bool empty() const { return i.empty(); }
  void clear();
  void reserve(std::int64_t n);
  // Appends a contact between particle ids pi < pj (swapped if needed); returns its index.
  std::int64_t Add(ParticleId pi, ParticleId pj, double overlap_m, double neck_radius_m,
                   std::uint32_t contact_flags = kContactNone);

  std::vector<ParticleId> i, j;       // particle ids (not indices), i < j
  std::vector<double> overlap_m;      // h, > 0 when overlapping, < 0 a gap
  std::vector<double> neck_radius_m;  // a, 0 if no neck measured
  std::vector<std::uint32_t> flags;   // ContactFlag bits
  // Segmentation: 2 ln B of the connected (neck) against the separated (gap) model of the pair's link
  // (segmentation/necks.h; >= 6 is strong evidence for a neck, < 0 favours a gap; NaN where the link
  // was not measured). Empty, or one entry per contact (Add appends NaN when it is not empty).
  std::vector<double> evidence;
  // Segmentation: the weight of each contact in the coordination number (ComputeCoordination). For an
  // ambiguous pair, the probability that its spheres overlap, P(h > 0), from the fitted overlap and
  // its standard error (segmentation/necks.h); 1 for a counted contact. Empty (ambiguous pairs weigh
  // 0), or one entry per contact (Add appends NaN when it is not empty: weight 0 if ambiguous).
  std::vector<double> probability;
};

}  // namespace tomosinter
