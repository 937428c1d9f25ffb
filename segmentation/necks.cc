#include "segmentation/necks.h"

#include <algorithm>
#include <cmath>
#include <array>
#include <limits>
#include <map>
#include <unordered_map>

#include "core/measure.h"
#include "core/units.h"
#include "segmentation/refine.h"
#include "segmentation/sampler.h"
#include "segmentation/robust_stats.h"

namespace tomosinter {

namespace {

// Accuracy of the blurred-sphere grey-value model, as a fraction of the contrast: the floor of the
// voxel noise the neck comparison assumes.
constexpr double kModelAccuracy = 0.01;

// 2 ln B at which the connected model is taken (Kass & Raftery 1995: "strong" evidence, posterior
// odds >= 20 with equal priors).
constexpr double kStrongEvidence = 6.0;

// Integer x range [*x0, *x1] (within [lo, hi]) of the voxel row (., y, z) that may hold points of the
// capped cylinder {q : 0 <= (q - p0).n <= len, |q - p0 - ((q - p0).n) n| < r} (|n| = 1): the exact
// interval widened by a voxel either side, so callers keep their exact tests and skip only voxels
// those tests reject (a row of the cylinder's bounding box is up to ~5x longer than its chord).
// False when the row misses the cylinder.
bool CylinderRowSpan(const Vec3& p0, const Vec3& n, double len, double r, double y, double z, std::int64_t lo,
                     std::int64_t hi, std::int64_t* x0, std::int64_t* x1) {
  const double wy = y - p0.y(), wz = z - p0.z();
  const double b = n.y() * wy + n.z() * wz;  // t = n.x X + b with X = x - p0.x
  double a_lo = -std::numeric_limits<double>::infinity(), a_hi = std::numeric_limits<double>::infinity();
  if (std::abs(n.x()) > 1e-12) {
    const double e0 = -b / n.x(), e1 = (len - b) / n.x();
    a_lo = std::min(e0, e1), a_hi = std::max(e0, e1);
  } else if (b < -1e-6 || b > len + 1e-6) {
    return false;
  }
  // rho^2 = |w|^2 - t^2 = A X^2 + B X + (wy^2 + wz^2 - b^2) < r^2.
  const double qa = 1.0 - n.x() * n.x(), qb = -2.0 * n.x() * b, qc = wy * wy + wz * wz - b * b - r * r;
  if (qa > 1e-9) {
    const double disc = qb * qb - 4.0 * qa * qc;
    if (disc < 0.0) return false;
    const double sq = std::sqrt(disc);
    a_lo = std::max(a_lo, (-qb - sq) / (2.0 * qa));
    a_hi = std::min(a_hi, (-qb + sq) / (2.0 * qa));
  }  // else: axis along x, rho constant along the row (the caller's test decides)
  if (!(a_lo <= a_hi)) return false;
  *x0 = std::max<double>(static_cast<double>(lo), std::floor(p0.x() + a_lo) - 1.0);
  *x1 = std::min<double>(static_cast<double>(hi), std::ceil(p0.x() + a_hi) + 1.0);
  return *x0 <= *x1;
}

// Blurred edge Phi(t / sigma) of a solid at depth t (> 0 inside), tabulated (step 1/32 voxel,
// linear; 0 and 1 beyond 5 sigma).
class EdgeTable {
 public:
  explicit EdgeTable(double sigma) : t0_(-5.0 * sigma) {
    const int n = static_cast<int>(std::ceil(10.0 * sigma / kStep)) + 2;
    f_.resize(n);
    for (int k = 0; k < n; ++k) f_[k] = 0.5 * std::erfc(-(t0_ + k * kStep) / (std::sqrt(2.0) * sigma));
  }
  double At(double t) const {
    const double x = (t - t0_) / kStep;
    if (x <= 0.0) return 0.0;
    const auto k = static_cast<std::size_t>(x);
    if (k + 1 >= f_.size()) return 1.0;
    return f_[k] + (x - static_cast<double>(k)) * (f_[k + 1] - f_[k]);
  }

