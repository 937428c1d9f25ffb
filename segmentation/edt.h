// Exact squared Euclidean distance transform (Felzenszwalb-Huttenlocher lower envelope of parabolas,
// separable over x, y, z; OpenMP over lines). Distances are in voxels between voxel centres.
#pragma once

#include <array>
#include <cstdint>

#include "core/volume.h"

namespace tomosinter {

// Value written where no background voxel exists anywhere along the transform (all-foreground input
// with no background border).
inline constexpr std::uint32_t kEdtInfinity = 0x3FFFFFFFu;

// Which faces of the volume count as background just outside the volume (order -x, +x, -y, +y, -z,
// +z). A background face adds a virtual background voxel at index -1 (or n) of every line.
using EdtBorder = std::array<bool, 6>;
inline constexpr EdtBorder kEdtBorderNone{false, false, false, false, false, false};
inline constexpr EdtBorder kEdtBorderAll{true, true, true, true, true, true};

// For every voxel, the squared distance to the nearest voxel with mask == 0 (0 on background voxels;
// kEdtInfinity if there is none). `out` is resized to the mask's shape; geometry copied.
void SquaredEdt(const Volume<std::uint8_t>& mask, const EdtBorder& border, Volume<std::uint32_t>& out);

// Reference O(N * B) brute force (B = number of background voxels), for tests only.
Volume<std::uint32_t> SquaredEdtBruteForce(const Volume<std::uint8_t>& mask, const EdtBorder& border);

}  // namespace tomosinter
