#include "segmentation/filters.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <type_traits>

#include <Eigen/Dense>

#include "core/error.h"

namespace tomosinter {

double Histogram::Total() const { return std::accumulate(counts.begin(), counts.end(), 0.0); }

namespace {

// 8/16-bit data: one pass counting every raw value, then the bins from the value counts (the same
// bins as the per-voxel path, without a second pass over the volume).
template <typename T>
Histogram IntegerHistogram(const Volume<T>& v, int bins, double exclude) {
  Histogram h;
  constexpr std::size_t kValues = std::size_t{1} << (8 * sizeof(T));
  std::vector<std::int64_t> raw(kValues, 0);
  const T* d = v.data();
  const std::int64_t n = v.size();
#pragma omp parallel
  {
    std::vector<std::int64_t> local(kValues, 0);
#pragma omp for schedule(static) nowait
    for (std::int64_t i = 0; i < n; ++i) ++local[d[i]];
#pragma omp critical
    for (std::size_t x = 0; x < kValues; ++x) raw[x] += local[x];
  }
  if (exclude >= 0.0 && exclude < static_cast<double>(kValues) && exclude == std::floor(exclude))
    raw[static_cast<std::size_t>(exclude)] = 0;
  std::size_t first = 0, last = kValues;
  while (first < kValues && raw[first] == 0) ++first;
  while (last > first && raw[last - 1] == 0) --last;
  if (first == kValues) {
    h.counts.assign(bins, 0.0);
    return h;
  }
  const double mn = static_cast<double>(first), mx = static_cast<double>(last - 1);
  const double width = std::max(1.0, std::ceil((mx - mn + 1.0) / bins));
  h.lo = mn - 0.5;
  const int nb = static_cast<int>(std::ceil((mx - mn + 1.0) / width));
  h.hi = h.lo + width * nb;
  h.counts.assign(nb, 0.0);
  const double scale = static_cast<double>(nb) / (h.hi - h.lo);
  for (std::size_t x = first; x < last; ++x) {
    const std::int64_t b = std::clamp<std::int64_t>(static_cast<std::int64_t>((static_cast<double>(x) - h.lo) * scale), 0, nb - 1);
    h.counts[b] += static_cast<double>(raw[x]);
  }
  return h;
}

}  // namespace

template <typename T>
Histogram ComputeHistogramOf(const Volume<T>& v, int bins, double exclude) {
  if constexpr (std::is_integral_v<T> && sizeof(T) <= 2) return IntegerHistogram(v, bins, exclude);
  Histogram h;
  double mn = std::numeric_limits<double>::infinity(), mx = -mn;
  const T* d = v.data();
  const std::int64_t n = v.size();
#pragma omp parallel for reduction(min : mn) reduction(max : mx) schedule(static)
  for (std::int64_t i = 0; i < n; ++i) {
    const double x = static_cast<double>(d[i]);
    if (!std::isfinite(x) || x == exclude) continue;
    mn = std::min(mn, x);
    mx = std::max(mx, x);
  }
  if (!(mn <= mx)) {
    h.counts.assign(bins, 0.0);
    return h;
  }
  if constexpr (std::is_integral_v<T>) {
    const double width = std::max(1.0, std::ceil((mx - mn + 1.0) / bins));
    h.lo = mn - 0.5;
    const int nb = static_cast<int>(std::ceil((mx - mn + 1.0) / width));
    h.hi = h.lo + width * nb;
    h.counts.assign(nb, 0.0);
  } else {
    const double pad = mx > mn ? 1e-6 * (mx - mn) : 0.5;
    h.lo = mn - pad;
    h.hi = mx + pad;
    h.counts.assign(bins, 0.0);
  }
  const double scale = static_cast<double>(h.counts.size()) / (h.hi - h.lo);
  const std::int64_t nb = static_cast<std::int64_t>(h.counts.size());
#pragma omp parallel
  {
    std::vector<double> local(h.counts.size(), 0.0);
#pragma omp for schedule(static) nowait
    for (std::int64_t i = 0; i < n; ++i) {
      const double x = static_cast<double>(d[i]);
      if (!std::isfinite(x) || x == exclude) continue;
      const std::int64_t b = std::clamp<std::int64_t>(static_cast<std::int64_t>((x - h.lo) * scale), 0, nb - 1);
      local[b] += 1.0;
    }
#pragma omp critical
    for (std::size_t b = 0; b < local.size(); ++b) h.counts[b] += local[b];
  }
  return h;
}
template Histogram ComputeHistogramOf(const Volume<std::uint8_t>&, int, double);
template Histogram ComputeHistogramOf(const Volume<std::uint16_t>&, int, double);
template Histogram ComputeHistogramOf(const Volume<float>&, int, double);

Histogram ComputeHistogram(const AnyVolume& v, int bins) {
  return std::visit([bins](const auto& vol) { return ComputeHistogramOf(vol, bins); }, v);
}

double OtsuThreshold(const Histogram& h) {
  const std::size_t n = h.counts.size();
  const double total = h.Total();
  if (n < 2 || total <= 0) return h.lo;
  double sum_all = 0.0;
  for (std::size_t b = 0; b < n; ++b) sum_all += h.counts[b] * h.BinCentre(b);
  double w0 = 0.0, sum0 = 0.0, best = -1.0;
  std::size_t best_b = 0;
  for (std::size_t b = 0; b + 1 < n; ++b) {
    w0 += h.counts[b];
    sum0 += h.counts[b] * h.BinCentre(b);
    const double w1 = total - w0;
    if (w0 <= 0 || w1 <= 0) continue;
    const double m0 = sum0 / w0, m1 = (sum_all - sum0) / w1;
    const double between = w0 * w1 * (m0 - m1) * (m0 - m1);
    if (between > best) {
      best = between;
      best_b = b;
    }
  }
  return h.lo + (static_cast<double>(best_b) + 1.0) * h.BinWidth();
}

namespace {

// Mode of bins [b0, b1) refined by a parabola through the log counts of its neighbours.
double RefinedMode(const Histogram& h, std::size_t b0, std::size_t b1) {
  std::size_t m = b0;
  for (std::size_t b = b0; b < b1; ++b)
    if (h.counts[b] > h.counts[m]) m = b;
  double x = h.BinCentre(m);
  if (m > b0 && m + 1 < b1 && h.counts[m - 1] > 0 && h.counts[m + 1] > 0) {
    const double l0 = std::log(h.counts[m - 1]), l1 = std::log(h.counts[m]), l2 = std::log(h.counts[m + 1]);
    const double den = l0 - 2.0 * l1 + l2;
    if (den < 0) x += 0.5 * (l0 - l2) / den * h.BinWidth();
  }
  return x;
}

// Gaussian fitted to the peak of bins [b0, b1) by weighted least squares on log counts over
// mean +- 1.5 sigma, iterated. Returns {mean, sigma}; falls back to the mode.
std::pair<double, double> FitPeak(const Histogram& h, std::size_t b0, std::size_t b1) {
  double mu = RefinedMode(h, b0, b1);
  // Initial sigma from the half-maximum width.
  std::size_t m = b0;
  for (std::size_t b = b0; b < b1; ++b)
    if (h.counts[b] > h.counts[m]) m = b;
  std::size_t lo = m, hi = m;
  while (lo > b0 && h.counts[lo] > 0.5 * h.counts[m]) --lo;
  while (hi + 1 < b1 && h.counts[hi] > 0.5 * h.counts[m]) ++hi;
  double sigma = std::max(h.BinWidth(), (hi - lo) * h.BinWidth() / 2.355);
  for (int it = 0; it < 8; ++it) {
    Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    int used = 0;
    for (std::size_t b = b0; b < b1; ++b) {
      const double x = (h.BinCentre(b) - mu) / sigma;
      if (std::abs(x) > 1.5 || h.counts[b] <= 0) continue;
      const Eigen::Vector3d row(1.0, x, x * x);
      const double w = h.counts[b];
      a += w * row * row.transpose();
      rhs += w * std::log(h.counts[b]) * row;
      ++used;
    }
    if (used < 4) break;
    const Eigen::Vector3d c = a.ldlt().solve(rhs);
    if (!(c(2) < 0)) break;
    const double new_mu = mu + sigma * (-c(1) / (2.0 * c(2)));
    const double new_sigma = sigma * std::sqrt(-1.0 / (2.0 * c(2)));
    if (!std::isfinite(new_mu) || !std::isfinite(new_sigma) || new_sigma <= 0) break;
    if (new_mu < h.BinCentre(b0) || new_mu > h.BinCentre(b1 - 1)) break;
    const bool done = std::abs(new_mu - mu) < 1e-4 * sigma;
    mu = new_mu;
    sigma = std::max(new_sigma, 0.5 * h.BinWidth());
    if (done) break;
  }
  return {mu, sigma};
}

}  // namespace

GreyLevels EstimateGreyLevels(const Histogram& h, const GreyLevelOptions& options) {
  GreyLevels g;
  g.method = options.method;
  // "auto" is resolved from the volume by SegmentScan (EstimatePolarity); from a histogram alone the
  // solid is taken as the bright phase.
  const bool bright = options.polarity != "dark";
  if (options.method == "manual") {
    g.pore = options.pore_grey;
    g.solid = options.solid_grey;
    g.threshold = 0.5 * (g.pore + g.solid);
    return g;
  }
  std::size_t occupied = 0;
  for (double c : h.counts) occupied += c > 0 ? 1 : 0;
  if (occupied < 2) {
    throw InputError("grey levels: the volume has a single grey value (" + std::to_string(h.lo) +
                     ".." + std::to_string(h.hi) + "); set segmentation.grey.method = manual");
  }
  const double t = OtsuThreshold(h);
  const std::size_t split = static_cast<std::size_t>(
      std::clamp((t - h.lo) / h.BinWidth(), 1.0, static_cast<double>(h.counts.size() - 1)));
  double low, high, s_low = 0.0, s_high = 0.0;
  std::tie(low, s_low) = FitPeak(h, 0, split);
  std::tie(high, s_high) = FitPeak(h, split, h.counts.size());
  if (options.method == "otsu") {
    low = RefinedMode(h, 0, split);
    high = RefinedMode(h, split, h.counts.size());
  }
  if (bright) {
    g.pore = low, g.solid = high, g.pore_sigma = s_low, g.solid_sigma = s_high;
  } else {
    g.pore = high, g.solid = low, g.pore_sigma = s_high, g.solid_sigma = s_low;
  }
  g.threshold = 0.5 * (g.pore + g.solid);
  return g;
}

namespace {

std::vector<float> GaussianKernel(double sigma) {
  const int r = static_cast<int>(std::ceil(3.0 * sigma));
  std::vector<float> k(2 * r + 1);
  double sum = 0.0;
  for (int i = -r; i <= r; ++i) sum += std::exp(-0.5 * i * i / (sigma * sigma));
  for (int i = -r; i <= r; ++i) k[i + r] = static_cast<float>(std::exp(-0.5 * i * i / (sigma * sigma)) / sum);
  return k;
}

// Convolves `n` samples in `in` (replicated borders) into `out`.
void Convolve1d(const float* in, std::int64_t n, const std::vector<float>& k, float* out) {
  const std::int64_t r = static_cast<std::int64_t>(k.size() / 2);
  const float* kc = k.data() + r;
  for (std::int64_t i = 0; i < n; ++i) {
    float s = 0.0f;
    if (i >= r && i + r < n) {  // interior: no border clamping
      const float* p = in + i;
      for (std::int64_t j = -r; j <= r; ++j) s += kc[j] * p[j];
    } else {
      for (std::int64_t j = -r; j <= r; ++j) s += kc[j] * in[std::clamp<std::int64_t>(i + j, 0, n - 1)];
    }
    out[i] = s;
  }
}

constexpr std::int64_t kTile = 16;

}  // namespace

void GaussianSmooth(VolumeF32& v, double sigma) {
  if (sigma <= 0 || v.empty()) return;
  const auto k = GaussianKernel(sigma);
  const std::int64_t nx = v.nx(), ny = v.ny(), nz = v.nz();
  float* d = v.data();
#pragma omp parallel
  {
    std::vector<float> a(std::max({nx, ny, nz}) * kTile), b(std::max({nx, ny, nz}));
#pragma omp for schedule(static)
    for (std::int64_t line = 0; line < ny * nz; ++line) {
      std::copy(d + line * nx, d + (line + 1) * nx, a.begin());
      Convolve1d(a.data(), nx, k, d + line * nx);
    }
    // y and z: gather tiles of columns.
    for (int axis = 1; axis <= 2; ++axis) {
      const std::int64_t n = axis == 1 ? ny : nz;
      const std::int64_t stride = axis == 1 ? nx : nx * ny;
      const std::int64_t outer = axis == 1 ? nz : ny;
      const std::int64_t outer_stride = axis == 1 ? nx * ny : nx;
#pragma omp for schedule(static)
      for (std::int64_t o = 0; o < outer; ++o) {
        for (std::int64_t x0 = 0; x0 < nx; x0 += kTile) {
          const std::int64_t nb = std::min(kTile, nx - x0);
          float* base = d + o * outer_stride + x0;
          for (std::int64_t i = 0; i < n; ++i)
            for (std::int64_t c = 0; c < nb; ++c) a[c * n + i] = base[i * stride + c];
          for (std::int64_t c = 0; c < nb; ++c) {
            Convolve1d(a.data() + c * n, n, k, b.data());
            for (std::int64_t i = 0; i < n; ++i) base[i * stride + c] = b[i];
          }
        }
      }
    }
  }
}

namespace {

// Union-find over run indices (path halving, union by smaller index: deterministic).
std::int32_t FindRoot(std::vector<std::int32_t>& parent, std::int32_t a) {
  while (parent[a] != a) {
    parent[a] = parent[parent[a]];
    a = parent[a];
  }
  return a;
}
void Unite(std::vector<std::int32_t>& parent, std::int32_t a, std::int32_t b) {
  a = FindRoot(parent, a);
  b = FindRoot(parent, b);
  if (a == b) return;
  if (a < b) std::swap(a, b);
  parent[a] = b;
}

}  // namespace

std::int64_t FillSmallHoles(Volume<std::uint8_t>& mask, std::int64_t max_voxels,
                            const std::array<bool, 6>& open_faces) {
  if (max_voxels <= 0 || mask.empty()) return 0;
  // Run-length connected components of the zeros (6-connectivity): runs along x, united with the
  // overlapping runs of the row below (y - 1) and of the slice below (z - 1).
  const std::int64_t nx = mask.nx(), ny = mask.ny(), nz = mask.nz(), rows = ny * nz;
  const std::uint8_t* m = mask.data();
  std::vector<std::int64_t> row_start(rows + 1, 0);
#pragma omp parallel for schedule(static)
  for (std::int64_t r = 0; r < rows; ++r) {
    const std::uint8_t* row = m + r * nx;
    std::int64_t count = 0;
    for (std::int64_t x = 0; x < nx; ++x) count += (row[x] == 0 && (x == 0 || row[x - 1] != 0)) ? 1 : 0;
    row_start[r + 1] = count;
  }
  for (std::int64_t r = 0; r < rows; ++r) row_start[r + 1] += row_start[r];
  const std::int64_t num_runs = row_start[rows];
  if (num_runs == 0) return 0;
  if (num_runs >= (1LL << 31)) throw NumericalError("FillSmallHoles: too many pore runs in one slab");
  std::vector<std::int32_t> x0(num_runs), x1(num_runs);
#pragma omp parallel for schedule(static)
  for (std::int64_t r = 0; r < rows; ++r) {
    const std::uint8_t* row = m + r * nx;
    std::int64_t k = row_start[r];
    for (std::int64_t x = 0; x < nx; ++x) {
      if (row[x] != 0 || (x > 0 && row[x - 1] == 0)) continue;
      std::int64_t e = x;
      while (e + 1 < nx && row[e + 1] == 0) ++e;
      x0[k] = static_cast<std::int32_t>(x);
      x1[k] = static_cast<std::int32_t>(e);
      ++k;
    }
  }
  std::vector<std::int32_t> parent(num_runs);
  std::iota(parent.begin(), parent.end(), 0);
  auto unite_rows = [&](std::int64_t ra, std::int64_t rb) {  // overlapping runs of two rows
    std::int64_t i = row_start[ra], j = row_start[rb];
    const std::int64_t ie = row_start[ra + 1], je = row_start[rb + 1];
    while (i < ie && j < je) {
      if (x1[i] < x0[j]) {
        ++i;
      } else if (x1[j] < x0[i]) {
        ++j;
      } else {
        Unite(parent, static_cast<std::int32_t>(i), static_cast<std::int32_t>(j));
        if (x1[i] < x1[j]) ++i; else ++j;
      }
    }
  };
  for (std::int64_t z = 0; z < nz; ++z)
    for (std::int64_t y = 0; y < ny; ++y) {
      const std::int64_t r = y + ny * z;
      if (y > 0) unite_rows(r, r - 1);
      if (z > 0) unite_rows(r, r - ny);
    }
  // Size and openness per root.
  std::vector<std::int64_t> size(num_runs, 0);
  std::vector<std::uint8_t> open(num_runs, 0);
  for (std::int64_t z = 0; z < nz; ++z)
    for (std::int64_t y = 0; y < ny; ++y) {
      const std::int64_t r = y + ny * z;
      const bool row_open = (y == 0 && open_faces[2]) || (y == ny - 1 && open_faces[3]) ||
                            (z == 0 && open_faces[4]) || (z == nz - 1 && open_faces[5]);
      for (std::int64_t k = row_start[r]; k < row_start[r + 1]; ++k) {
        const std::int32_t root = FindRoot(parent, static_cast<std::int32_t>(k));
        size[root] += x1[k] - x0[k] + 1;
        if (row_open || (x0[k] == 0 && open_faces[0]) || (x1[k] == nx - 1 && open_faces[1])) open[root] = 1;
      }
    }
  std::int64_t filled = 0;
  std::uint8_t* w = mask.data();
  for (std::int64_t r = 0; r < rows; ++r)
    for (std::int64_t k = row_start[r]; k < row_start[r + 1]; ++k) {
      const std::int32_t root = FindRoot(parent, static_cast<std::int32_t>(k));
      if (open[root] || size[root] >= max_voxels) continue;
      std::fill(w + r * nx + x0[k], w + r * nx + x1[k] + 1, std::uint8_t{1});
      filled += x1[k] - x0[k] + 1;
    }
  return filled;
}

// Ring profile per group of slices: for each voxel, its grey value less the median of the values on
// its own radial line within +-median_width/2 voxels (nearest voxels at radii r + k along the same
// angle), a high-pass along the radius that keeps a ring (a step or a bump a few voxels wide) and
// flattens the phases; then, per radius bin (half a voxel), the median of those residuals over the bin's
// voxels. Rings are the same at every angle, the structure is not: a sphere's edge crosses a given
// radius at a few angles only, so the median over the angle rejects it. The former profile, the mean
// grey per radius less its running median over radius, read the packing's own radial structure as
// rings: on the bundled sample (rings of 2 % of the contrast, 360 grey) a few tens of particles per
// radius bin gave it ~1,400 grey of structure, and suppressing made the densities 0.003-0.004 and
// the centre RMS 0.015 voxel worse.
void SuppressRings(VolumeF32& v, const RingOptions& options) {
  if (v.empty()) return;
  const std::int64_t nx = v.nx(), ny = v.ny(), nz = v.nz();
  const double cx = options.centre_x_vox >= 0 ? options.centre_x_vox : 0.5 * (nx - 1);
  const double cy = options.centre_y_vox >= 0 ? options.centre_y_vox : 0.5 * (ny - 1);
  const double rmax = std::hypot(std::max(cx, nx - 1 - cx), std::max(cy, ny - 1 - cy));
  // Radius bins of half a voxel: a ring one or two voxels wide is resolved.
  constexpr double kBinsPerVoxel = 2.0;
  const int nbins = static_cast<int>(std::ceil(kBinsPerVoxel * rmax)) + 2;
  const int half = options.median_width_vox / 2;
  std::vector<float> correction(static_cast<std::size_t>(nx * ny));
  // Per (x, y), once: its radius bin and the in-slice offsets of its radial line's samples (-1 where
  // the line leaves the slice): 4 (2 half + 2) bytes a pixel, 168 MB for 2048^2 at the default width.
  const int width = 2 * half + 1;
  std::vector<std::int32_t> bin_of(static_cast<std::size_t>(nx * ny));
  std::vector<std::int32_t> line(static_cast<std::size_t>(nx * ny * width), -1);
#pragma omp parallel for schedule(static)
  for (std::int64_t y = 0; y < ny; ++y)
    for (std::int64_t x = 0; x < nx; ++x) {
      const std::int64_t p = x + nx * y;
      const double dx = x - cx, dy = y - cy, r = std::hypot(dx, dy);
      const double ux = r > 0.5 ? dx / r : 1.0, uy = r > 0.5 ? dy / r : 0.0;
      bin_of[p] = static_cast<std::int32_t>(std::lround(kBinsPerVoxel * r));
      for (int k = -half; k <= half; ++k) {
        if (r + k < 0.0) continue;
        const std::int64_t sx = std::lround(cx + (r + k) * ux), sy = std::lround(cy + (r + k) * uy);
        if (sx >= 0 && sx < nx && sy >= 0 && sy < ny) line[p * width + k + half] = static_cast<std::int32_t>(sx + nx * sy);
      }
    }
  for (std::int64_t z0 = 0; z0 < nz; z0 += options.slices_per_group) {
    const std::int64_t z1 = std::min<std::int64_t>(nz, z0 + options.slices_per_group);
    // Residuals by radius bin, from at most kProfileSlices slices of the group spread evenly (filled
    // per slice, in slice order): the median of a bin needs a few hundred voxels, a slice gives ~3 r
    // of them per bin at radius r, and each residual costs a median of median_width samples.
    constexpr std::int64_t kProfileSlices = 8;
    const std::int64_t step = std::max<std::int64_t>(1, (z1 - z0) / kProfileSlices);
    const std::int64_t used = (z1 - z0 + step - 1) / step;
    std::vector<std::vector<std::vector<float>>> per_slice(static_cast<std::size_t>(used));
#pragma omp parallel for schedule(dynamic, 1)
    for (std::int64_t u = 0; u < used; ++u) {
      const std::int64_t z = z0 + u * step;
      auto& bins = per_slice[u];
      bins.assign(nbins, {});
      const float* s = &v(0, 0, z);
      std::vector<float> w(static_cast<std::size_t>(width));
      for (std::int64_t p = 0; p < nx * ny; ++p) {
        const float g = s[p];
        if (!std::isfinite(g)) continue;
        std::size_t m = 0;
        for (const std::int32_t* q = &line[p * width]; q != &line[p * width] + width; ++q)
          if (*q >= 0 && std::isfinite(s[*q])) w[m++] = s[*q];
        if (m < 3) continue;
        std::nth_element(w.begin(), w.begin() + m / 2, w.begin() + m);
        bins[static_cast<std::size_t>(bin_of[p])].push_back(g - w[m / 2]);
      }
    }
    std::vector<double> ring(nbins, 0.0);
    std::vector<float> all;
    for (int b = 0; b < nbins; ++b) {
      all.clear();
      for (const auto& bins : per_slice) all.insert(all.end(), bins[b].begin(), bins[b].end());
      if (all.size() < 8) continue;
      std::nth_element(all.begin(), all.begin() + all.size() / 2, all.end());
      ring[b] = all[all.size() / 2];
    }
    // The profile at every (x, y) once, then subtracted from each slice of the group.
    for (std::int64_t y = 0; y < ny; ++y)
      for (std::int64_t x = 0; x < nx; ++x) {
        const double r = kBinsPerVoxel * std::hypot(x - cx, y - cy);
        const int b = std::min(nbins - 2, static_cast<int>(r));
        const double t = r - b;
        correction[x + nx * y] = static_cast<float>((1.0 - t) * ring[b] + t * ring[b + 1]);
      }
#pragma omp parallel for schedule(static)
    for (std::int64_t z = z0; z < z1; ++z) {
      float* s = &v(0, 0, z);
      for (std::int64_t p = 0; p < nx * ny; ++p) s[p] -= correction[p];
    }
  }
}

}  // namespace tomosinter