 private:
  static constexpr double kStep = 1.0 / 32.0;
  double t0_;
  std::vector<double> f_;
};

// A ring read from less than this share of its circumference (the rest outside the volume) ends
// its bin's cylinder: the ring mean of a small arc is noisy and leans on the axisymmetry.
constexpr double kMinRingCoverage = 0.25;

// Cuts each axial bin's cylinder (keep[k] rings of width `ring` about the link c + t n, bin k
// centred at t = z_lo + (k + 0.5) bin) at its first ring whose mid-radius circle lies less than
// kMinRingCoverage inside the volume's voxel extent [-0.5, ext + 0.5] per axis.
void CutRingsAtTheFaces(const Vec3& c, const Vec3& n, double z_lo, double bin, double ring,
                        const std::array<double, 3>& ext, std::vector<int>* keep) {
  const Vec3 helper = std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 u = n.cross(helper).normalized(), w = n.cross(u);
  constexpr int kAngles = 64;
  for (std::size_t k = 0; k < keep->size(); ++k) {
    const Vec3 centre = c + (z_lo + (static_cast<double>(k) + 0.5) * bin) * n;
    for (int r = 0; r < (*keep)[k]; ++r) {
      const double rm = (r + 0.5) * ring;
      int in = 0;
      for (int m = 0; m < kAngles; ++m) {
        const double phi = 2.0 * kPi * (m + 0.5) / kAngles;
        const Vec3 q = centre + rm * (std::cos(phi) * u + std::sin(phi) * w);
        bool ok = true;
        for (int ax = 0; ax < 3 && ok; ++ax) ok = q[ax] >= -0.5 && q[ax] <= ext[ax] + 0.5;
        in += ok ? 1 : 0;
      }
      if (in < kMinRingCoverage * kAngles) {
        (*keep)[k] = r;
        break;
      }
    }
  }
}

}  // namespace

namespace {

double RobustScale(std::vector<double>& x) {
  if (x.size() < 20) return 0.0;
  const auto mid = x.begin() + static_cast<std::ptrdiff_t>(x.size() / 2);
  std::nth_element(x.begin(), mid, x.end());
  const double med = *mid;
  for (auto& y : x) y = std::abs(y - med);
  std::nth_element(x.begin(), mid, x.end());
  return 1.4826 * *mid;
}

}  // namespace

template <typename T>
NoiseLevels EstimateNoise(const Volume<T>& v, const std::vector<SphereVox>& spheres, const GreyLevels& levels,
                          double sigma) {
  const Sampler<T> sampler(v, levels, false);
  const std::vector<Vec3> dirs = FibonacciDirections(96);
  std::vector<double> solid, pore;
  const double u0 = 3.0 * sigma + 1.0;
  const std::size_t n = std::min<std::size_t>(spheres.size(), 300);
  for (std::size_t k = 0; k < n; ++k) {
    const SphereVox& sp = spheres[k];
    std::vector<std::size_t> near;
    for (std::size_t j = 0; j < spheres.size(); ++j)
      if (j != k && (spheres[j].centre_vox - sp.centre_vox).norm() < sp.radius_vox + spheres[j].radius_vox + 2.0 * u0 + 4.0)
        near.push_back(j);
    for (const Vec3& dir : dirs)
      for (int step = 0; step < 3; ++step)
        for (const int side : {-1, 1}) {
          const double r = sp.radius_vox + side * (u0 + step);
          if (r < 1.0) continue;
          const Vec3 q = (sp.centre_vox + r * dir).array().round();
          if ((q.array() < 0).any() || q.x() > v.nx() - 1 || q.y() > v.ny() - 1 || q.z() > v.nz() - 1) continue;
          bool skip = false;
          for (std::size_t j : near)
            if ((q - spheres[j].centre_vox).norm() < spheres[j].radius_vox + u0) skip = true;
          if (skip) continue;
          const double f = sampler.Voxel(static_cast<std::int64_t>(q.x()), static_cast<std::int64_t>(q.y()),
                                         static_cast<std::int64_t>(q.z()));
          (side < 0 ? solid : pore).push_back(f);
        }
  }
  NoiseLevels out;
  out.solid = RobustScale(solid);
  out.pore = RobustScale(pore);
  return out;
}

template NoiseLevels EstimateNoise(const Volume<std::uint8_t>&, const std::vector<SphereVox>&, const GreyLevels&, double);
template NoiseLevels EstimateNoise(const Volume<std::uint16_t>&, const std::vector<SphereVox>&, const GreyLevels&, double);
template NoiseLevels EstimateNoise(const Volume<float>&, const std::vector<SphereVox>&, const GreyLevels&, double);

namespace {
// Whether solid lies 6 voxels out from the surface of `sp` along the ray through q (the mean of the
// 2 x 2 x 2 voxels about that point beyond the levels' threshold): a particle no listed sphere
// explains (cut by a face and not fitted) touching this one there, whose blurred edge would
// otherwise lift the outer profile. Near a contact the neighbour's surface bends away from this
// one's as rho^2 / 2R, so the probe flags the directions within ~sqrt(12 R) voxels of it. False (no
// information) where the probe leaves the volume.
template <typename T>
bool BesideUnexplainedSolid(const Volume<T>& v, const GreyLevels& levels, const SphereVox& sp, const Vec3& q) {
  const Vec3 d = q - sp.centre_vox;
  const double n = d.norm();
  if (!(n > 0.0)) return false;
  const Vec3 p = sp.centre_vox + d * ((sp.radius_vox + 6.0) / n);
  const double g = BlockMean2(v, static_cast<std::int64_t>(std::floor(p.x())), static_cast<std::int64_t>(std::floor(p.y())),
                              static_cast<std::int64_t>(std::floor(p.z())));
  return (g - levels.pore) / (levels.solid - levels.pore) > 0.5;  // false for NaN
}
}  // namespace

template <typename T>
double EstimateDataSigma(const Volume<T>& v, const std::vector<SphereVox>& spheres, const GreyLevels& levels,
                         double fallback) {
  const Sampler<T> sampler(v, levels, false);
  constexpr int kBins = 81;  // u in [-4, 4], step 0.1
  const std::size_t n = std::min<std::size_t>(spheres.size(), 300);
  // Per-sphere bins, summed in index order afterwards (thread-count independent).
  std::vector<std::array<double, kBins>> sum_of(n), count_of(n);
#pragma omp parallel for schedule(dynamic, 4)
  for (std::size_t k = 0; k < n; ++k) {
    const SphereVox& sp = spheres[k];
    std::array<double, kBins>& sum = sum_of[k];
    std::array<double, kBins>& count = count_of[k];
    sum.fill(0.0);
    count.fill(0.0);
    const double r_out = sp.radius_vox + 4.0;
    const Vec3 lo = (sp.centre_vox.array() - r_out).ceil(), hi = (sp.centre_vox.array() + r_out).floor();
    if ((lo.array() < 0).any() || hi.x() > v.nx() - 1 || hi.y() > v.ny() - 1 || hi.z() > v.nz() - 1) continue;
    // Voxels within 4 voxels of a neighbour's surface (necks, neighbouring edges) are skipped.
    std::vector<std::size_t> near;
    for (std::size_t j = 0; j < spheres.size(); ++j)
      if (j != k && (spheres[j].centre_vox - sp.centre_vox).norm() < sp.radius_vox + spheres[j].radius_vox + 8.0)
        near.push_back(j);
    // Only the shell u in [-4.05, 4.05) falls into a bin: each row is visited from its outer edge to
    // the inner radius and from the inner radius to the outer edge (a voxel of margin each).
    const double r_in = std::max(0.0, sp.radius_vox - 4.1), r_sh = sp.radius_vox + 4.1;
    const auto x_min = static_cast<std::int64_t>(lo.x()), x_max = static_cast<std::int64_t>(hi.x());
    std::vector<std::size_t> row_near;  // the neighbours whose skip zone reaches this row
    for (std::int64_t z = static_cast<std::int64_t>(lo.z()); z <= static_cast<std::int64_t>(hi.z()); ++z)
      for (std::int64_t y = static_cast<std::int64_t>(lo.y()); y <= static_cast<std::int64_t>(hi.y()); ++y) {
        const double rho2 = (y - sp.centre_vox.y()) * (y - sp.centre_vox.y()) + (z - sp.centre_vox.z()) * (z - sp.centre_vox.z());
        if (rho2 >= r_sh * r_sh) continue;
        const double w_out = std::sqrt(r_sh * r_sh - rho2);
        const double w_in = rho2 < r_in * r_in ? std::sqrt(r_in * r_in - rho2) : -1.0;
        const std::int64_t xo0 = std::max(x_min, static_cast<std::int64_t>(std::floor(sp.centre_vox.x() - w_out)) - 1);
        const std::int64_t xo1 = std::min(x_max, static_cast<std::int64_t>(std::ceil(sp.centre_vox.x() + w_out)) + 1);
        const std::int64_t xi0 = w_in > 1.0 ? static_cast<std::int64_t>(std::ceil(sp.centre_vox.x() - w_in)) + 1 : xo1 + 1;
        const std::int64_t xi1 = w_in > 1.0 ? static_cast<std::int64_t>(std::floor(sp.centre_vox.x() + w_in)) - 1 : xo1;
        row_near.clear();
        for (std::size_t j : near) {
          const Vec3& cj = spheres[j].centre_vox;
          const double rj = spheres[j].radius_vox + 4.0 + 1e-9;
          if ((y - cj.y()) * (y - cj.y()) + (z - cj.z()) * (z - cj.z()) < rj * rj) row_near.push_back(j);
        }
        for (std::int64_t x = xo0; x <= xo1; ++x) {
          if (x >= xi0 && x <= xi1) {  // inside the inner radius: no bin
            x = xi1;
            continue;
          }
          const Vec3 q(x, y, z);
          const double u = (q - sp.centre_vox).norm() - sp.radius_vox;
          const int b = static_cast<int>(std::lround((u + 4.0) * 10.0));
          if (b < 0 || b >= kBins) continue;
          bool skip = false;
          for (std::size_t j : row_near)
            if ((q - spheres[j].centre_vox).norm() < spheres[j].radius_vox + 4.0) {
              skip = true;
              break;
            }
          if (skip) continue;
          if (u > 0.0 && BesideUnexplainedSolid(v, levels, sp, q)) continue;
          sum[b] += sampler.Voxel(x, y, z);
          count[b] += 1.0;
        }
      }
  }
  // Per bin, the median over the spheres of their own bin means, not the pooled mean: solid that no
  // fitted sphere explains (a particle cut by a face and not fitted, touching an interior one) lifts
  // the outer bins of the few spheres beside it where the outward probe above misses it, and in a
  // dense packing the pooled profile rose again beyond u = 2 (to 0.14 at u = 4 on an independent
  // 128^3 phantom at density 0.67, before the probe), which the erf fit read as a sharper edge
  // (0.946 voxel for 1.041). A median of per-sphere means is unbiased for symmetric noise. Bins are
  // used where at least 5 spheres have 3 voxels or more.
  std::vector<double> us, fs, means;
  for (int b = 0; b < kBins; ++b) {
    means.clear();
    for (std::size_t k = 0; k < n; ++k)
      if (count_of[k][b] >= 3.0) means.push_back(sum_of[k][b] / count_of[k][b]);
    if (means.size() < 5) continue;
    us.push_back(-4.0 + 0.1 * b);
    fs.push_back(Median(means));
  }
  return FitErfWidth(us, fs, fallback);
}

template double EstimateDataSigma(const Volume<std::uint8_t>&, const std::vector<SphereVox>&, const GreyLevels&, double);
template double EstimateDataSigma(const Volume<std::uint16_t>&, const std::vector<SphereVox>&, const GreyLevels&, double);
template double EstimateDataSigma(const Volume<float>&, const std::vector<SphereVox>&, const GreyLevels&, double);

void SmoothLocalLevels(std::vector<SphereVox>* spheres, const GreyLevels& levels, const Shape3& shape) {
  constexpr std::size_t kMinSpheres = 30;
  constexpr double kTrendF = 8.0;
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < spheres->size(); ++i)
    if (std::isfinite((*spheres)[i].pore_grey) && std::isfinite((*spheres)[i].solid_grey)) idx.push_back(i);
  auto clear = [&] {
    for (auto& s : *spheres) s.pore_grey = s.solid_grey = std::numeric_limits<double>::quiet_NaN();
  };
  if (idx.size() < kMinSpheres) return clear();
  // Quadratic basis in coordinates scaled to [-1, 1] over the volume.
  auto basis = [&](const Vec3& c) {
    const double x = 2.0 * c.x() / std::max<std::int64_t>(1, shape.nx) - 1.0,
                 y = 2.0 * c.y() / std::max<std::int64_t>(1, shape.ny) - 1.0,
                 z = 2.0 * c.z() / std::max<std::int64_t>(1, shape.nz) - 1.0;
    Eigen::Matrix<double, 10, 1> b;
    b << 1.0, x, y, z, x * x, y * y, z * z, x * y, y * z, z * x;
    return b;
  };
  // Fits values v (one per idx) with the robust refit; returns the trend at every sphere and, in
  // *f_stat, the F statistic of the quadratic against a constant over the spheres kept.
  auto trend = [&](const std::vector<double>& val, double* f_stat) {
    std::vector<char> use(idx.size(), 1);
    Eigen::Matrix<double, 10, 1> coef = Eigen::Matrix<double, 10, 1>::Zero();
    for (int pass = 0; pass < 2; ++pass) {
      Eigen::Matrix<double, 10, 10> ata = Eigen::Matrix<double, 10, 10>::Zero();
      Eigen::Matrix<double, 10, 1> atb = Eigen::Matrix<double, 10, 1>::Zero();
      for (std::size_t k = 0; k < idx.size(); ++k) {
        if (!use[k]) continue;
        const auto b = basis((*spheres)[idx[k]].centre_vox);
        ata += b * b.transpose();
        atb += b * val[k];
      }
      // A little ridge keeps terms the spheres' spread does not constrain (a flat layer) at zero.
      ata.diagonal().tail<9>().array() += 1e-6 * ata(0, 0);
      coef = ata.ldlt().solve(atb);
      if (pass == 1) {
        double rss1 = 0.0, rss0 = 0.0, mean = 0.0;
        std::size_t m = 0;
        for (std::size_t k = 0; k < idx.size(); ++k)
          if (use[k]) mean += val[k], ++m;
        mean /= static_cast<double>(std::max<std::size_t>(1, m));
        for (std::size_t k = 0; k < idx.size(); ++k) {
          if (!use[k]) continue;
          rss1 += std::pow(val[k] - basis((*spheres)[idx[k]].centre_vox).dot(coef), 2);
          rss0 += std::pow(val[k] - mean, 2);
        }
        *f_stat = m > 20 && rss1 > 0 ? ((rss0 - rss1) / 9.0) / (rss1 / static_cast<double>(m - 10)) : 0.0;
        break;
      }
      std::vector<double> res(idx.size());
      for (std::size_t k = 0; k < idx.size(); ++k) res[k] = std::abs(val[k] - basis((*spheres)[idx[k]].centre_vox).dot(coef));
      const double cut = 3.0 * 1.4826 * Median(res);
      for (std::size_t k = 0; k < idx.size(); ++k) use[k] = res[k] <= cut;
    }
    std::vector<double> out(spheres->size());
    for (std::size_t i = 0; i < spheres->size(); ++i) out[i] = basis((*spheres)[i].centre_vox).dot(coef);
    return out;
  };
  std::vector<double> pore(idx.size()), contrast(idx.size());
  for (std::size_t k = 0; k < idx.size(); ++k) {
    const SphereVox& s = (*spheres)[idx[k]];
    pore[k] = s.pore_grey;
    contrast[k] = s.solid_grey - s.pore_grey;
  }
  double f_pore = 0.0, f_contrast = 0.0;
  const std::vector<double> pore_t = trend(pore, &f_pore), contrast_t = trend(contrast, &f_contrast);
  // A trend only where the data demand one: F >= kTrendF. Scans without cupping read F = 0.4-4
  // (above the pure-noise ~1: the levels of spheres cut by the faces differ a little), 10 % cupping
  // 160 (the contrast). Fitted on every scan, the quadratic's noise cost the bundled sample (96
  // spheres a scan, no cupping) a neck and our 63 cases 5.
  if (std::max(f_pore, f_contrast) < kTrendF) return clear();
  double pore_mean = 0.0, contrast_mean = 0.0;
  for (std::size_t k = 0; k < idx.size(); ++k) pore_mean += pore_t[idx[k]], contrast_mean += contrast_t[idx[k]];
  pore_mean /= static_cast<double>(idx.size());
  contrast_mean /= static_cast<double>(idx.size());
  const double c_scan = levels.solid - levels.pore;
  if (!(contrast_mean / c_scan > 0.3)) return clear();
  for (std::size_t i = 0; i < spheres->size(); ++i) {
    SphereVox& s = (*spheres)[i];
    s.pore_grey = levels.pore + (pore_t[i] - pore_mean);
    s.solid_grey = s.pore_grey + c_scan * contrast_t[i] / contrast_mean;
  }
}

