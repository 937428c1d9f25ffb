#include "segmentation/candidates.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include "core/units.h"
#include "segmentation/edt.h"
#include "segmentation/sampler.h"

namespace tomosinter {

std::vector<Candidate> SuppressNonMaxima(std::vector<Candidate> c, double fraction, double radius_slack) {
  std::stable_sort(c.begin(), c.end(), [](const Candidate& a, const Candidate& b) {
    if (a.radius_vox != b.radius_vox) return a.radius_vox > b.radius_vox;
    const Vec3& p = a.centre_vox;
    const Vec3& q = b.centre_vox;
    return std::tie(p.z(), p.y(), p.x()) < std::tie(q.z(), q.y(), q.x());
  });
  std::vector<Candidate> kept;
  if (c.empty()) return kept;
  const double rmax = c.front().radius_vox;
  const double cell = std::max(1.0, (1.0 + fraction) * rmax);
  auto key = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    return (x & 0x1FFFFF) | ((y & 0x1FFFFF) << 21) | ((z & 0x1FFFFF) << 42);
  };
  std::unordered_map<std::int64_t, std::vector<std::size_t>> grid;
  for (const Candidate& cj : c) {
    const Eigen::Array3d q = (cj.centre_vox / cell).array().floor();
    const std::int64_t gx = static_cast<std::int64_t>(q(0)), gy = static_cast<std::int64_t>(q(1)),
                       gz = static_cast<std::int64_t>(q(2));
    bool suppressed = false;
    for (int dz = -1; dz <= 1 && !suppressed; ++dz)
      for (int dy = -1; dy <= 1 && !suppressed; ++dy)
        for (int dx = -1; dx <= 1 && !suppressed; ++dx) {
          auto it = grid.find(key(gx + dx, gy + dy, gz + dz));
          if (it == grid.end()) continue;
          for (std::size_t i : it->second) {
            const double dist = (kept[i].centre_vox - cj.centre_vox).norm();
            if (dist < (kept[i].radius_vox - radius_slack) + fraction * (cj.radius_vox - radius_slack)) {
              suppressed = true;
              break;
            }
          }
        }
    if (suppressed) continue;
    grid[key(gx, gy, gz)].push_back(kept.size());
    kept.push_back(cj);
  }
  return kept;
}

namespace {

// Normalised solid fraction averaged over b x b x b blocks of voxels (partial blocks at the far
// faces average the voxels they hold), for the binned z-range [bz0, bz0 + out.nz()). The solid
// fraction is linear in the grey level, so the block mean of the grey is converted once.
template <typename T>
void BinSolidFraction(const Volume<T>& v, const GreyLevels& levels, int b, std::int64_t bz0, VolumeF32& out) {
  const std::int64_t nx = v.nx(), ny = v.ny(), nz = v.nz();
  const std::int64_t bnx = out.nx(), bny = out.ny(), rows = bny * out.nz();
#pragma omp parallel
  {
    std::vector<double> acc(bnx);
#pragma omp for schedule(static)
    for (std::int64_t row = 0; row < rows; ++row) {
      const std::int64_t by = row % bny, bz = bz0 + row / bny;
      const std::int64_t y0 = by * b, y1 = std::min(ny, y0 + b), z0 = bz * b, z1 = std::min(nz, z0 + b);
      std::fill(acc.begin(), acc.end(), 0.0);
      for (std::int64_t z = z0; z < z1; ++z)
        for (std::int64_t y = y0; y < y1; ++y) {
          const T* src = v.data() + nx * (y + ny * z);
          std::int64_t x = 0;
          for (std::int64_t bx = 0; bx < bnx; ++bx) {
            double sum = 0.0;
            for (const std::int64_t xe = std::min(nx, x + b); x < xe; ++x) sum += static_cast<double>(src[x]);
            acc[bx] += sum;
          }
        }
      float* dst = out.data() + row * bnx;
      const double rows_in_block = static_cast<double>((y1 - y0) * (z1 - z0));
      for (std::int64_t bx = 0; bx < bnx; ++bx) {
        const double count = rows_in_block * static_cast<double>(std::min<std::int64_t>(b, nx - bx * b));
        dst[bx] = SolidFractionOf(acc[bx] / count, levels);
      }
    }
  }
}

// Limits the distance d to the in-volume pore near the faces of the volume: d' = min(d, k d + f),
// f = distance to the nearest face plus one voxel (slab at binned z offset e0 of nz slices; only the
// volume's own z faces count), k = kFaceWeight. For a sphere cut by a face, d alone is R at the
// centre but can exceed R at the face (a pore pocket between the sphere and a corner that the
// smoothing filled leaves the face voxel's nearest pore on the far side of the sphere): the limit
// keeps every face voxel below k d + 1, so the maximum stays at the centre when h >= (1 - k) R and
// moves inwards by (R (1 - k) - h) / (k + 1 / sqrt(m)) for m cut faces (radius reduced by as much)
// otherwise: within the refinement's first-pass reach (r/3 + 1.3) for one face at any h >= 0, two
// faces when R <= 10 (h + 1.6), three when R <= 7 (h + 1.4) (docs/segmentation.md).
void LimitAtFaces(Volume<std::uint32_t>& edt, std::int64_t e0, std::int64_t nz_global) {
  constexpr double kFaceWeight = 0.5;
  const std::int64_t nx = edt.nx(), ny = edt.ny(), nz = edt.nz();
#pragma omp parallel for schedule(static)
  for (std::int64_t z = 0; z < nz; ++z) {
    const std::int64_t zg = z + e0;
    const double fz = static_cast<double>(std::min(zg + 1, nz_global - zg));
    for (std::int64_t y = 0; y < ny; ++y) {
      const double fyz = std::min(fz, static_cast<double>(std::min(y + 1, ny - y)));
      std::uint32_t* row = &edt(0, y, z);
      for (std::int64_t x = 0; x < nx; ++x) {
        const std::uint32_t d2 = row[x];
        if (d2 == 0 || d2 >= kEdtInfinity) continue;
        const double f = std::min(fyz, static_cast<double>(std::min(x + 1, nx - x)));
        const double d = std::sqrt(static_cast<double>(d2));
        const double lim = kFaceWeight * d + f;
        if (lim < d) row[x] = static_cast<std::uint32_t>(lim * lim);
      }
    }
  }
}

}  // namespace

