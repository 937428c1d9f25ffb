#include "segmentation/hole_search.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "segmentation/cube_map.h"
#include "segmentation/hole_model.h"
#include "segmentation/robust_stats.h"

namespace tomosinter::refine_detail {
namespace {

// Phi from the tabulated CDF (error < 4e-6, far below what a template needs; erfc per node was the
// search's largest cost).
double Phi(double z) {
  double cdf, pdf;
  Gauss().At(z, &cdf, &pdf);
  return cdf;
}

// The lateral template l(rho): the box cross-section 2a x 2a blurred by sigma, at distance rho from
// its axis, averaged over the box's roll; tabulated over rho^2 (kLateralNodes steps to rho_max^2).
constexpr int kLateralNodes = 64;
std::vector<double> LateralProfile(double a, double sigma, double rho_max) {
  std::vector<double> l(kLateralNodes + 2);
  constexpr int kRoll = 6;
  for (int k = 0; k < kLateralNodes + 2; ++k) {
    const double rho = rho_max * std::sqrt(static_cast<double>(k) / kLateralNodes);
    double s = 0.0;
    for (int t = 0; t < kRoll; ++t) {
      const double th = (t + 0.5) * (0.5 * 3.14159265358979323846 / kRoll);  // a quarter turn: the box's symmetry
      const double x = rho * std::cos(th), y = rho * std::sin(th);
      s += (Phi((x + a) / sigma) - Phi((x - a) / sigma)) * (Phi((y + a) / sigma) - Phi((y - a) / sigma));
    }
    l[k] = s / kRoll;
  }
  return l;
}

}  // namespace

std::vector<HoleCandidate> SearchHoles(const std::vector<HoleSearchVoxel>& vox, double radius, double sigma,
                                       double noise, int max_count, double stop_z) {
  std::vector<HoleCandidate> out;
  if (max_count <= 0 || vox.empty() || !(radius > 1.0) || !(sigma > 0.0) || !(noise > 0.0))
    return out;
  // Templates: the hole model's start box and twice it, within its bounds (hole_model.h).
  const double a_max = MaxHoleHalfWidth(radius), l_max = MaxHoleDepth(radius);
  struct Template {
    double a, depth;
  };
  std::vector<Template> templates = {{std::min(kHoleStartHalfWidth, a_max), std::min(kHoleStartDepth, l_max)}};
  if (std::min(2.0 * kHoleStartHalfWidth, a_max) > templates[0].a + 0.25)
    templates.push_back({std::min(2.0 * kHoleStartHalfWidth, a_max), std::min(2.0 * kHoleStartDepth, l_max)});

  // Cells of ~1.5 voxels on the sphere.
  constexpr double kCell = 1.5;
  const int m = std::max(2, static_cast<int>(std::ceil(3.14159265358979323846 * radius / (2.0 * kCell))));
  const int cells = 6 * m * m;
  const std::size_t nt = templates.size();
  std::vector<double> s_sum(cells * nt, 0.0), e_sum(cells * nt, 0.0), x_sum(cells, 0.0);  // x: sum h_0 h_1
  // Depth templates h(u) over t = u - R, tabulated (step 1/16 voxel, linear interpolation).
  // Outside 2 sigma above the surface a template is below Phi(-2) of its peak: those voxels are skipped.
  const double t_lo = -templates.back().depth - 3.0 * sigma, t_hi = 2.0 * sigma, t_step = 1.0 / 16.0;
  const int t_nodes = static_cast<int>((t_hi - t_lo) / t_step) + 2;
  std::vector<double> depth_table(t_nodes * nt);
  for (int k = 0; k < t_nodes; ++k)
    for (std::size_t t = 0; t < nt; ++t) {
      const double tt = t_lo + k * t_step;
      depth_table[k * nt + t] = Phi((tt + templates[t].depth) / sigma) - Phi(tt / sigma);
    }
  for (const HoleSearchVoxel& q : vox) {
    const double u = std::sqrt(double(q.x) * q.x + double(q.y) * q.y + double(q.z) * q.z);
    if (!(u > 0.0)) continue;
    const double x = (u - radius - t_lo) / t_step;
    if (!(x >= 0.0) || x >= t_nodes - 1) continue;  // beyond every template's reach
    const auto k = static_cast<int>(x);
    const double w = x - k;
    const int c = CubeCell(q.x, q.y, q.z, m);
    double h01 = 1.0;
    for (std::size_t t = 0; t < nt; ++t) {
      const double h = depth_table[k * nt + t] + w * (depth_table[(k + 1) * nt + t] - depth_table[k * nt + t]);
      s_sum[c * nt + t] += h * q.res;
      e_sum[c * nt + t] += h * h;
      h01 *= h;
    }
    if (nt == 2) x_sum[c] += h01;
  }
  std::vector<int> used;
  std::vector<Vec3> dir(cells, Vec3::Zero());
  for (int c = 0; c < cells; ++c)
    if (e_sum[c * nt] > 0.0) {
      used.push_back(c);
      dir[c] = CubeCellCentre(c, m);
    }
  if (used.size() < 16) return out;

  // Neighbour lookup: a dense grid over [-1, 1]^3 of the cells' directions, spacing half the chord
  // of the largest template's reach (a + 3 sigma on the surface), searched +-2 boxes.
  double reach_vox = 0.0;
  for (const Template& t : templates) reach_vox = std::max(reach_vox, t.a + 3.0 * sigma);
  // One table over rho^2 in [0, reach^2] per template (l ~ 0 beyond a + 3 sigma).
  std::vector<std::vector<double>> lateral;
  for (const Template& t : templates) lateral.push_back(LateralProfile(t.a, sigma, reach_vox));
  const double rho2_scale = kLateralNodes / (reach_vox * reach_vox);
  const double h = std::min(2.0, 0.5 * reach_vox / radius);
  const int g = static_cast<int>(std::ceil(2.0 / h)) + 1;
  auto grid_index = [&](const Vec3& d, int axis) { return std::clamp(static_cast<int>((d(axis) + 1.0) / h), 0, g - 1); };
  std::vector<int> start(static_cast<std::size_t>(g) * g * g + 1, 0), order(used.size());
  auto key = [&](const Vec3& d) { return (grid_index(d, 0) * g + grid_index(d, 1)) * g + grid_index(d, 2); };
  for (int c : used) ++start[key(dir[c]) + 1];
  for (std::size_t k = 1; k < start.size(); ++k) start[k] += start[k - 1];
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (int c : used) order[fill[key(dir[c])]++] = c;
  }