namespace {

// The scan's sampler with a pair's own levels: fraction' = gain fraction + shift.
template <typename T>
class PairSampler {
 public:
  PairSampler(const Sampler<T>& s, double gain, double shift) : s_(s), gain_(gain), shift_(shift) {}
  bool Inside(const Vec3& p) const { return s_.Inside(p); }
  double At(const Vec3& p) const { return gain_ * s_.At(p) + shift_; }
  double Voxel(std::int64_t x, std::int64_t y, std::int64_t z) const { return gain_ * s_.Voxel(x, y, z) + shift_; }

 private:
  const Sampler<T>& s_;
  double gain_, shift_;
};

}  // namespace

template <typename T>
std::vector<PairContact> MeasureContacts(const Volume<T>& v, const std::vector<SphereVox>& spheres,
                                         const GreyLevels& levels, double sigma, const ContactOptions& o,
                                         double* fillet_share) {
  o.Check();
  if (fillet_share) *fillet_share = std::numeric_limits<double>::quiet_NaN();
  std::vector<PairContact> out;
  if (spheres.size() < 2) return out;
  double rmax = 0.0;
  for (const auto& s : spheres) rmax = std::max(rmax, s.radius_vox);
  const double cell = 2.0 * rmax + o.search_gap_vox;
  auto key = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    return (x & 0x1FFFFF) | ((y & 0x1FFFFF) << 21) | ((z & 0x1FFFFF) << 42);
  };
  auto cell_of = [&](const Vec3& p) { return (p / cell).array().floor().cast<std::int64_t>().eval(); };
  std::unordered_map<std::int64_t, std::vector<std::int64_t>> grid;
  for (std::size_t i = 0; i < spheres.size(); ++i) {
    const auto c = cell_of(spheres[i].centre_vox);
    grid[key(c(0), c(1), c(2))].push_back(static_cast<std::int64_t>(i));
  }
  std::vector<std::pair<std::int64_t, std::int64_t>> pairs;
  for (std::size_t i = 0; i < spheres.size(); ++i) {
    const auto c = cell_of(spheres[i].centre_vox);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          auto it = grid.find(key(c(0) + dx, c(1) + dy, c(2) + dz));
          if (it == grid.end()) continue;
          for (std::int64_t j : it->second) {
            if (j <= static_cast<std::int64_t>(i)) continue;
            const double d = (spheres[j].centre_vox - spheres[i].centre_vox).norm();
            if (d - spheres[i].radius_vox - spheres[j].radius_vox < o.search_gap_vox)
              pairs.emplace_back(static_cast<std::int64_t>(i), j);
          }
        }
  }
  std::sort(pairs.begin(), pairs.end());
  const Sampler<T> global(v, levels, false);
  std::vector<PairContact> measured(pairs.size());
  // In-disc mass tables, one per (quantised) disc radius, built on first use per thread.
  constexpr double kTableStep = 0.05;
  const double r_table_max = rmax + 1.0;
  const double s = std::max(sigma, 0.2);
  constexpr double kBin = 1.0;  // axial bin width (voxels)
  // Voxel noise of the data (fraction units) for the bins' variances; when it cannot be measured (no
  // sphere with voxels clear of its neighbours) the histogram's peak widths, else SNR 10.
  NoiseLevels noise = EstimateNoise(v, spheres, levels, s);
  const double contrast = std::abs(levels.solid - levels.pore);
  if (!(noise.solid > 0.0)) noise.solid = levels.solid_sigma > 0 && contrast > 0 ? levels.solid_sigma / contrast : 0.1;
  if (!(noise.pore > 0.0)) noise.pore = levels.pore_sigma > 0 && contrast > 0 ? levels.pore_sigma / contrast : noise.solid;
  // Floored at 1 % of the contrast, the accuracy of the blurred-sphere model the areas are compared
  // with (as the voxel fit's scale): in noise-free or very clean data the voxel noise is the grey
  // levels' quantisation, and the model's own mismatch then reads as strong evidence (the noise-free
  // render of the bundled sample confirmed necks of a = 0.7-0.8 voxel across gaps of 0.07-1 voxel).
  noise.solid = std::max(noise.solid, kModelAccuracy);
  noise.pore = std::max(noise.pore, kModelAccuracy);
  const double noise_s2_scan = noise.solid * noise.solid, noise_p2_scan = noise.pore * noise.pore;
  const EdgeTable edge(s);
