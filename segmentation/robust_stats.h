// Robust statistics shared by the segmentation's fits (internal to segmentation).
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace tomosinter {

// Median (the upper one for an even count; 0 when empty). Takes a copy: the caller's order is kept.
inline double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace tomosinter