template <typename T>
std::vector<Candidate> DetectCandidates(const Volume<T>& v, const GreyLevels& levels,
                                        const CandidateOptions& options, const SlabOptions& slab_options,
                                        CandidateStats* stats, const ProgressCallback& progress) {
  options.Check();
  slab_options.Check();
  CandidateStats local_stats;
  CandidateStats& st = stats ? *stats : local_stats;
  st = CandidateStats{};
  std::vector<Candidate> all;
  if (v.empty()) return all;
  // Everything below runs on the grid binned by b (block means); lengths are converted to binned voxels.
  const int b = options.binning;
  const std::int64_t nx = (v.nx() + b - 1) / b, ny = (v.ny() + b - 1) / b, nz = (v.nz() + b - 1) / b;
  // A block mean is a box filter of variance (b^2 - 1) / 12 voxel^2 per axis: the Gaussian adds the rest.
  const double box_var = (b * b - 1) / 12.0;
  const double sigma2 = options.smoothing_sigma_vox * options.smoothing_sigma_vox;
  const double smoothing = sigma2 > box_var ? std::sqrt(sigma2 - box_var) / b : 0.0;
  const std::int64_t halo = std::min<std::int64_t>(
      nz, static_cast<std::int64_t>(std::ceil((options.max_radius_vox + 3.0 * options.smoothing_sigma_vox) / b)) + 2);
  const std::int64_t bytes_per_slice = nx * ny * 9;  // float slab + mask + squared distance
  std::int64_t slab = (slab_options.slab_slices + b - 1) / b;
  if (slab <= 0) {
    // Working memory at most the budget and at most 2x the input bytes.
    const std::int64_t input_bytes = v.size() * static_cast<std::int64_t>(sizeof(T));
    const std::int64_t budget = std::min(slab_options.memory_budget_bytes, std::max<std::int64_t>(64LL << 20, input_bytes * 2));
    // At least one halo thick: thinner slabs would mostly recompute halos.
    slab = std::max<std::int64_t>({8, halo, budget / bytes_per_slice - 2 * halo});
  }
  slab = std::min(slab, nz);
  st.slab_slices = std::min(v.nz(), slab * b);
  st.halo_slices = halo * b;
  // Candidate radius = (distance + 0.5) b (the thresholded sphere's radius) must reach min_radius_vox.
  const double min_d = std::max(0.0, options.min_radius_vox / b - 0.5);
  const double min_d2 = min_d * min_d;
  const std::int64_t max_hole = (options.max_hole_voxels + b * b * b - 1) / (b * b * b);
  // Centre of binned voxel i in input voxels (a partial block at the far face: centre of its voxels).
  auto centre_of = [b](std::int64_t i, std::int64_t n) {
    return 0.5 * static_cast<double>(i * b + std::min<std::int64_t>(n, (i + 1) * b) - 1);
  };

  VolumeF32 f;
  Volume<std::uint8_t> mask;
  Volume<std::uint32_t> edt;
  for (std::int64_t z0 = 0; z0 < nz; z0 += slab) {
    const std::int64_t z1 = std::min(nz, z0 + slab);
    const std::int64_t e0 = std::max<std::int64_t>(0, z0 - halo), e1 = std::min(nz, z1 + halo);
    const Shape3 shape{nx, ny, e1 - e0};
    if (f.shape() != shape) {
      f = VolumeF32(shape);
      mask = Volume<std::uint8_t>(shape);
    }
    BinSolidFraction(v, levels, b, e0, f);
    const float* dst = f.data();
    const std::int64_t n = shape.NumVoxels();
    GaussianSmooth(f, smoothing);
    std::uint8_t* m = mask.data();
#pragma omp parallel for schedule(static)
    for (std::int64_t i = 0; i < n; ++i) m[i] = dst[i] > 0.5f ? 1 : 0;
    // Faces open to the pore space: all x/y faces; z faces always (interior slab faces too: a pore
    // cut by a slab face is never filled; the halo keeps this away from the slab core).
    st.hole_voxels_filled += FillSmallHoles(mask, max_hole, {true, true, true, true, true, true}) * b * b * b;
    // Distance to the in-volume pore only (the unseen space beyond a face is not pore), then limited
    // near the volume faces (LimitAtFaces). Faces as pore would move the maximum of a sphere whose
    // centre is h voxels from two faces to ~(R + 1.4 h) / 2.4 from their edge with a radius ~R/2,
    // outside the refinement's reach (46 of 12,167 spheres missed at 1024^3).
    SquaredEdt(mask, kEdtBorderNone, edt);
    LimitAtFaces(edt, e0, nz);
    st.peak_slab_bytes = std::max(st.peak_slab_bytes, n * 9);
    std::vector<Candidate> found;
    std::vector<std::int64_t> offsets;  // the 26 neighbours in the slab's memory layout
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
          if (dx || dy || dz) offsets.push_back(dx + nx * (dy + ny * dz));
#pragma omp parallel
    {
      std::vector<Candidate> mine;
#pragma omp for schedule(dynamic, 1) nowait
      for (std::int64_t z = z0; z < z1; ++z) {
        const std::int64_t zs = z - e0;
        for (std::int64_t y = 0; y < ny; ++y)
          for (std::int64_t x = 0; x < nx; ++x) {
            const std::uint32_t d = edt(x, y, zs);
            if (d < min_d2 || d >= kEdtInfinity) continue;
            bool is_max = true;
            const bool interior = x > 0 && y > 0 && zs > 0 && x + 1 < nx && y + 1 < ny && zs + 1 < edt.nz();
            if (interior) {
              const std::uint32_t* c = &edt(x, y, zs);
              for (const std::int64_t off : offsets)
                if (c[off] > d) {
                  is_max = false;
                  break;
                }
            } else {
              for (int dz = -1; dz <= 1 && is_max; ++dz)
                for (int dy = -1; dy <= 1 && is_max; ++dy)
                  for (int dx = -1; dx <= 1; ++dx) {
                    if (!edt.Contains(x + dx, y + dy, zs + dz)) continue;
                    if (edt(x + dx, y + dy, zs + dz) > d) {
                      is_max = false;
                      break;
                    }
                  }
            }
            if (is_max)
              mine.push_back({Vec3(centre_of(x, v.nx()), centre_of(y, v.ny()), centre_of(z, v.nz())),
                              (std::sqrt(static_cast<double>(d)) + 0.5) * b});
          }
      }
#pragma omp critical
      found.insert(found.end(), mine.begin(), mine.end());
    }
    st.local_maxima += static_cast<std::int64_t>(found.size());
    // Suppression runs once over all slabs (greedy suppression per slab would depend on the slab size).
    all.insert(all.end(), found.begin(), found.end());
    ++st.slabs;
    if (progress && !progress({"candidates", static_cast<double>(z1) / nz, "slab " + std::to_string(st.slabs)})) {
      st.stopped = true;
      return {};
    }
  }
  // A binned radius (distance + 0.5) b is quantised to b voxels: (b - 1) / 2 more error than at full resolution.
  return SuppressNonMaxima(std::move(all), options.suppression_fraction, 0.5 * (b - 1));
}