#pragma omp parallel
  {
  std::map<int, std::vector<double>> tables;
  auto TableFor = [&](double disc, double r_max) -> const std::vector<double>& {
    const int key = static_cast<int>(std::lround(disc * 4.0));
    auto it = tables.find(key);
    if (it == tables.end()) it = tables.emplace(key, DiscBlurTable(disc, s, r_max, kTableStep)).first;
    return it->second;
  };
#pragma omp for schedule(dynamic, 8)
  for (std::size_t p = 0; p < pairs.size(); ++p) {
    const auto [i, j] = pairs[p];
    const SphereVox& a = spheres[i];
    const SphereVox& b = spheres[j];
    PairContact pc;
    pc.i = i;
    pc.j = j;
    // The pair's own grey levels: the mean of the two spheres' levels (the smooth trend of their
    // voxel fits' levels, SmoothLocalLevels; NaN where no trend is fitted), so that a contrast
    // varying across the scan (beam hardening: cupping) does not read as missing or extra solid. Before 2026-12-23 the scan's levels: with the contrast 10 % lower on the
    // axis (independent phantom, --cupping 0.1) 42 necks of a >= 1.5 were ambiguous, Z_in 5.27 for
    // 6.30. The scan's levels where a sphere has none (not voxel-fitted) or the local contrast is
    // implausible (under 0.3 of the scan's or of the other sign).
    double gain = 1.0, shift = 0.0;
    {
      const double c_scan = levels.solid - levels.pore;
      const double pore_l = 0.5 * (a.pore_grey + b.pore_grey), c_l = 0.5 * (a.solid_grey + b.solid_grey) - pore_l;
      if (std::isfinite(pore_l) && std::isfinite(c_l) && c_l / c_scan > 0.3) {
        gain = c_scan / c_l;
        shift = (levels.pore - pore_l) / c_l;
      }
    }
    const PairSampler<T> sampler(global, gain, shift);
    const double noise_s2 = noise_s2_scan * gain * gain, noise_p2 = noise_p2_scan * gain * gain;
    const Vec3 axis = b.centre_vox - a.centre_vox;
    const double d = axis.norm();
    const Vec3 n = axis / d;
    pc.overlap_vox = a.radius_vox + b.radius_vox - d;
    const double gap = -pc.overlap_vox;
    const double x_plane = std::clamp((d * d + a.radius_vox * a.radius_vox - b.radius_vox * b.radius_vox) / (2.0 * d),
                                      0.2 * d, 0.8 * d);
    // Link profile between the surfaces.
    double link_min = 1.0;
    bool inside = true;
    const double t0 = std::max(0.0, a.radius_vox - 2.0 * s), t1 = std::min(d, d - b.radius_vox + 2.0 * s);
    // Near a face the link may leave the volume away from the plane: samples outside are skipped,
    // but the link within s + 1 of the plane must be inside.
    const double plane_reach = s + 1.0;
    for (double t = t0; t <= t1 + 1e-9; t += 0.25) {
      const Vec3 q = a.centre_vox + t * n;
      if (!sampler.Inside(q)) {
        if (std::abs(t - x_plane) <= plane_reach) {
          inside = false;
          break;
        }
        continue;
      }
      link_min = std::min(link_min, sampler.At(q));
    }
    pc.link_min_fraction = link_min;
    // Axial bins of the voxels inside the cylinder (radius disc) about the link, around the plane.
    const double half_len = 3.0 * s + 2.0;
    const int nbins = static_cast<int>(std::ceil(2.0 * half_len / kBin));
    const double z_lo = x_plane - 0.5 * nbins * kBin;
    const Vec3 p0 = a.centre_vox + z_lo * n, p1 = a.centre_vox + (z_lo + nbins * kBin) * n;
    // Cylinder radius 0.75 min(R). Near a face the rings are read from their part inside the volume
    // (the pair's solid is axisymmetric about the link). Axial bins whose stretch of the axis leaves
    // the volume are left out; those within s + 1 of the plane must be inside. Before 2026-12-22 the
    // whole axial range had to be: on independent 128^3 renders 20 of the 21 necks of a >= 1.5 missed
    // at PSF 1.5, SNR 10 were pairs with a sphere cut by a face whose axis left the volume 3-6
    // voxels from the plane (counted as contacts, their necks unmeasured).
    double face = std::numeric_limits<double>::infinity();
    const std::array<double, 3> ext{static_cast<double>(v.nx() - 1), static_cast<double>(v.ny() - 1),
                                    static_cast<double>(v.nz() - 1)};
    std::vector<char> bin_in(nbins, 1);
    for (int k = 0; k < nbins; ++k) {
      double f_k = std::numeric_limits<double>::infinity();
      for (const Vec3& e : {Vec3(a.centre_vox + (z_lo + k * kBin) * n), Vec3(a.centre_vox + (z_lo + (k + 1) * kBin) * n)})
        for (int ax = 0; ax < 3; ++ax) f_k = std::min({f_k, e[ax], ext[ax] - e[ax]});
      if (f_k < 0.0) {
        bin_in[k] = 0;
        if (std::abs(z_lo + (k + 0.5) * kBin - x_plane) <= plane_reach) inside = false;
      } else {
        face = std::min(face, f_k);
      }
    }
    // Voxels within 2.5 sigma + 0.5 of any other sphere are masked out: a common neighbour reaching
    // into the cylinder would read as neck material (false necks between near-touching pairs). The
    // pair's solid is axisymmetric, so each axial bin's area is the sum over rings (width kRing) of
    // the ring's unmasked mean times the ring's exact area, out to the bin's first empty ring (the
    // model then uses that bin's own cylinder radius).
    const double pad = 2.5 * s + 0.5, len = nbins * kBin;
    std::vector<std::int64_t> others;
    {
      const Vec3 mid = 0.5 * (p0 + p1);
      const double reach = rmax + 0.75 * std::min(a.radius_vox, b.radius_vox) + 0.5 * len + pad;
      const int span = static_cast<int>(std::ceil(reach / cell));
      const auto cm = cell_of(mid);
      const double disc0 = 0.75 * std::min(a.radius_vox, b.radius_vox);
      for (int dz = -span; dz <= span; ++dz)
        for (int dy = -span; dy <= span; ++dy)
          for (int dx = -span; dx <= span; ++dx) {
            auto it = grid.find(key(cm(0) + dx, cm(1) + dy, cm(2) + dz));
            if (it == grid.end()) continue;
            for (std::int64_t k : it->second) {
              if (k == i || k == j) continue;
              const Vec3 w = spheres[k].centre_vox - p0;
              const double u = std::clamp(w.dot(n), 0.0, len);
              if ((w - u * n).norm() - spheres[k].radius_vox - pad < disc0) others.push_back(k);
            }
          }
    }
    constexpr double kRing = 0.5, kBorrow = 1.0;
    const double disc = std::floor(0.75 * std::min(a.radius_vox, b.radius_vox) / kRing) * kRing;
    if (disc < 2.5) inside = false;
    const int nrings = std::max(1, static_cast<int>(std::lround(disc / kRing)));
    std::vector<double> fsum(nbins * nrings, 0.0), fcount(nbins * nrings, 0.0);
    std::vector<double> tsum(nbins * nrings, 0.0), t2sum(nbins * nrings, 0.0);  // voxel positions
    std::vector<int> keep(nbins, nrings);
    for (int k = 0; k < nbins; ++k)
      if (!bin_in[k]) keep[k] = 0;
    if (inside && disc > face) CutRingsAtTheFaces(a.centre_vox, n, z_lo, kBin, kRing, ext, &keep);
    const Vec3 box_lo = (p0.cwiseMin(p1).array() - disc).max(0.0),
               box_hi = (p0.cwiseMax(p1).array() + disc).min(Eigen::Array3d(ext[0], ext[1], ext[2]));
    // Marker holes (and other pores) inside the pair's spheres: voxels at least kHoleMinDepth inside
    // a fitted sphere that read 0.1 below the two blurred spheres' model Phi(depth / sigma) and whose
    // 3x3x3 mean reads 0.2 below the model's (4 noise sigmas of the mean even at SNR 5). A neck only
    // adds solid to that model, so a deficit is never the neck. The model has no holes, so voxels
    // within 2 sigma + 0.5 of one are left out (the blur of a hole reaches ~2 % of the contrast there;
    // a wider mask cut the bins near the plane): a hole in a cap read as missing solid and hid small
    // necks (2 holes per sphere in the bundled sample put one in ~1/4 of the cylinders). The test
    // reaches up to the surface because a hole drilled ~20 degrees off the link opens beside the neck:
    // sought only sigma + 1.5 deep, its mouth and blur stayed unmasked and read as a smaller neck
    // (bundled sample scan 0 without noise: neck RMS 0.37 voxel, bias -0.15; from 0.5 voxel deep,
    // 0.18-0.21 and -0.03).
    std::vector<Vec3> holes;
    constexpr double kHoleMinDepth = 0.5;
    const double hole_reach2 = std::pow(2.0 * s + 0.5, 2);
    auto pair_depth = [&](const Vec3& q) {
      return std::max(a.radius_vox - (q - a.centre_vox).norm(), b.radius_vox - (q - b.centre_vox).norm());
    };
    auto pair_model = [&](double depth) { return edge.At(depth); };
    // 3x3x3 means (clipped at the volume) of the data and of the two spheres' model.
    auto box_deficit = [&](std::int64_t x, std::int64_t y, std::int64_t z) {
      double sum = 0.0;
      int cnt = 0;
      for (std::int64_t dz = std::max<std::int64_t>(0, z - 1); dz <= std::min<std::int64_t>(v.nz() - 1, z + 1); ++dz)
        for (std::int64_t dy = std::max<std::int64_t>(0, y - 1); dy <= std::min<std::int64_t>(v.ny() - 1, y + 1); ++dy)
          for (std::int64_t dx = std::max<std::int64_t>(0, x - 1); dx <= std::min<std::int64_t>(v.nx() - 1, x + 1); ++dx)
            sum += pair_model(pair_depth(Vec3(dx, dy, dz))) - sampler.Voxel(dx, dy, dz), ++cnt;
      return sum / cnt;
    };
    // Holes are sought only where they can mask a cylinder voxel: within the cylinder widened by
    // their reach (radius and both ends).
    const double hole_reach = std::sqrt(hole_reach2);
    const std::int64_t bx_lo = static_cast<std::int64_t>(std::ceil(box_lo.x())), bx_hi = static_cast<std::int64_t>(box_hi.x());
    if (inside) {
      // The widened cylinder's bounding box (radius disc + reach, ends moved out by reach): the
      // cylinder's own box missed holes up to a reach beyond it.
      const Vec3 h_lo = (p0.cwiseMin(p1).array() - disc - 2.0 * hole_reach).max(0.0),
                 h_hi = (p0.cwiseMax(p1).array() + disc + 2.0 * hole_reach).min(Eigen::Array3d(ext[0], ext[1], ext[2]));
      const std::int64_t hx_lo = static_cast<std::int64_t>(std::ceil(h_lo.x())), hx_hi = static_cast<std::int64_t>(h_hi.x());
      for (std::int64_t z = static_cast<std::int64_t>(std::ceil(h_lo.z())); z <= static_cast<std::int64_t>(h_hi.z()); ++z)
        for (std::int64_t y = static_cast<std::int64_t>(std::ceil(h_lo.y())); y <= static_cast<std::int64_t>(h_hi.y()); ++y) {
          std::int64_t xa = 0, xb = -1;
          if (!CylinderRowSpan(p0 - hole_reach * n, n, len + 2.0 * hole_reach, disc + hole_reach, y, z, hx_lo, hx_hi, &xa, &xb))
            continue;
          for (std::int64_t x = xa; x <= xb; ++x) {
            const Vec3 q(x, y, z);
            const double f = sampler.Voxel(x, y, z);
            if (f >= 0.9) continue;  // the model is at most 1
            const double depth = pair_depth(q);
            if (depth < kHoleMinDepth || f >= pair_model(depth) - 0.1) continue;
            if (box_deficit(x, y, z) > 0.2) holes.push_back(q);
          }
        }
    }
    if (inside) {
      for (std::int64_t z = static_cast<std::int64_t>(std::ceil(box_lo.z())); z <= static_cast<std::int64_t>(box_hi.z()); ++z)
        for (std::int64_t y = static_cast<std::int64_t>(std::ceil(box_lo.y())); y <= static_cast<std::int64_t>(box_hi.y()); ++y) {
          std::int64_t xa = 0, xb = -1;
          if (!CylinderRowSpan(p0, n, len, disc, y, z, bx_lo, bx_hi, &xa, &xb)) continue;
          for (std::int64_t x = xa; x <= xb; ++x) {
            const Vec3 q = Vec3(x, y, z) - a.centre_vox;
            const double t = q.dot(n);
            const int k = static_cast<int>(std::floor((t - z_lo) / kBin));
            if (k < 0 || k >= nbins) continue;
            const double rho2 = q.squaredNorm() - t * t;
            if (rho2 >= disc * disc) continue;
            bool masked = false;
            for (const Vec3& h : holes)
              if ((Vec3(x, y, z) - h).squaredNorm() < hole_reach2) {
                masked = true;
                break;
              }
            for (std::int64_t o3 : others) {
              const double reach = spheres[o3].radius_vox + pad;
              if ((Vec3(x, y, z) - spheres[o3].centre_vox).squaredNorm() < reach * reach) {
                masked = true;
                break;
              }
            }
            if (masked) continue;
            const int ring = std::min(nrings - 1, static_cast<int>(std::sqrt(std::max(0.0, rho2)) / kRing));
            fsum[k * nrings + ring] += sampler.Voxel(x, y, z);
            fcount[k * nrings + ring] += 1.0;
            tsum[k * nrings + ring] += t;
            t2sum[k * nrings + ring] += t * t;
          }
        }
      // Fill empty rings near the axis (few voxels there) from the nearest filled ring within
      // kBorrow; else the bin's cylinder is cut inside the empty ring.
      for (int k = 0; k < nbins; ++k)
        for (int r = 0; r < keep[k]; ++r) {
          if (fcount[k * nrings + r] > 0) continue;
          int src = -1;
          for (int dr = 1; r * kRing < kBorrow && dr <= static_cast<int>(kBorrow / kRing) && src < 0; ++dr)
            for (int cand : {r - dr, r + dr})
              if (src < 0 && cand >= 0 && cand < nrings && fcount[k * nrings + cand] > 0) src = cand;
          if (src < 0) {
            keep[k] = r;
            break;
          }
          fsum[k * nrings + r] = fsum[k * nrings + src];
          fcount[k * nrings + r] = fcount[k * nrings + src];
          tsum[k * nrings + r] = tsum[k * nrings + src];
          t2sum[k * nrings + r] = t2sum[k * nrings + src];
        }
    }
    // Axial bins' areas out to min(bin's cut, max_rings) rings, with their noise variances.
    struct Bins {
      std::vector<double> offsets, areas, variances, axial_var;  // axial_var: about the voxels' mean t
      std::vector<const std::vector<double>*> tabs;
      double disc_max = 0.0;
    };
    auto gather = [&](int max_rings, Bins* b) {
      for (int k = 0; k < nbins && inside; ++k) {
        const int rings = std::min(keep[k], max_rings);
        const double disc_k = rings * kRing;
        if (disc_k < 2.5) continue;
        double area = 0.0, var = 0.0, wsum = 0.0, wt = 0.0, wt2 = 0.0;
        for (int r = 0; r < rings; ++r) {
          // Mean solid fraction times the exact ring area (removes the lattice count of the ring).
          const double r0 = r * kRing, r1 = r0 + kRing, ring_area = kPi * (r1 * r1 - r0 * r0);
          const double f = fsum[k * nrings + r] / fcount[k * nrings + r];
          area += f * ring_area;
          // Per-voxel variance between the pore's and the solid's (linear in the solid fraction).
          const double fc = std::clamp(f, 0.0, 1.0);
          var += ring_area * ring_area * (noise_p2 * (1.0 - fc) + noise_s2 * fc) / fcount[k * nrings + r];
          // Each voxel weighs ring_area / count in the area: its position weighs the same.
          const double wv = ring_area / fcount[k * nrings + r];
          wsum += ring_area, wt += wv * tsum[k * nrings + r], wt2 += wv * t2sum[k * nrings + r];
        }
        const double tm = wt / wsum;
        b->offsets.push_back(tm);
        b->axial_var.push_back(std::max(0.0, wt2 / wsum - tm * tm));
        b->areas.push_back(area);
        b->variances.push_back(var);
        b->tabs.push_back(&TableFor(disc_k, r_table_max));
        b->disc_max = std::max(b->disc_max, disc_k);
      }
      return inside && b->offsets.size() >= 4;
    };
    // First the waist at the fitted spheres over the whole cylinder; it sets the radius within which
    // the neck signal lies (a + 3 sigma + 1: the rings beyond carry noise only).
    Bins all;
    pc.measured = gather(nrings, &all);
    double a_fixed = 0.0;
    if (pc.measured)
      a_fixed = FitNeckRadius(a.radius_vox, b.radius_vox, d, s, all.disc_max, all.offsets, all.areas, all.tabs,
                              kTableStep, kBin, &all.axial_var);
    inside = pc.measured;
    LinkModelComparison cmp;
    // The spheres' gap error: centre_sigma is per axis, so each centre adds it once along the link.
    const double fit2 = a.centre_sigma_vox * a.centre_sigma_vox + b.centre_sigma_vox * b.centre_sigma_vox +
                        a.radius_sigma_vox * a.radius_sigma_vox + b.radius_sigma_vox * b.radius_sigma_vox;
    if (inside) {
      const int rings = std::clamp(static_cast<int>(std::ceil((a_fixed + 3.0 * s + 1.0) / kRing)),
                                   static_cast<int>(std::ceil(2.5 / kRing)), nrings);
      Bins near;
      const Bins* use = rings < nrings && gather(rings, &near) ? &near : &all;
      const double gap_sigma = o.gap_sigma_floor_vox >= 0.0 && fit2 > 0.0
                                   ? std::max(std::sqrt(fit2), o.gap_sigma_floor_vox) : 0.0;
      cmp = CompareNeckAndGap(a.radius_vox, b.radius_vox, d, s, use->disc_max, use->offsets, use->areas,
                              use->variances, use->tabs, kTableStep, kBin, &use->axial_var, gap_sigma,
                              o.neck_shape != "fillet");
      pc.gap_fit_vox = cmp.gap_vox;
      pc.evidence = cmp.evidence;
      pc.neck_radius_vox = cmp.neck_radius_vox;
      pc.fillet_radius_vox = cmp.neck_radius_vox;
      pc.lens_radius_vox = cmp.lens_radius_vox;
      pc.fillet_log_lr = 0.5 * (cmp.chi2_lens - cmp.chi2_neck) / cmp.chi2_scale;
      pc.num_bins = cmp.num_bins;
    }
    // Connected when the evidence is strong (2 ln B >= 6: posterior odds >= 20 at equal priors).
    const bool connected = inside && cmp.evidence >= kStrongEvidence && cmp.neck_radius_vox > 0.0;
    // The link stays solid along the axis, or, where the axis does not (a marker hole drilled on the
    // contact takes the neck's middle and leaves a ring), along a line parallel to it within the
    // neck: at radii 1, 1.5, ... voxels up to the neck's radius (the larger of the connected model's
    // waist, which the hole's pore shrinks, and the spheres' intersection circle), 8 lines each. Only
    // a second test: a line across a gap under ~1.4 sigma stays above half solid, so a neck also
    // needs the strong evidence above. Before 2026-12-23 the axis alone: on an independent packing
    // (holes in random directions) 3 necks of a = 2.4-2.6 voxels with 2 ln B = 41-74 and one of
    // a = 3.2 were counted ambiguous.
    auto link_solid = [&](double a_max) {
      if (link_min >= o.solid_fraction_min) return true;
      if (!(a_max >= 1.0)) return false;
      const Vec3 e1 = n.unitOrthogonal(), e2 = n.cross(e1);
      for (double r = 1.0; r <= a_max + 1e-9; r += 0.5) {
        const double ta = std::sqrt(std::max(0.0, a.radius_vox * a.radius_vox - r * r)) - 2.0 * s;
        const double tb = d - std::sqrt(std::max(0.0, b.radius_vox * b.radius_vox - r * r)) + 2.0 * s;
        for (int k = 0; k < 8; ++k) {
          const double phi = k * (kPi / 4.0);
          const Vec3 off = r * (std::cos(phi) * e1 + std::sin(phi) * e2);
          double lo = 1.0;
          bool in = true;
          for (double t = std::max(0.0, ta); t <= std::min(d, tb) + 1e-9 && lo >= o.solid_fraction_min; t += 0.25) {
            const Vec3 q = a.centre_vox + t * n + off;
            if (!sampler.Inside(q)) {
              in = false;
              break;
            }
            lo = std::min(lo, sampler.At(q));
          }
          if (in && lo >= o.solid_fraction_min) return true;
        }
      }
      return false;
    };
    const double r_eff = a.radius_vox * b.radius_vox / (a.radius_vox + b.radius_vox);
    const double r_lens = std::sqrt(2.0 * r_eff * std::max(0.0, pc.overlap_vox));
    const bool neck = connected && pc.neck_radius_vox >= o.min_neck_radius_vox &&
                      link_solid(std::max(pc.neck_radius_vox, r_lens));
    if (neck) {
      pc.flags = kContactNeck;
    } else if (!inside && pc.overlap_vox >= o.ambiguous_gap_vox && link_solid(r_lens)) {
      pc.flags = kContactNone;  // neck not measurable (volume border) but the spheres clearly overlap
    } else if (connected || (inside ? cmp.gap_vox < o.ambiguous_gap_vox || cmp.evidence > 0.0
                                    : gap < o.ambiguous_gap_vox)) {
      // Connected below the counting limit, a fitted gap below ambiguous_gap_vox, or the connected
      // model favoured without strong evidence: neither counted as a contact nor as a gap.
      pc.flags = kContactAmbiguous;
    } else {
      pc.flags = 0xFFFFFFFFu;  // dropped below
    }
    if (!neck) pc.neck_radius_vox = pc.fillet_radius_vox = pc.lens_radius_vox = 0.0;
    if (pc.flags == kContactAmbiguous) {
      // The probability that the spheres overlap, from the fitted overlap and its standard error
      // (fit2 above, floored as for the gap prior). Not the link evidence:
      // its BIC form is a decision statistic, not a calibrated probability (true gaps read 2 ln B =
      // -2.4 to +2.3 at SNR 10, true contacts -1.3 to +5), while the fitted overlap of such pairs is
      // within ~0.05 voxel of the truth (independent phantom, docs/segmentation.md).
      const double sigma_h = std::max(std::isfinite(fit2) ? std::sqrt(fit2) : 0.0, o.gap_sigma_floor_vox);
      pc.contact_probability = sigma_h > 0.0 ? 0.5 * std::erfc(-pc.overlap_vox / (std::sqrt(2.0) * sigma_h))
                                             : (pc.overlap_vox > 0.0 ? 1.0 : pc.overlap_vox < 0.0 ? 0.0 : 0.5);
    }
    measured[p] = pc;
  }
  }
  for (const auto& pc : measured)
    if (pc.flags != 0xFFFFFFFFu) out.push_back(pc);
  const double share = WeighNeckShapes(&out, o.neck_shape);
  if (fillet_share) *fillet_share = share;
  return out;
}

