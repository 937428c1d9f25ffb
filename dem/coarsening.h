// Coarsening (seed 000, PHYSICS.md "Other contacts and materials"): per particle-particle contact,
// the larger particle gains the increment of the lens (indentation) volume since the last update from
// the smaller one; radii follow; particles under `min_radius_m` are removed and their volume handed to
// their largest neighbour (a particle without neighbours is kept). Total solid volume sum 4/3 pi r^3
// is conserved to round-off. Non-sintering particles (inclusions) take no part.
#pragma once

#include <cstdint>
#include <vector>

#include "core/material.h"
#include "dem/state.h"

namespace tomosinter::dem {

// Returns the number of particles removed. Contacts' lens_volume_m3 are updated.
std::int64_t Coarsen(DemState* s, const std::vector<Material>& materials, double min_radius_m);

}  // namespace tomosinter::dem