namespace {

// Fraction of the voxels of the phase `levels` calls solid (sampled on a grid of <= ~2.5e5 points)
// that lie inside one of the balls (centre, radius + margin).
template <typename T>
double PhaseCoverage(const Volume<T>& v, const GreyLevels& levels, const std::vector<Candidate>& balls, double margin) {
  if (balls.empty()) return 0.0;
  double rmax = 0.0;
  for (const Candidate& c : balls) rmax = std::max(rmax, c.radius_vox + margin);
  const double cell = std::max(2.0, rmax);
  const std::int64_t gx = static_cast<std::int64_t>(v.nx() / cell) + 1, gy = static_cast<std::int64_t>(v.ny() / cell) + 1,
                     gz = static_cast<std::int64_t>(v.nz() / cell) + 1;
  std::vector<std::vector<std::int32_t>> grid(gx * gy * gz);
  auto cell_of = [&](double x, std::int64_t n) { return std::clamp<std::int64_t>(static_cast<std::int64_t>(x / cell), 0, n - 1); };
  for (std::size_t k = 0; k < balls.size(); ++k) {
    const Vec3& c = balls[k].centre_vox;
    grid[cell_of(c.x(), gx) + gx * (cell_of(c.y(), gy) + gy * cell_of(c.z(), gz))].push_back(static_cast<std::int32_t>(k));
  }
  const std::int64_t stride = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::cbrt(static_cast<double>(v.size()) / 2.5e5)));
  std::int64_t in_phase = 0, covered = 0;