double WeighNeckShapes(std::vector<PairContact>* contacts, const std::string& shape) {
  std::vector<PairContact*> necks;
  for (auto& pc : *contacts)
    if ((pc.flags & kContactNeck) && pc.fillet_radius_vox > 0.0) necks.push_back(&pc);
  if (necks.empty()) return std::numeric_limits<double>::quiet_NaN();
  if (shape == "fillet") {
    for (auto* pc : necks) pc->neck_radius_vox = pc->fillet_radius_vox;
    return 1.0;
  }
  if (shape == "lens") {
    for (auto* pc : necks)
      if (pc->lens_radius_vox > 0.0) pc->neck_radius_vox = pc->lens_radius_vox;
    return 0.0;
  }
  // ln of each neck's fillet Bayes factor (BIC: the likelihood ratio times bins^-1/2 for the waist).
  // A fillet across a gap (no lens) is certain; a neck whose best fit is the lens has ratio 1.
  std::vector<double> lb(necks.size());
  for (std::size_t k = 0; k < necks.size(); ++k) {
    const PairContact& pc = *necks[k];
    lb[k] = pc.lens_radius_vox > 0.0
                ? std::min(pc.fillet_log_lr, 300.0) - 0.5 * std::log(static_cast<double>(std::max(pc.num_bins, 2)))
                : 300.0;
  }
  // Posterior probability of the fillet at lens share pi: 1 / (1 + pi / (1 - pi) e^-lb).
  auto p_fillet = [](double pi, double l) { return 1.0 / (1.0 + pi / (1.0 - pi) * std::exp(-l)); };
  constexpr double kPiMin = 1e-3, kPiMax = 1.0 - 1e-3;
  double pi = 0.5;
  for (int it = 0; it < 500; ++it) {
    double lens = 0.0;
    for (double l : lb) lens += 1.0 - p_fillet(pi, l);
    const double next = std::clamp(lens / static_cast<double>(lb.size()), kPiMin, kPiMax);
    const bool done = std::abs(next - pi) < 1e-8;
    pi = next;
    if (done) break;
  }
  for (std::size_t k = 0; k < necks.size(); ++k) {
    PairContact& pc = *necks[k];
    if (pc.lens_radius_vox <= 0.0) continue;
    const double pf = p_fillet(pi, lb[k]);
    pc.neck_radius_vox = pf * pc.fillet_radius_vox + (1.0 - pf) * pc.lens_radius_vox;
  }
  return 1.0 - pi;
}

template std::vector<PairContact> MeasureContacts(const Volume<std::uint8_t>&, const std::vector<SphereVox>&,
                                                  const GreyLevels&, double, const ContactOptions&, double*);
template std::vector<PairContact> MeasureContacts(const Volume<std::uint16_t>&, const std::vector<SphereVox>&,
                                                  const GreyLevels&, double, const ContactOptions&, double*);
template std::vector<PairContact> MeasureContacts(const Volume<float>&, const std::vector<SphereVox>&,
                                                  const GreyLevels&, double, const ContactOptions&, double*);

}  // namespace tomosinter
