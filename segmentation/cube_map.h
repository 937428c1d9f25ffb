// Cube map of directions: n x n cells on each of the six faces of the cube [-1, 1]^3, a direction's
// cell by central projection. Internal to segmentation (refine_detail): the voxel fit's patch cells
// (voxel_fit.cc) and the hole search's cells (hole_search.cc).
#pragma once

#include <algorithm>
#include <cmath>

#include "core/types.h"

namespace tomosinter::refine_detail {

// Cell of the direction (x, y, z) (need not be unit; 0 for the zero vector); one division.
inline int CubeCell(double x, double y, double z, int n) {
  const double ax = std::abs(x), ay = std::abs(y), az = std::abs(z);
  int face;
  double u, w, m;
  if (ax >= ay && ax >= az) face = x > 0 ? 0 : 1, m = ax, u = y, w = z;
  else if (ay >= az) face = y > 0 ? 2 : 3, m = ay, u = x, w = z;
  else face = z > 0 ? 4 : 5, m = az, u = x, w = y;
  if (m <= 0) return 0;
  const double s = 0.5 * n / m;
  const int iu = std::clamp(static_cast<int>((u + m) * s), 0, n - 1);
  const int iw = std::clamp(static_cast<int>((w + m) * s), 0, n - 1);
  return (face * n + iu) * n + iw;
}

// Unit direction of a cell's centre.
inline Vec3 CubeCellCentre(int cell, int n) {
  const int face = cell / (n * n), iu = (cell / n) % n, iw = cell % n;
  const double u = (iu + 0.5) * 2.0 / n - 1.0, w = (iw + 0.5) * 2.0 / n - 1.0, sg = face % 2 == 0 ? 1.0 : -1.0;
  Vec3 d = face < 2 ? Vec3(sg, u, w) : face < 4 ? Vec3(u, sg, w) : Vec3(u, w, sg);
  return d.normalized();
}

}  // namespace tomosinter::refine_detail