#pragma omp parallel for reduction(+ : in_phase, covered) schedule(dynamic, 1)
  for (std::int64_t z = stride / 2; z < v.nz(); z += stride)
    for (std::int64_t y = stride / 2; y < v.ny(); y += stride)
      for (std::int64_t x = stride / 2; x < v.nx(); x += stride) {
        const double g = static_cast<double>(v(x, y, z));
        if (!(SolidFractionOf(g, levels) > 0.5f)) continue;
        ++in_phase;
        const Vec3 q(x, y, z);
        const std::int64_t cx = cell_of(x, gx), cy = cell_of(y, gy), cz = cell_of(z, gz);
        bool in = false;
        for (std::int64_t dz = -1; dz <= 1 && !in; ++dz)
          for (std::int64_t dy = -1; dy <= 1 && !in; ++dy)
            for (std::int64_t dx = -1; dx <= 1 && !in; ++dx) {
              const std::int64_t a = cx + dx, b = cy + dy, c = cz + dz;
              if (a < 0 || b < 0 || c < 0 || a >= gx || b >= gy || c >= gz) continue;
              for (const std::int32_t k : grid[a + gx * (b + gy * c)]) {
                const double r = balls[k].radius_vox + margin;
                if ((q - balls[k].centre_vox).squaredNorm() <= r * r) {
                  in = true;
                  break;
                }
              }
            }
        covered += in ? 1 : 0;
      }
  return in_phase > 0 ? static_cast<double>(covered) / static_cast<double>(in_phase) : 0.0;
}

}  // namespace

template <typename T>
PolarityEstimate EstimatePolarity(const Volume<T>& v, const GreyLevels& levels, const CandidateOptions& options) {
  PolarityEstimate e;
  if (v.empty()) return e;
  CandidateOptions co = options;
  // Coarse: both passes together cost less than the candidate pass itself (<= ~1 Mvoxel binned).
  co.binning = std::clamp(static_cast<int>(std::ceil(std::cbrt(static_cast<double>(v.size()) / 1e6))), options.binning, 4);
  SlabOptions so;
  for (const bool bright : {true, false}) {
    GreyLevels g = levels;
    if (!bright) std::swap(g.pore, g.solid);
    const auto balls = DetectCandidates(v, g, co, so, nullptr, {});
    (bright ? e.coverage_bright : e.coverage_dark) = PhaseCoverage(v, g, balls, 0.5 * co.binning);
  }
  e.bright = !(e.coverage_dark > e.coverage_bright);
  e.confident = std::abs(e.coverage_bright - e.coverage_dark) >= 0.03;
  return e;
}
template PolarityEstimate EstimatePolarity(const Volume<std::uint8_t>&, const GreyLevels&, const CandidateOptions&);
template PolarityEstimate EstimatePolarity(const Volume<std::uint16_t>&, const GreyLevels&, const CandidateOptions&);
template PolarityEstimate EstimatePolarity(const Volume<float>&, const GreyLevels&, const CandidateOptions&);

