#include "segmentation/face_starts.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <unordered_set>

#include "core/units.h"

namespace tomosinter::refine_detail {

std::vector<std::pair<Vec3, double>> FaceStarts(const Candidate& cd, const double extent[3]) {
  Vec3 n = Vec3::Zero();
  double gap = std::numeric_limits<double>::max();
  for (int k = 0; k < 3; ++k) {
    const double lo = cd.centre_vox[k] + 0.5, hi = extent[k] - 0.5 - cd.centre_vox[k];
    if (lo < cd.radius_vox + 1.5) n[k] -= 1.0, gap = std::min(gap, lo);
    if (hi < cd.radius_vox + 1.5) n[k] += 1.0, gap = std::min(gap, hi);
  }
  std::vector<std::pair<Vec3, double>> starts;
  if (n.squaredNorm() == 0) return starts;
  n.normalize();
  const Vec3 far = cd.centre_vox - cd.radius_vox * n;
  const double d = cd.radius_vox + std::max(0.0, gap);
  for (double t : {0.1, 0.25, 0.4}) starts.emplace_back(far + d / (1.0 - t) * n, d / (1.0 - t));
  return starts;
}

template <typename T>
bool VisibleSolidStart(const Sampler<T>& smp, const Volume<T>& v, const Candidate& cd, const std::vector<Neighbour>& nb,
                       Vec3* centre, double* radius, std::vector<Vec3>* component) {
  const std::int64_t nx = v.nx(), ny = v.ny(), nz = v.nz();
  const Vec3 c0 = cd.centre_vox;
  const double reach = 2.0 * cd.radius_vox + 2.0;
  auto index = [&](std::int64_t x, std::int64_t y, std::int64_t z) { return x + nx * (y + ny * z); };
  auto usable = [&](std::int64_t x, std::int64_t y, std::int64_t z) {
    if (x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz) return false;
    const Vec3 q(static_cast<double>(x), static_cast<double>(y), static_cast<double>(z));
    if ((q - c0).norm() > reach || smp.Voxel(x, y, z) < 0.5) return false;
    for (const Neighbour& n : nb)
      if ((q - n.centre).norm() < n.radius) return false;
    return true;
  };
  const std::int64_t sx = std::llround(c0.x()), sy = std::llround(c0.y()), sz = std::llround(c0.z());
  if (!usable(sx, sy, sz)) return false;
  std::unordered_set<std::int64_t> seen{index(sx, sy, sz)};
  std::vector<std::array<std::int64_t, 3>> stack{{sx, sy, sz}};
  Vec3 sum = Vec3::Zero();
  double count = 0.0;
  component->clear();
  while (!stack.empty()) {
    const auto [x, y, z] = stack.back();
    stack.pop_back();
    component->emplace_back(static_cast<double>(x), static_cast<double>(y), static_cast<double>(z));
    sum += component->back();
    count += 1.0;
    const std::int64_t d[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    for (const auto& e : d) {
      const std::int64_t a = x + e[0], b = y + e[1], c = z + e[2];
      if (!usable(a, b, c) || !seen.insert(index(a, b, c)).second) continue;
      stack.push_back({a, b, c});
    }
  }
  if (count < 4.0 / 3.0 * kPi * 27.0) return false;
  const Vec3 centroid = sum / count;
  const double extent[3] = {static_cast<double>(nx), static_cast<double>(ny), static_cast<double>(nz)};
  // Per axis: the slab [lo, hi] of a ball of radius r centred at x (disc areas pi (r^2 - u^2)); its
  // volume share and centroid.
  auto slab = [](double x, double r, double lo, double hi, double* share, double* mean) {
    const double a = std::clamp(lo - x, -r, r), b = std::clamp(hi - x, -r, r);
    const double vol = r * r * (b - a) - (b * b * b - a * a * a) / 3.0;
    const double mom = 0.5 * r * r * (b * b - a * a) - 0.25 * (b * b * b * b - a * a * a * a);
    *share = vol / (4.0 / 3.0 * r * r * r);
    *mean = vol > 0.0 ? x + mom / vol : x;
  };
  auto centre_for = [&](double r, Vec3* c, double* volume) {
    double share = 1.0;
    for (int k = 0; k < 3; ++k) {
      const double lo = -0.5, hi = extent[k] - 0.5;
      double a = lo - 0.95 * r, b = hi + 0.95 * r, sh = 0.0, mean = 0.0;
      for (int it = 0; it < 60; ++it) {  // the visible centroid grows with the centre
        const double m = 0.5 * (a + b);
        slab(m, r, lo, hi, &sh, &mean);
        (mean < centroid[k] ? a : b) = m;
      }
      (*c)[k] = 0.5 * (a + b);
      slab((*c)[k], r, lo, hi, &sh, &mean);
      share *= sh;
    }
    *volume = 4.0 / 3.0 * kPi * r * r * r * share;
  };
  double best = std::numeric_limits<double>::infinity();
  for (double r = std::max(3.0, 0.8 * cd.radius_vox); r <= 2.0 * cd.radius_vox + 1.0; r += 0.1) {
    Vec3 c;
    double vol = 0.0;
    centre_for(r, &c, &vol);
    const double miss = std::abs(vol - count);
    if (miss < best) best = miss, *centre = c, *radius = r;
  }
  return std::isfinite(best);
}

double InsideShare(const Vec3& c, double r, const double extent[3]) {
  auto cap = [r](double h) {  // share of the sphere within h of its far side, h in [0, 2r]
    h = std::clamp(h, 0.0, 2.0 * r);
    return h * h * (3.0 * r - h) / (4.0 * r * r * r);
  };
  double share = 1.0;
  for (int k = 0; k < 3; ++k) share *= cap(r + c[k] + 0.5) + cap(r + extent[k] - 0.5 - c[k]) - 1.0;
  return share;
}

template bool VisibleSolidStart(const Sampler<std::uint8_t>&, const Volume<std::uint8_t>&, const Candidate&,
                                const std::vector<Neighbour>&, Vec3*, double*, std::vector<Vec3>*);
template bool VisibleSolidStart(const Sampler<std::uint16_t>&, const Volume<std::uint16_t>&, const Candidate&,
                                const std::vector<Neighbour>&, Vec3*, double*, std::vector<Vec3>*);
template bool VisibleSolidStart(const Sampler<float>&, const Volume<float>&, const Candidate&,
                                const std::vector<Neighbour>&, Vec3*, double*, std::vector<Vec3>*);

}  // namespace tomosinter::refine_detail
