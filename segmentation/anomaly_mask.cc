#include "segmentation/anomaly_mask.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "segmentation/cube_map.h"
#include "segmentation/hole_search.h"
#include "segmentation/robust_stats.h"

namespace tomosinter::refine_detail {

// See anomaly_mask.h.
std::vector<char> MaskAnomalies(const std::vector<ShellVoxel>& vox, const std::vector<std::int16_t>& zone_of,
                                const std::vector<float>& zone_s, int num_nb, const Vec7& p, const BallTable& table,
                                double sigma, double s_lo, double s_max, int expected_holes, std::vector<double>& buf,
                                const std::vector<float>* deficit, const std::vector<Vec3>& modelled,
                                std::vector<Vec3>* prior_holes, std::vector<FoundHole>* report) {
  const std::size_t n = vox.size();
  std::vector<float> res(n);
  for (std::size_t i = 0; i < n; ++i) {
    const ShellVoxel& q = vox[i];
    const double u = Vec3(q.dx - p(0), q.dy - p(1), q.dz - p(2)).norm();
    const double m = deficit ? (*deficit)[i] : 0.0;
    res[i] = static_cast<float>(q.f - (p(4) + p(5) * (table.At(u - p(3)).f + q.g - m)));
  }
  const std::size_t stride = std::max<std::size_t>(1, n / 4000);
  buf.clear();
  for (std::size_t i = 0; i < n; i += stride) buf.push_back(std::abs(res[i]));
  // Noise scale, floored at 1 % of the contrast: the blurred-ball model itself (a Gaussian for the
  // partial-volume box) is no better than that, and below it noise-free or very clean data would
  // have their model mismatch masked direction by direction (which biases, not helps, the fit).
  const double s0 = std::max(0.01 * std::abs(p(5)), 1.4826 * Median(buf));
  std::vector<char> drop(n, 0);
  // 1. Neck zones.
  constexpr double kBin = 0.5, kZoneMismatch = 0.02;
  const int bins = static_cast<int>(std::ceil((s_max - s_lo) / kBin));
  if (num_nb > 0 && bins > 0) {
    std::vector<double> sum(static_cast<std::size_t>(num_nb) * bins, 0.0), cnt(sum.size(), 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      if (zone_of[i] < 0) continue;
      const int b = std::clamp(static_cast<int>((zone_s[i] - s_lo) / kBin), 0, bins - 1);
      sum[zone_of[i] * bins + b] += res[i];
      cnt[zone_of[i] * bins + b] += 1.0;
    }
    std::vector<double> edge(num_nb, -1e30);
    for (int k = 0; k < num_nb; ++k)
      for (int b = bins - 1; b >= 0; --b) {
        const double c = cnt[k * bins + b];
        // Beyond 4 standard errors of the noise and beyond the model's own accuracy beside a
        // neighbour, kZoneMismatch of the contrast: a neighbour's fitted sphere 0.05 voxel off moves
        // its blurred edge's value by up to 0.05 / (sigma sqrt(2 pi)), ~1.3 % at sigma 1.5. Without
        // this floor, at high SNR every such mismatch was significant and the zones grew to the whole
        // shell: on an independent PSF 1.5, SNR 50 packing 135 of 151 spheres kept less than 30 % of
        // their shell, one ended 1.8 voxels off (centre RMS 0.169); with it 0.048. At SNR 10 the noise
        // term is the larger and nothing changes.
        if (c >= 8 && std::abs(sum[k * bins + b]) > std::max(4.0 * s0 * std::sqrt(c), kZoneMismatch * std::abs(p(5)) * c)) {
          edge[k] = s_lo + (b + 1) * kBin + sigma;
          break;
        }
      }
    for (std::size_t i = 0; i < n; ++i)
      if (zone_of[i] >= 0 && zone_s[i] < edge[zone_of[i]]) drop[i] = 1;
  }
  // 2. Patches.
  const double rad = std::max(1.0, p(3));
  const int m = std::max(2, static_cast<int>(std::ceil(kPi * rad / (2.0 * std::max(2.0, 2.0 * sigma)))));
  const int cells = 6 * m * m;
  std::vector<double> dsum(cells, 0.0), dcnt(cells, 0.0);
  std::vector<char> at_neck(cells, 0);  // cells with voxels in a neck zone
  std::vector<int> cell_of(n);
  for (std::size_t i = 0; i < n; ++i) {
    const ShellVoxel& q = vox[i];
    cell_of[i] = CubeCell(q.dx - p(0), q.dy - p(1), q.dz - p(2), m);
    if (drop[i]) at_neck[cell_of[i]] = 1;
    if (drop[i]) continue;
    dsum[cell_of[i]] += res[i];
    dcnt[cell_of[i]] += 1.0;
  }
  buf.clear();
  for (int c = 0; c < cells; ++c)
    if (dcnt[c] > 0) buf.push_back(dcnt[c]);
  const double n_min = std::max(4.0, 0.25 * Median(buf));
  std::vector<Vec3> centre_dir(cells);
  std::vector<int> use;
  for (int c = 0; c < cells; ++c)
    if (dcnt[c] >= n_min) use.push_back(c), centre_dir[c] = CubeCellCentre(c, m);
  std::vector<double> z(cells, 0.0);
  std::vector<char> outlier(cells, 0);
  int num_out = 0;
  double z_scale = 0.0;  // robust scale of the cell scores (0: too few cells to test)
  for (int round = 0; round < 2 && use.size() >= 16; ++round) {
    // Smooth part: D_c = n_c (alpha + beta . d_c), weighted least squares over the inlier cells.
    Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
    Eigen::Vector4d atb = Eigen::Vector4d::Zero();
    for (int c : use) {
      if (outlier[c]) continue;
      const Eigen::Vector4d x(1.0, centre_dir[c].x(), centre_dir[c].y(), centre_dir[c].z());
      ata += dcnt[c] * x * x.transpose();
      atb += dsum[c] * x;
    }
    const Eigen::Vector4d th = ata.ldlt().solve(atb);
    if (!th.allFinite()) break;
    buf.clear();
    for (int c : use) {
      const Eigen::Vector4d x(1.0, centre_dir[c].x(), centre_dir[c].y(), centre_dir[c].z());
      z[c] = (dsum[c] - dcnt[c] * x.dot(th)) / (s0 * std::sqrt(dcnt[c]));
      buf.push_back(std::abs(z[c]));
    }
    const double sz = std::max(1.0, 1.4826 * Median(buf));
    z_scale = sz;
    num_out = 0;
    for (int c : use) {
      outlier[c] = std::abs(z[c]) > 4.0 * sz;
      num_out += outlier[c];
    }
  }
  // 3. Expected holes: a marker hole of 2.5 x 3.5 voxels at blur 1.5 and SNR 10 shows at only 3-5
  //    sigmas per cell, below the test above, yet biases the centre by ~0.03 voxel (R 8 lattice: 0.039
  //    / 0.063 / 0.096 voxel with 0 / 1 / 2 holes per sphere). Where the experiment drilled holes, up
  //    to `expected_holes` are sought with the matched filter of a hole (hole_search.h: the whole
  //    blurred footprint weighed by the template, not the cells' sums, which split a hole over 2-4
  //    cells) and removed: the most negative local minima below -kHoleZ robust sigmas of the scores,
  //    not beside a removed cell or a hole found before. Deficits the test above already removed
  //    count as holes found (cells beside each other as one).
  //    Beyond the expected count, a deficit of a hole's shape stronger than kStrongZ (not noise: the
  //    sphere's noise extremes stay within ~-3.5) is removed too: a neighbour's hole opening beside
  //    the sphere, or an outlier cell above that was not a hole, would otherwise keep a hole of the
  //    sphere's own in the fit (on the R 8 lattice at blur 1.5 such a cell took the place of the
  //    second hole, which then moved the centre by 0.14 voxel).
  constexpr double kHoleZ = 3.5, kStrongZ = 5.0;
  struct Cut {
    Vec3 dir;
    double reach;  // chord on the unit sphere
  };
  std::vector<Cut> cuts;  // directions whose voxels are removed, besides the outlier cells
  if (expected_holes > 0 && z_scale > 0.0) {
    // Within 1.5 cell widths of any of `dirs` (cells beside each other), or within the footprint
    // 2 a + 2 sigma of a hole of half-width a.
    const auto beside = [&](const std::vector<Vec3>& dirs, const Vec3& d, double a = 0.0) {
      const double r2 = std::max(9.0 / (m * m), std::pow((2.0 * a + 2.0 * sigma) / rad, 2));
      for (const Vec3& o : dirs)
        if ((o - d).squaredNorm() < r2) return true;
      return false;
    };
    std::vector<Vec3> removed = modelled, holes = modelled;  // removed cells; one per deficit found
    // Holes are modelled only away from the neck zones: the lens of two overlapping spheres, counted
    // twice by the sum of their balls, and the rim of a neck read as deficits too, which a box does
    // not model; for the same reason a deficit outlier beside a neck zone is removed but not counted
    // as a hole found (on the R 8 lattice at blur 1.5 such cells took the place of a second hole,
    // which then biased the centre by 0.1 voxel).
    std::vector<Vec3> neck_dirs;
    for (int c = 0; c < cells; ++c)
      if (at_neck[c]) neck_dirs.push_back(CubeCellCentre(c, m));
    if (prior_holes) {
      // Holes to model: the deficit outliers, most negative first, each the seed of a hole unless
      // beside one (then part of it), up to expected_holes; their cells stay in the fit. A new
      // hole's direction is the deficit-weighted mean of its cells.
      std::vector<int> neg;
      for (int c : use)
        if (outlier[c] && z[c] < 0.0 && !beside(neck_dirs, centre_dir[c])) neg.push_back(c);
      std::sort(neg.begin(), neg.end(), [&](int a, int b) { return z[a] < z[b] || (z[a] == z[b] && a < b); });
      std::vector<Vec3> weighted;  // of the new holes
      for (int c : neg) {
        int owner = -1;
        for (std::size_t k = 0; k < holes.size() && owner < 0; ++k)
          if ((holes[k] - centre_dir[c]).squaredNorm() < 9.0 / (m * m)) owner = static_cast<int>(k);
        if (owner < 0 && static_cast<int>(holes.size()) < expected_holes) {
          owner = static_cast<int>(holes.size());
          holes.push_back(centre_dir[c]);
          weighted.push_back(Vec3::Zero());
        }
        if (owner < 0) continue;
        outlier[c] = 0;
        --num_out;
        if (owner >= static_cast<int>(modelled.size())) weighted[owner - modelled.size()] -= z[c] * centre_dir[c];
      }
      for (const Vec3& w : weighted) prior_holes->push_back(w.normalized());
      removed = holes;
    }
    for (int c : use) {
      if (!outlier[c]) continue;
      if (z[c] < 0.0 && !beside(holes, centre_dir[c]) && !beside(neck_dirs, centre_dir[c])) holes.push_back(centre_dir[c]);
      removed.push_back(centre_dir[c]);
    }
    {
      // The search reads the neck zones too, less their lenses (s < 0, counted twice by the sum of
      // balls): a hole beside or under a neck would otherwise lose the part of its footprint the zone
      // takes (most of the holes it missed lay 10-20 degrees from the truth). Until 2026-12-22 the
      // zones were left out: 4,357 of 5,580 holes found over our 63 cases with 520 reported ones
      // matching none; now 5,200 with 173, centre RMS unchanged (geometric mean 1.000); on the
      // bundled sample 100-128 of 134 per scan at 2.1-3.0 degrees RMS instead of 76-97 at 3.9-4.5.
      // (With the zones' mismatch floor and three fit rounds, the noise-free packing test that this
      // variant failed in session 12, worst centre 0.071 against 0.07, reads 0.022.)
      std::vector<HoleSearchVoxel> sv;
      sv.reserve(n);
      for (std::size_t i = 0; i < n; ++i)
        if (!drop[i] || zone_s[i] >= 0.0f)
          sv.push_back({static_cast<float>(vox[i].dx - p(0)), static_cast<float>(vox[i].dy - p(1)),
                        static_cast<float>(vox[i].dz - p(2)), res[i]});
      const std::vector<HoleCandidate> found =
          SearchHoles(sv, rad, sigma, s0, expected_holes + static_cast<int>(removed.size()) + 4, -kHoleZ);
      if (report) {  // the sphere's holes: the strongest up to the expected count
        report->clear();
        for (const HoleCandidate& hc : found) {
          if (hc.z > -kHoleZ || static_cast<int>(report->size()) >= expected_holes) break;
          report->push_back({hc.dir, hc.a, hc.depth, hc.z});
        }
      }
      for (const HoleCandidate& hc : found) {
        if (hc.z > -kHoleZ) break;
        if (beside(removed, hc.dir, hc.a)) {
          // Part of a deficit removed already. Masking, where it lies outside the removed cell (an
          // outlier cell's cut is centred on the cell, and two holes a few voxels apart read as one
          // cell), its footprint is removed as well.
          double nearest2 = 4.0;
          for (const Vec3& o : removed) nearest2 = std::min(nearest2, (o - hc.dir).squaredNorm());
          if (!prior_holes && nearest2 > 2.0 / (m * m))
            cuts.push_back({hc.dir, (std::sqrt(2.0) * hc.a + 2.0 * sigma + 0.5) / rad});
          continue;
        }
        const bool expected = static_cast<int>(holes.size()) < expected_holes;
        if (!expected && hc.z > -kStrongZ) continue;
        holes.push_back(hc.dir);
        removed.push_back(hc.dir);
        if (expected && prior_holes && !beside(neck_dirs, hc.dir)) {
          prior_holes->push_back(hc.dir);
        } else {  // removed (beside a neck zone a box is not the model: masked as without model_markers)
          cuts.push_back({hc.dir, (std::sqrt(2.0) * hc.a + 2.0 * sigma + 0.5) / rad});
        }
      }
    }
  }
  const bool cut_cells = num_out > 0 && 10 * num_out <= static_cast<int>(use.size());
  if (cut_cells || (!cuts.empty() && 10 * num_out <= static_cast<int>(use.size()))) {
    if (cut_cells) {
      const double reach = (std::sqrt(2.0) / m * rad + 2.0 * sigma + 0.5) / rad;  // chord on the unit sphere
      for (int c : use)
        if (outlier[c]) cuts.push_back({centre_dir[c], reach});
    }
    // Cells that hold no direction within reach of a cut are skipped: a direction in cell c lies
    // within sqrt(2) / m of the cell's centre direction (the radial projection onto the sphere does
    // not lengthen the cube face's coordinates, and a cell's half-diagonal there is sqrt(2) / m).
    std::vector<char> near(cells, 0);
    for (int c = 0; c < cells; ++c) {
      const Vec3 cd = CubeCellCentre(c, m);
      for (const Cut& k : cuts)
        if ((cd - k.dir).norm() < k.reach + 1.5 / m) {
          near[c] = 1;
          break;
        }
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (drop[i] || !near[cell_of[i]]) continue;
      const ShellVoxel& q = vox[i];
      const Vec3 d = Vec3(q.dx - p(0), q.dy - p(1), q.dz - p(2)).normalized();
      for (const Cut& k : cuts)
        if ((d - k.dir).squaredNorm() < k.reach * k.reach) {
          drop[i] = 1;
          break;
        }
    }
  }
  return drop;
}

}  // namespace tomosinter::refine_detail