template std::vector<Candidate> DetectCandidates(const Volume<std::uint8_t>&, const GreyLevels&,
                                                 const CandidateOptions&, const SlabOptions&,
                                                 CandidateStats*, const ProgressCallback&);
template std::vector<Candidate> DetectCandidates(const Volume<std::uint16_t>&, const GreyLevels&,
                                                 const CandidateOptions&, const SlabOptions&,
                                                 CandidateStats*, const ProgressCallback&);
template std::vector<Candidate> DetectCandidates(const Volume<float>&, const GreyLevels&,
                                                 const CandidateOptions&, const SlabOptions&,
                                                 CandidateStats*, const ProgressCallback&);

// Unexplained solid (candidates.h). The 1-voxel margin keeps the spheres' blurred edges out; the
// fillets of big necks reach up to 0.3 a beyond the spheres and stay under the size cut.
template <typename T>
std::vector<SolidStart> UnexplainedSolidStarts(const Volume<T>& v, const GreyLevels& levels,
                                              const std::vector<std::pair<Vec3, double>>& spheres, bool* gave_up) {
  const Sampler<T> smp(v, levels, false);
  constexpr double kUnexplainedMargin = 1.0, kSolid = 0.75, kMinBallRadius = 3.0, kMaxShare = 0.02;
  constexpr std::int64_t kSlab = 16;
  const std::int64_t bnx = v.nx() / 2, bny = v.ny() / 2, bnz = v.nz() / 2;
  std::vector<SolidStart> starts;
  if (bnx < 3 || bny < 3 || bnz < 3) return starts;
  const std::int64_t nslabs = (bnz + kSlab - 1) / kSlab;
  std::vector<std::vector<std::int64_t>> found(nslabs);
  // Memory bound: where more than kMaxShare of the blocks are unexplained solid (a powder that is not
  // spherical, a failed segmentation) the search is given up: its lists would take up to 16 bytes a
  // block (8 GB at 2048^3), and so much solid is no handful of missed spheres. Sphere packings read
  // 0.2-0.5 % (independent renders, 96^3 and 128^3), an irregular network 3.8 %.
  const std::int64_t max_blocks = static_cast<std::int64_t>(kMaxShare * static_cast<double>(bnx * bny * bnz));
  std::atomic<std::int64_t> count{0};
#pragma omp parallel
  {
    std::vector<std::uint8_t> mask;
#pragma omp for schedule(dynamic, 1)
    for (std::int64_t sl = 0; sl < nslabs; ++sl) {
      const std::int64_t bz0 = sl * kSlab, bz1 = std::min(bnz, bz0 + kSlab);
      mask.assign(static_cast<std::size_t>(bnx * bny * (bz1 - bz0)), 0);
      for (const auto& [c, radius] : spheres) {
        const double reach = radius + kUnexplainedMargin;
        // Block (bx, by, bz) is centred at 2 b + 0.5 voxels.
        const std::int64_t z_lo = std::max(bz0, static_cast<std::int64_t>(std::ceil((c.z() - reach - 0.5) / 2.0)));
        const std::int64_t z_hi = std::min(bz1 - 1, static_cast<std::int64_t>(std::floor((c.z() + reach - 0.5) / 2.0)));
        for (std::int64_t bz = z_lo; bz <= z_hi; ++bz) {
          const double dz = 2.0 * bz + 0.5 - c.z();
          const std::int64_t y_lo = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil((c.y() - reach - 0.5) / 2.0)));
          const std::int64_t y_hi = std::min(bny - 1, static_cast<std::int64_t>(std::floor((c.y() + reach - 0.5) / 2.0)));
          for (std::int64_t by = y_lo; by <= y_hi; ++by) {
            const double dy = 2.0 * by + 0.5 - c.y();
            const double e2 = reach * reach - dy * dy - dz * dz;
            if (e2 < 0) continue;
            const double e = std::sqrt(e2);
            const std::int64_t x_lo = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil((c.x() - e - 0.5) / 2.0)));
            const std::int64_t x_hi = std::min(bnx - 1, static_cast<std::int64_t>(std::floor((c.x() + e - 0.5) / 2.0)));
            if (x_lo > x_hi) continue;
            std::uint8_t* row = mask.data() + bnx * (by + bny * (bz - bz0));
            std::fill(row + x_lo, row + x_hi + 1, std::uint8_t{1});
          }
        }
      }
      for (std::int64_t bz = bz0; bz < bz1; ++bz)
        for (std::int64_t by = 0; by < bny; ++by) {
          const std::uint8_t* row = mask.data() + bnx * (by + bny * (bz - bz0));
          for (std::int64_t bx = 0; bx < bnx; ++bx) {
            if (row[bx]) continue;
            const std::int64_t x = 2 * bx, y = 2 * by, z = 2 * bz;
            if (smp.Voxel(x, y, z) < 0.5 * kSolid) continue;  // most unexplained blocks are pore
            double sum = 0.0;
            for (int k = 0; k < 8; ++k) sum += smp.Voxel(x + (k & 1), y + ((k >> 1) & 1), z + (k >> 2));
            if (sum >= 8.0 * kSolid && count.fetch_add(1, std::memory_order_relaxed) < max_blocks)
              found[sl].push_back(bx + bnx * (by + bny * bz));
          }
        }
    }
  }
  if (count.load() > max_blocks) {
    if (gave_up) *gave_up = true;
    return starts;
  }
  std::vector<std::int64_t> blocks;
  for (const auto& f : found) blocks.insert(blocks.end(), f.begin(), f.end());
  if (blocks.empty()) return starts;
  // 26-connected components (union-find over the sorted keys).
  std::sort(blocks.begin(), blocks.end());
  std::vector<std::size_t> parent(blocks.size());
  std::iota(parent.begin(), parent.end(), std::size_t{0});
  auto root = [&](std::size_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    const std::int64_t bx = blocks[i] % bnx, by = blocks[i] / bnx % bny, bz = blocks[i] / (bnx * bny);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const std::int64_t x = bx + dx, y = by + dy, z = bz + dz;
          if (x < 0 || y < 0 || z < 0 || x >= bnx || y >= bny || z >= bnz) continue;
          const std::int64_t key = x + bnx * (y + bny * z);
          if (key >= blocks[i]) continue;  // each pair once, from its later block
          const auto it = std::lower_bound(blocks.begin(), blocks.end(), key);
          if (it != blocks.end() && *it == key) parent[root(i)] = root(static_cast<std::size_t>(it - blocks.begin()));
        }
  }
  std::unordered_map<std::size_t, std::size_t> index_of;  // root -> component
  std::vector<SolidStart> comps;
  std::vector<char> at_face;
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    const auto [it, added] = index_of.try_emplace(root(i), comps.size());
    if (added) comps.push_back({Vec3::Zero(), 0.0, {}}), at_face.push_back(0);
    SolidStart& c = comps[it->second];
    const std::int64_t bx = blocks[i] % bnx, by = blocks[i] / bnx % bny, bz = blocks[i] / (bnx * bny);
    c.blocks.emplace_back(2.0 * bx + 0.5, 2.0 * by + 0.5, 2.0 * bz + 0.5);
    c.centre += c.blocks.back();
    if (bx == 0 || by == 0 || bz == 0 || bx == bnx - 1 || by == bny - 1 || bz == bnz - 1) at_face[it->second] = 1;
  }
  const double min_blocks = 4.0 / 3.0 * kPi * std::pow(kMinBallRadius, 3) / 8.0;
  double r_max = 0.0;
  for (const auto& s : spheres) r_max = std::max(r_max, s.second);
  for (std::size_t k = 0; k < comps.size(); ++k) {
    SolidStart& c = comps[k];
    if (at_face[k] || static_cast<double>(c.blocks.size()) < min_blocks) continue;
    c.centre /= static_cast<double>(c.blocks.size());
    c.radius = std::cbrt(3.0 * 8.0 * static_cast<double>(c.blocks.size()) / (4.0 * kPi)) + kUnexplainedMargin;
    // Solid larger than 1.5x the largest sphere is no missed sphere (a sample holder, a sintered
    // mass): not fitted.
    if (c.radius > 1.5 * r_max) continue;
    starts.push_back(std::move(c));
  }
  return starts;
}


template std::vector<SolidStart> UnexplainedSolidStarts(const Volume<std::uint8_t>&, const GreyLevels&,
                                                       const std::vector<std::pair<Vec3, double>>&, bool*);
template std::vector<SolidStart> UnexplainedSolidStarts(const Volume<std::uint16_t>&, const GreyLevels&,
                                                       const std::vector<std::pair<Vec3, double>>&, bool*);
template std::vector<SolidStart> UnexplainedSolidStarts(const Volume<float>&, const GreyLevels&,
                                                       const std::vector<std::pair<Vec3, double>>&, bool*);

}  // namespace tomosinter