  // Each cell's own score (template 0, the cell alone) and the robust scale of those, floored at 1
  // (white noise): noise correlated between voxels widens it, and the scores below are divided by
  // it. (The holes' own cells, a few percent of the sphere, hardly move a median.)
  std::vector<double> cell_z(cells, 0.0), abs_z;
  abs_z.reserve(used.size());
  for (int c : used) {
    cell_z[c] = s_sum[c * nt] / (noise * std::sqrt(e_sum[c * nt]));
    abs_z.push_back(std::abs(cell_z[c]));
  }
  const double scale = std::max(1.0, 1.4826 * Median(abs_z));
  // Matched-filter scores, per template, the better (more negative) one kept, at the directions that
  // can hold a hole: the cells whose own score is beyond -1.5 (a 2.5 x 3.5 voxel hole's strongest
  // cell reads -3.4..-4.8 at blur 1.5, SNR 5, where its matched score is -6..-7.5).
  std::vector<double> score(cells, 0.0), amplitude(cells, 0.0);
  std::vector<int> best_t(cells, 0);
  const double chord2_max = std::pow(reach_vox / radius, 2);
  const double node_per_chord2 = rho2_scale * radius * radius;
  std::vector<int> eval;
  for (int c : used)
    if (cell_z[c] < -1.5 * scale) eval.push_back(c);
  // fn(c2, w) for every used cell c2 within the templates' reach of d, w[t] = l_t(rho).
  auto for_neighbours = [&](const Vec3& d, auto&& fn) {
    const int i0 = grid_index(d, 0), j0 = grid_index(d, 1), k0 = grid_index(d, 2);
    std::array<double, 2> w{0.0, 0.0};
    for (int i = std::max(0, i0 - 2); i <= std::min(g - 1, i0 + 2); ++i)
      for (int j = std::max(0, j0 - 2); j <= std::min(g - 1, j0 + 2); ++j)
        for (int k = std::max(0, k0 - 2); k <= std::min(g - 1, k0 + 2); ++k) {
          const int b = (i * g + j) * g + k;
          for (int o = start[b]; o < start[b + 1]; ++o) {
            const int c2 = order[o];
            const double chord2 = (dir[c2] - d).squaredNorm();
            if (chord2 >= chord2_max) continue;
            const double x = chord2 * node_per_chord2;
            const auto n0 = static_cast<std::size_t>(x);
            const double f = x - n0;
            for (std::size_t t = 0; t < nt; ++t) w[t] = lateral[t][n0] + f * (lateral[t][n0 + 1] - lateral[t][n0]);
            fn(c2, w);
          }
        }
  };
  auto evaluate = [&](int c) {
    std::array<double, 2> num{0.0, 0.0}, den{0.0, 0.0};
    for_neighbours(dir[c], [&](int c2, const std::array<double, 2>& w) {
      for (std::size_t t = 0; t < nt; ++t) {
        num[t] += w[t] * s_sum[c2 * nt + t];
        den[t] += w[t] * w[t] * e_sum[c2 * nt + t];
      }
    });
    // sum m r / (s |m|): a deficit (r < 0 where m > 0) scores negative.
    score[c] = 0.0;
    for (std::size_t t = 0; t < nt; ++t) {
      if (!(den[t] > 0.0)) continue;
      const double z = num[t] / (noise * std::sqrt(den[t]));
      if (t == 0 || z < score[c]) score[c] = z, best_t[c] = static_cast<int>(t), amplitude[c] = num[t] / den[t];
    }
  };
  for (int c : eval) evaluate(c);
  // Greedy matching pursuit: the most negative score is a hole; its fitted template (least-squares
  // amplitude) is subtracted from the cells' sums and the scores about it are re-evaluated before
  // the next is taken. Two holes a few voxels apart (their blurred footprints overlapping) are
  // then found as two, not suppressed as one; a hole is never taken within a + a' of another (the
  // boxes cannot overlap).
  while (static_cast<int>(out.size()) < max_count) {
    int c_best = -1;
    for (int c : eval) {
      if (!(score[c] < 0.0) || (c_best >= 0 && score[c] >= score[c_best])) continue;
      const Template& t = templates[best_t[c]];
      bool apart = true;
      for (const HoleCandidate& o : out) {
        const double sep = (t.a + o.a) / radius;
        if ((o.dir - dir[c]).squaredNorm() < sep * sep) {
          apart = false;
          break;
        }
      }
      if (apart) c_best = c;
    }
    if (c_best < 0 || score[c_best] > stop_z * scale) break;
    const int tb = best_t[c_best];
    // The hole's direction: the centroid of the score's peak (the cells within a + sigma of the best
    // whose score is below half of it, weighed by how far), finer than the cells' spacing.
    Vec3 peak = Vec3::Zero();
    const double half = 0.5 * score[c_best], near2 = std::pow((templates[tb].a + sigma) / radius, 2);
    for (int c : eval)
      if (score[c] < half && (dir[c] - dir[c_best]).squaredNorm() < near2) peak += (half - score[c]) * dir[c];
    const Vec3 hole_dir = peak.squaredNorm() > 0.0 ? peak.normalized() : dir[c_best];
    out.push_back({hole_dir, score[c_best], templates[tb].a, templates[tb].depth});
    const double alpha = amplitude[c_best];
    for_neighbours(dir[c_best], [&](int c2, const std::array<double, 2>& w) {
      for (std::size_t t = 0; t < nt; ++t)
        s_sum[c2 * nt + t] -= alpha * w[tb] * (static_cast<int>(t) == tb ? e_sum[c2 * nt + t] : x_sum[c2]);
    });
    const double again2 = 4.0 * chord2_max;
    for (int c : eval)
      if ((dir[c] - dir[c_best]).squaredNorm() < again2) evaluate(c);
  }
  for (HoleCandidate& o : out) o.z /= scale;
  return out;
}

}  // namespace tomosinter::refine_detail
