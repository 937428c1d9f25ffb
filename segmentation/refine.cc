#include "segmentation/refine.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <unordered_map>

#include <Eigen/Dense>

#include "core/units.h"
#include "segmentation/face_starts.h"
#include "segmentation/sampler.h"
#include "segmentation/voxel_fit.h"

namespace tomosinter {

std::vector<Vec3> FibonacciDirections(int n) {
  std::vector<Vec3> d(n);
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden * i;
    d[i] = Vec3(r * std::cos(phi), r * std::sin(phi), z);
  }
  return d;
}

double FitErfWidth(const std::vector<double>& us, const std::vector<double>& fs, double fallback);

SphereFit FitSphere(const std::vector<Vec3>& points, const std::string& loss, double k, double min_scale) {
  SphereFit fit;
  const std::size_t n = points.size();
  if (n < 5) return fit;
  // Algebraic start: |p|^2 = 2 c.p + (R^2 - |c|^2).
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  Eigen::Vector4d atb = Eigen::Vector4d::Zero();
  Vec3 mean = Vec3::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(n);
  for (const auto& p0 : points) {
    const Vec3 p = p0 - mean;
    const Eigen::Vector4d row(2 * p.x(), 2 * p.y(), 2 * p.z(), 1.0);
    ata += row * row.transpose();
    atb += row * p.squaredNorm();
  }
  const Eigen::Vector4d sol = ata.ldlt().solve(atb);
  Vec3 c = sol.head<3>();
  double r2 = sol(3) + c.squaredNorm();
  if (!std::isfinite(r2) || r2 <= 0) return fit;
  double radius = std::sqrt(r2);
  c += mean;
  std::vector<double> res(n), w(n, 1.0);
  Eigen::Matrix4d jtj;
  for (int it = 0; it < 30; ++it) {
    for (std::size_t i = 0; i < n; ++i) res[i] = (points[i] - c).norm() - radius;
    std::vector<double> absdev(n);
    const double med = Median(res);
    for (std::size_t i = 0; i < n; ++i) absdev[i] = std::abs(res[i] - med);
    const double scale = std::max(min_scale, 1.4826 * Median(absdev));
    const bool tukey = loss == "tukey" && it >= 3;  // Huber first: robust and convex
    const double kk = tukey ? std::max(k, 2.0) * 1.5 : k;
    for (std::size_t i = 0; i < n; ++i) {
      const double u = std::abs(res[i]) / (kk * scale);
      if (tukey) {
        w[i] = u < 1.0 ? (1 - u * u) * (1 - u * u) : 0.0;
      } else {
        w[i] = u <= 1.0 ? 1.0 : 1.0 / u;
      }
    }
    jtj.setZero();
    Eigen::Vector4d jtr = Eigen::Vector4d::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      if (w[i] <= 0) continue;
      const Vec3 dp = points[i] - c;
      const double len = dp.norm();
      if (len <= 1e-12) continue;
      const Eigen::Vector4d j(-dp.x() / len, -dp.y() / len, -dp.z() / len, -1.0);
      jtj += w[i] * j * j.transpose();
      jtr += w[i] * j * res[i];
    }
    const Eigen::Vector4d delta = jtj.ldlt().solve(-jtr);
    if (!delta.allFinite()) return fit;
    c += delta.head<3>();
    radius += delta(3);
    if (delta.norm() < 1e-7 && it >= 5) break;
  }
  double sw = 0.0, swr2 = 0.0;
  int inliers = 0;
  for (std::size_t i = 0; i < n; ++i) {
    res[i] = (points[i] - c).norm() - radius;
    if (w[i] > 0) {
      sw += w[i];
      swr2 += w[i] * res[i] * res[i];
      ++inliers;
    }
  }
  if (inliers < 5 || radius <= 0 || sw <= 4.0) return fit;
  const double s2 = swr2 / (sw - 4.0) * (static_cast<double>(inliers) / sw);
  const Eigen::Matrix4d cov = s2 * jtj.inverse();
  fit.ok = cov.allFinite();
  fit.centre = c;
  fit.radius = radius;
  fit.rms_residual = std::sqrt(swr2 / sw);
  fit.centre_sigma = std::sqrt(std::max(0.0, (cov(0, 0) + cov(1, 1) + cov(2, 2)) / 3.0));
  fit.radius_sigma = std::sqrt(std::max(0.0, cov(3, 3)));
  fit.num_inliers = inliers;
  fit.weights = w;
  return fit;
}

namespace {

struct State {
  Vec3 centre = Vec3::Zero();
  double r_peak = 0.0;   // radius of the maximum-gradient surface
  double radius = 0.0;   // bias-corrected radius
  bool valid = true;
  bool weak = false;     // too few profiles (neighbours, border): kept only if the voxel fit succeeds
};

// Per-pass constants.
struct PassSetup {
  bool first = true;
  double sigma_e = 1.0;          // edge blur (voxels)
  std::vector<double> kernel;    // derivative kernel over samples -m..m (per voxel)
  int m = 1;
  double expected_peak = 0.4;    // expected |df/dr| at the edge
  double profile_sigma = 1.0;    // 1-D smoothing of the profiles (voxels)
};

PassSetup MakeSetup(const RefineOptions& o, bool first, double sigma_e, bool sigma_known) {
  PassSetup s;
  s.first = first;
  s.sigma_e = sigma_e;
  const double h = o.step_vox;
  // Auto: a filter matched to the edge width (noise-optimal for a Gaussian edge), at least 1 voxel.
  const double psig = o.profile_sigma_vox >= 0 ? o.profile_sigma_vox : (sigma_known ? std::max(1.0, 1.2 * sigma_e) : 1.25);
  s.profile_sigma = psig;
  const double ss = psig / h;  // smoothing sigma in samples
  if (ss < 0.5) {
    s.m = 1;
    s.kernel = {-0.5 / h, 0.0, 0.5 / h};
  } else {
    s.m = static_cast<int>(std::ceil(3.0 * ss));
    s.kernel.resize(2 * s.m + 1);
    double norm = 0.0;
    for (int j = -s.m; j <= s.m; ++j) {
      s.kernel[j + s.m] = j * std::exp(-0.5 * j * j / (ss * ss));
      norm += j * s.kernel[j + s.m];
    }
    for (auto& kv : s.kernel) kv /= norm * h;  // sum_j k_j * j h = 1: unit slope -> 1
  }
  const double st = std::sqrt(sigma_e * sigma_e + psig * psig);
  s.expected_peak = 1.0 / (std::sqrt(2.0 * kPi) * st);
  return s;
}

int AutoDirections(const RefineOptions& o, double radius) {
  if (o.num_directions > 0) return o.num_directions;
  const int n = static_cast<int>(std::lround(2.0 * kPi * radius * radius));
  // With the voxel fit the profile fits only start it: a few hundred profiles place the start within
  // a few 0.01 voxel, and the voxel fit measures the sphere from every voxel of its shell.
  return std::clamp(n, o.min_directions, o.voxel_fit ? std::min(o.max_directions, o.max_start_directions) : o.max_directions);
}

using refine_detail::Neighbour;
using refine_detail::NeighbourBall;
using refine_detail::VoxelFitResult;
using refine_detail::VoxelFitSettings;
using refine_detail::FoundHole;
using refine_detail::VoxelFit;
using refine_detail::CrossesFaces;
using refine_detail::FaceStarts;
using refine_detail::InsideShare;
using refine_detail::VisibleSolidStart;

// Binned aligned edge samples (u = distance from the fitted surface), for the blur estimate.
struct EdgeBins {
  static constexpr int kBins = 81;  // u in [-4, 4], step 0.1
  std::array<double, kBins> sum{}, count{};
  void Add(double u, double f) {
    const int b = static_cast<int>(std::lround((u + 4.0) * 10.0));
    if (b < 0 || b >= kBins) return;
    sum[b] += f;
    count[b] += 1.0;
  }
};

// Fits the bins' means with an erf edge; returns its width (or `fallback`).
double FitEdgeSigma(const EdgeBins& bins, double fallback) {
  std::vector<double> us, fs;
  for (int b = 0; b < EdgeBins::kBins; ++b)
    if (bins.count[b] > 0) {
      us.push_back(-4.0 + 0.1 * b);
      fs.push_back(bins.sum[b] / bins.count[b]);
    }
  return FitErfWidth(us, fs, fallback);
}

template <typename T>
class Refiner {
 public:
  Refiner(const Volume<T>& v, const GreyLevels& levels, const RefineOptions& o)
      : v_(v), s_(v, levels, o.interpolation == "cubic"), o_(o) {}

  // Edge distance along c + t d, t in [t_lo, t_hi]. Returns 0 ok, 1 border, 2 no edge.
  int Edge(const Vec3& c, const Vec3& d, double t_lo, double t_hi, const PassSetup& ps,
           std::vector<double>& buf, double* t_edge) const {
    const double h = o_.step_vox;
    const int m = ps.m;
    const int k_count = static_cast<int>(std::ceil((t_hi - t_lo) / h)) + 1;
    const int total = k_count + 2 * m;
    const double q = 2.0 * ps.sigma_e + 1.0;  // plateau probes either side of the edge
    const double a = t_lo - m * h - q, b = t_lo + (total - 1 - m) * h + q;
    if (!s_.Inside(c + a * d) || !s_.Inside(c + b * d)) return 1;
    buf.resize(total);
    for (int k = 0; k < total; ++k) buf[k] = s_.At(c + (t_lo + (k - m) * h) * d);
    int best = -1;
    double best_d = 0.0, dm = 0.0, dp = 0.0;
    double prev = 0.0, cur = 0.0;
    for (int k = 0; k < k_count; ++k) {
      // The derivative kernel is odd (kernel[m + j] = -kernel[m - j]): half the multiplications.
      const double* bk = buf.data() + k + m;
      double dk = 0.0;
      for (int j = 1; j <= m; ++j) dk += ps.kernel[j + m] * (bk[j] - bk[-j]);
      if (k >= 2 && cur < best_d && cur <= prev && cur <= dk) {
        best = k - 1;
        best_d = cur;
        dm = prev;
        dp = dk;
      }
      prev = cur;
      cur = dk;
    }
    if (best < 0) return 2;
    if (-best_d < o_.min_edge_strength * ps.expected_peak) return 2;
    const double den = dm - 2.0 * best_d + dp;
    const double delta = den > 0 ? std::clamp(0.5 * (dm - dp) / den, -0.5, 0.5) : 0.0;
    const double t = t_lo + (best + delta) * h;
    const double inner = s_.At(c + (t - q) * d), outer = s_.At(c + (t + q) * d);
    if (!(inner > 0.5 && outer < 0.5)) return 2;
    *t_edge = t;
    return 0;
  }

  // One refinement pass for one sphere.
  RefinedSphere Pass(const State& st, const std::vector<Neighbour>& nb, const PassSetup& ps, State* next,
                     EdgeBins* bins, std::int64_t* cast, std::int64_t* used) const {
    RefinedSphere out;
    const int n_dir = AutoDirections(o_, st.radius);
    const auto dirs = FibonacciDirections(n_dir);
    const double w = ps.first ? std::max(2.0 * ps.sigma_e + 2.0, 0.3 * st.r_peak)
                              : std::max(2.0 * ps.sigma_e + 2.0, 3.0);
    const double t_lo = std::max(0.3 * st.r_peak, st.r_peak - w), t_hi = st.r_peak + w;
    std::vector<Vec3> pts;
    std::vector<Vec3> pts_dir;
    std::vector<double> pts_clear;  // distance along the ray to the first (enlarged) neighbour
    pts.reserve(n_dir);
    std::vector<double> buf;
    int border = 0, excluded = 0;
    // A profile is excluded when it enters a neighbour's sphere, enlarged by the margin and the blur,
    // before the end of its derivative window: the neighbour's edge would move the descent. A
    // profile that passes the neighbour at a grazing angle, or meets it only beyond the window, keeps
    // a clean edge (the plateau probe rejects it where the neighbour's solid lies just outside); in a
    // dense packing with 6-10 contacts per sphere, excluding every ray aimed anywhere near a neighbour
    // left too few profiles and lost a third of the spheres.
    constexpr double kFree = std::numeric_limits<double>::infinity();  // no neighbour on the ray
    const double t_window = o_.model_neighbours ? t_hi + ps.m * o_.step_vox : std::numeric_limits<double>::max();
    for (const Vec3& d : dirs) {
      double clear = kFree;
      for (const Neighbour& n : nb) {
        const Vec3 vc = n.centre - st.centre;
        const double proj = vc.dot(d);
        if (proj <= 0) continue;
        const double reach = n.radius * (1.0 + o_.neighbour_margin) + 2.0 * ps.sigma_e;
        // A "neighbour" whose enlarged sphere holds this centre is another maximum of the same
        // sphere (a coarse plateau: the four binned maxima of a sphere of radius 3), not a
        // neighbour: every ray would start inside it and none would be cast.
        if (vc.squaredNorm() < reach * reach) continue;
        const double perp2 = (vc - proj * d).squaredNorm();
        if (perp2 < reach * reach) clear = std::min(clear, proj - std::sqrt(reach * reach - perp2));
      }
      if (clear < t_window) {
        ++excluded;
        continue;
      }
      double t = 0.0;
      const int rc = Edge(st.centre, d, t_lo, t_hi, ps, buf, &t);
      if (rc == 1) ++border;
      if (rc != 0) continue;
      pts.push_back(st.centre + t * d);
      pts_dir.push_back(d);
      pts_clear.push_back(clear);
    }
    *cast += n_dir;
    out.num_directions = n_dir;
    const SphereFit fit = FitSphere(pts, o_.robust_loss, o_.robust_k);
    next->valid = false;
    const int usable = std::max(1, n_dir - excluded - border);
    const double frac = fit.ok ? static_cast<double>(fit.num_inliers) / usable : 0.0;
    const double moved = fit.ok ? (fit.centre - st.centre).norm() : 0.0;
    const bool scarce = !fit.ok || fit.num_inliers < 12 || frac < 0.5 * o_.min_profile_fraction;
    const bool implausible = fit.ok && (moved > 0.5 * st.r_peak + 2.0 || fit.radius < 0.5 * st.r_peak - 1.0 ||
                                        fit.radius > 1.5 * st.r_peak + 2.0);
    if ((scarce || implausible) && o_.voxel_fit && o_.model_neighbours && 2 * usable < n_dir) {
      // Most directions meet neighbours (dense packings, 6-10 contacts) or the border: too few
      // profiles to fit, or too few and too one-sided for a sane fit (a sphere 1.5 voxels from a
      // face with three neighbours kept 25 of 496 profiles, and their fit moved it 26 voxels), but no
      // evidence against a sphere. The state stands for the voxel fit, which models the neighbours
      // and decides (the sphere is rejected where it fails).
      *next = st;
      next->weak = true;
      out.valid = true;
      out.centre_vox = st.centre;
      out.radius_vox = st.radius;
      out.num_profiles = fit.ok ? fit.num_inliers : 0;
      out.flags |= kParticlePoorFit;
      return out;
    }
    if (!fit.ok) return out;
    *used += fit.num_inliers;
    if (scarce || implausible) return out;
    next->valid = true;
    next->weak = false;
    next->centre = fit.centre;
    next->r_peak = fit.radius;
    next->radius = fit.radius;
    if (o_.correct_curvature_bias) next->radius += ps.sigma_e * ps.sigma_e / fit.radius;
    out.valid = true;
    out.centre_vox = next->centre;
    out.radius_vox = next->radius;
    out.residual_vox = fit.rms_residual;
    out.centre_sigma_vox = fit.centre_sigma;
    out.radius_sigma_vox = fit.radius_sigma;
    out.num_profiles = fit.num_inliers;
    if (frac < o_.min_profile_fraction || fit.rms_residual > o_.max_residual_vox) out.flags |= kParticlePoorFit;
    const Vec3 lo = fit.centre - Vec3::Constant(next->radius), hi = fit.centre + Vec3::Constant(next->radius);
    if (lo.x() < -0.5 || lo.y() < -0.5 || lo.z() < -0.5 || hi.x() > v_.nx() - 0.5 || hi.y() > v_.ny() - 0.5 ||
        hi.z() > v_.nz() - 0.5)
      out.flags |= kParticleTouchesBorder;
    if (bins) {
      int taken = 0;
      for (std::size_t i = 0; i < pts.size() && taken < 300; ++i) {
        if (fit.weights[i] <= 0 || pts_clear[i] < fit.radius + 4.5) continue;  // the samples stay off neighbours
        const Vec3& d = pts_dir[i];
        const Vec3 a = fit.centre + (fit.radius - 4.5) * d, b = fit.centre + (fit.radius + 4.5) * d;
        if (!s_.Inside(a) || !s_.Inside(b)) continue;
        for (int k = 0; k < EdgeBins::kBins; ++k) {
          const double u = -4.0 + 0.1 * k;
          bins->Add(u, s_.At(fit.centre + (fit.radius + u) * d));
        }
        ++taken;
      }
    }
    return out;
  }

 private:
  const Volume<T>& v_;
  Sampler<T> s_;
  const RefineOptions& o_;
};

// Points binned on cubic cells of edge `cell`: ForNear visits every point in the 27 cells about a
// position (all points within `cell` of it, and some further).
class CentreGrid {
 public:
  explicit CentreGrid(double cell) : cell_(cell) {}
  void Add(const Vec3& p, std::size_t index) { grid_[Key(CellOf(p), 0, 0, 0)].push_back(index); }
  template <typename F>
  void ForNear(const Vec3& p, F&& f) const {
    const Eigen::Matrix<std::int64_t, 3, 1> c = CellOf(p);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const auto it = grid_.find(Key(c, dx, dy, dz));
          if (it == grid_.end()) continue;
          for (std::size_t j : it->second) f(j);
        }
  }

 private:
  Eigen::Matrix<std::int64_t, 3, 1> CellOf(const Vec3& p) const {
    return (p / cell_).array().floor().cast<std::int64_t>().matrix();
  }
  static std::int64_t Key(const Eigen::Matrix<std::int64_t, 3, 1>& c, int dx, int dy, int dz) {
    return ((c(0) + dx) & 0x1FFFFF) | (((c(1) + dy) & 0x1FFFFF) << 21) | (((c(2) + dz) & 0x1FFFFF) << 42);
  }
  double cell_;
  std::unordered_map<std::int64_t, std::vector<std::size_t>> grid_;
};

std::vector<std::vector<Neighbour>> FindNeighbours(const std::vector<State>& st, double margin, double extra) {
  std::vector<std::vector<Neighbour>> out(st.size());
  double rmax = 0.0;
  for (const auto& s : st)
    if (s.valid) rmax = std::max(rmax, s.radius);
  if (rmax <= 0) return out;
  CentreGrid grid(2.0 * rmax * (1.0 + margin) + extra);
  for (std::size_t i = 0; i < st.size(); ++i)
    if (st[i].valid) grid.Add(st[i].centre, i);
  for (std::size_t i = 0; i < st.size(); ++i) {
    if (!st[i].valid) continue;
    grid.ForNear(st[i].centre, [&](std::size_t j) {
      if (j == i) return;
      const double dist = (st[j].centre - st[i].centre).norm();
      // A centre inside the other's sphere: a duplicate of this sphere (two maxima of one
      // plateau; removed after the refinement), not a neighbour, which it would make exclude
      // every profile of both. Distinct spheres are >= 1.75 R apart up to necks a/R = 0.7.
      if (dist < std::max(st[i].radius, st[j].radius)) return;
      if (dist < (st[i].radius + st[j].radius) * (1.0 + margin) + extra) out[i].push_back({st[j].centre, st[j].radius, j});
    });
  }
  return out;
}

}  // namespace

double FitErfWidth(const std::vector<double>& us, const std::vector<double>& fs, double fallback) {
  if (us.size() < 20) return fallback;
  Eigen::Vector4d p(0.0, 1.0, 0.0, 1.0);
  auto model = [](const Eigen::Vector4d& q, double u) {
    return q(0) + q(1) * 0.5 * std::erfc((u - q(2)) / (std::sqrt(2.0) * q(3)));
  };
  for (int it = 0; it < 50; ++it) {
    Eigen::Matrix4d jtj = Eigen::Matrix4d::Zero();
    Eigen::Vector4d jtr = Eigen::Vector4d::Zero();
    for (std::size_t i = 0; i < us.size(); ++i) {
      const double r = model(p, us[i]) - fs[i];
      Eigen::Vector4d j;
      for (int a = 0; a < 4; ++a) {
        Eigen::Vector4d q = p;
        const double eps = 1e-6 * std::max(1.0, std::abs(p(a)));
        q(a) += eps;
        j(a) = (model(q, us[i]) - model(p, us[i])) / eps;
      }
      jtj += j * j.transpose();
      jtr += j * r;
    }
    const Eigen::Vector4d d = (jtj + 1e-9 * Eigen::Matrix4d::Identity()).ldlt().solve(-jtr);
    if (!d.allFinite()) return fallback;
    p += d;
    p(3) = std::clamp(p(3), 0.05, 10.0);
    if (d.norm() < 1e-9) break;
  }
  return p(3);
}


template <typename T>
std::vector<RefinedSphere> RefineSpheres(const Volume<T>& v, const std::vector<Candidate>& candidates,
                                         const GreyLevels& levels, const RefineOptions& o, RefineStats* stats,
                                         const ProgressCallback& progress) {
  o.Check();
  RefineStats local;
  RefineStats& rs = stats ? *stats : local;
  rs = RefineStats{};
  std::size_t n = candidates.size();
  const std::size_t n_candidates = n;
  std::vector<Candidate> cand = candidates;  // with the starts from unexplained solid appended
  std::vector<State> st(n);
  for (std::size_t i = 0; i < n; ++i) {
    st[i].centre = candidates[i].centre_vox;
    st[i].r_peak = st[i].radius = candidates[i].radius_vox;
  }
  std::vector<RefinedSphere> out(n);
  if (n == 0 || v.empty()) return out;
  const Refiner<T> refiner(v, levels, o);
  double sigma_e = o.psf_sigma_vox > 0 ? std::sqrt(o.psf_sigma_vox * o.psf_sigma_vox + 1.0 / 12.0) : 1.0;
  rs.edge_sigma_vox = sigma_e;
  for (int pass = 0; pass < o.iterations + (o.psf_sigma_vox > 0 ? 0 : 1); ++pass) {
    const bool first = pass == 0;
    const bool estimate = first && o.psf_sigma_vox <= 0;
    const PassSetup ps = MakeSetup(o, first, sigma_e, !estimate);
    const auto nbs = FindNeighbours(st, o.neighbour_margin, 2.0 * sigma_e + 1.0);
    std::vector<State> next = st;
    // Edge samples per sampled particle, summed in index order afterwards (thread-count independent).
    const std::size_t n_sampled = estimate ? std::min<std::size_t>(n, 400) : 0;
    std::vector<EdgeBins> per_particle(n_sampled);
    std::vector<std::int64_t> cast_of(n, 0), used_of(n, 0);
#pragma omp parallel for schedule(dynamic, 4)
    for (std::size_t i = 0; i < n; ++i) {
      if (!st[i].valid) continue;
      out[i] = refiner.Pass(st[i], nbs[i], ps, &next[i], i < n_sampled ? &per_particle[i] : nullptr, &cast_of[i],
                            &used_of[i]);
    }
    EdgeBins bins;
    for (const auto& b : per_particle)
      for (int k = 0; k < EdgeBins::kBins; ++k) {
        bins.sum[k] += b.sum[k];
        bins.count[k] += b.count[k];
      }
    std::int64_t cast = 0, used = 0;
    for (std::size_t i = 0; i < n; ++i) cast += cast_of[i], used += used_of[i];
    st = std::move(next);
    rs.profiles_cast = cast;
    rs.profiles_used = used;
    if (estimate) {
      sigma_e = FitEdgeSigma(bins, sigma_e);
      rs.edge_sigma_vox = sigma_e;
      rs.edge_sigma_estimated = true;
    }
    if (progress && !progress({"refine", (pass + 1.0) / (o.iterations + 1.0), "pass " + std::to_string(pass + 1)})) {
      rs.stopped = true;
      break;
    }
  }
  // Final voxel-model fit of every sphere (edge blur of the data: interpolation excluded). The
  // neighbours' blurred balls enter the model up to where their tails (4 sigma) leave the shell
  // (3 sigma + 1); a candidate whose centre lies inside the sphere is a duplicate, not a neighbour
  // (FindNeighbours).
  if (o.voxel_fit && !rs.stopped) {
    const double data_sigma = std::sqrt(std::max(0.04, sigma_e * sigma_e - 1.0 / 6.0));
    const double band = 3.0 * std::max(0.3, data_sigma) + 1.0;
    const bool model = o.model_neighbours;
    const int holes = model ? o.markers_per_particle : 0;  // the hole prior needs the modelled fit's masks
    VoxelFitSettings fit_settings;
    fit_settings.sigma = data_sigma;
    fit_settings.model = model;
    fit_settings.expected_holes = holes;
    fit_settings.model_holes = o.model_markers;
    // Starts from solid no sphere explains (UnexplainedSolidStarts), fitted with the rest; kept only
    // where the voxel fit converges, and where at least half the component lies inside the sphere
    // (not a fit that wandered onto a neighbour's surroundings). Before 2026-12-23 such a sphere (R 8
    // between fat lenses, independent 96^3 render at PSF 1.5) was missed, and a neighbour fitted
    // without it ended 0.26 voxel off.
    std::vector<std::vector<Vec3>> solid_blocks;
    if (model) {
      std::vector<std::pair<Vec3, double>> fitted;
      for (const State& s : st)
        if (s.valid) fitted.emplace_back(s.centre, s.radius);
      for (SolidStart& s0 : UnexplainedSolidStarts(v, levels, fitted, &rs.unexplained_search_given_up)) {
        State s1;
        s1.centre = s0.centre;
        s1.r_peak = s1.radius = s0.radius;
        s1.weak = true;
        st.push_back(s1);
        RefinedSphere r1;
        r1.valid = true;
        r1.centre_vox = s0.centre;
        r1.radius_vox = s0.radius;
        r1.flags = kParticlePoorFit;
        out.push_back(r1);
        cand.push_back({s0.centre, s0.radius});
        solid_blocks.push_back(std::move(s0.blocks));
      }
      n = st.size();
    }
    auto nbs = model ? FindNeighbours(st, 0.0, 2.0 * band + 1.0)
                     : FindNeighbours(st, o.neighbour_margin, 2.0 * sigma_e + 1.0);
    std::vector<NeighbourBall> balls(n);
#pragma omp parallel for schedule(dynamic, 16)
    for (std::size_t i = 0; i < n; ++i)
      if (model && st[i].valid) balls[i] = NeighbourBall(st[i].radius, std::max(0.3, data_sigma));
    const Sampler<T> smp(v, levels, false);
    if (n > n_candidates) {
      // The starts from unexplained solid are fitted first, with the rest as neighbours; one that
      // fails, or converges on a sphere already there (its centre inside one), is dropped before the
      // rounds, so that it is never modelled as a ball inside a sphere (which moves that sphere's fit).
      std::vector<char> drop(n, 0);
#pragma omp parallel for schedule(dynamic, 1)
      for (std::size_t i = n_candidates; i < n; ++i) {
        VoxelFitSettings quiet = fit_settings;
        quiet.report_holes = false;
        VoxelFitResult f;
        drop[i] = !VoxelFit(v, smp, nbs[i], balls, quiet, st[i].centre, st[i].radius, &f);
        for (const Neighbour& q : nbs[i])
          drop[i] = drop[i] || (q.index < n_candidates && (q.centre - f.centre).norm() < std::max(q.radius, f.radius));
        if (!drop[i]) {
          st[i].centre = f.centre;
          st[i].r_peak = st[i].radius = f.radius;
        }
      }
      for (std::size_t i = n_candidates; i < n; ++i)
        if (drop[i]) st[i].valid = false, out[i].valid = false;
      nbs = FindNeighbours(st, 0.0, 2.0 * band + 1.0);
      for (std::size_t i = n_candidates; i < n; ++i)
        if (!drop[i]) balls[i] = NeighbourBall(st[i].radius, std::max(0.3, data_sigma));
    }
    // Four rounds: each after the first refits, from its last result, every sphere facing which a
    // neighbour's surface moved by more than kRedoShift (refine.redo_shift_vox) in the round before,
    // with the neighbours' latest voxel fits (in dense packings the profile fits the first round models them with are off
    // by a few 0.1 voxel, and about a third of such an error leaks into the sphere's fit). Until
    // 2026-12-22 two rounds and a quarter voxel: a third round at 0.1 voxel took the centre RMS of
    // our R 10 packing at blur 1.5 from 0.048 to 0.036 (SNR 10) and from 0.073 to 0.056 (SNR 5), of
    // an independent PSF 1.5 packing from 0.067 to 0.052, at ~25 % more refinement CPU on those dense
    // packings and none on the speed benchmark's (its first fits hold). Then three rounds
    // at 0.1: a neighbour that moved by less was not followed, and up to a third of 0.1 voxel stayed
    // in the sphere's fit, which showed as noise (the fits' spread over four noise realisations of an
    // independent PSF 1.5, SNR 10 packing was 1.57x their own centre sigma). A fourth round at 0.03
    // took the nine independent 128^3 renders' centre RMS down by 0-13 % (PSF 1.5, SNR 10: 0.0514
    // -> 0.0495; the four realisations 0.057 -> 0.052 on average), our 63 cases by 1.3 % (geometric
    // mean), at +13 % refinement CPU there, +2 % on the 512^3 speed benchmark and +7 % at 1024^3
    // (22.0 -> 20.2-20.6 Mvoxel/s; 0.05 costs as much). More rounds or a smaller shift gained
    // nothing more (5 at 0.02, 6 at 0.01).
    constexpr int kRounds = 4;
    const double kRedoShift = o.redo_shift_vox;
    constexpr double kFaceReach = 0.8;
    constexpr int kFaceShells = 5;
    constexpr double kFaceMinShare = 0.2;
    std::vector<char> redo(n, 1), ok(n, 0);
    const std::vector<State> profile_fits = st;  // the starts of the outliers' second look, below
    // A face start's fit is "small" below 0.7 of the median radius of the spheres the profiles found.
    std::vector<double> profile_radii;
    for (std::size_t i = 0; i < n; ++i)
      if (out[i].valid && !st[i].weak) profile_radii.push_back(st[i].radius);
    const double face_small = profile_radii.empty() ? 0.0 : 0.7 * Median(profile_radii);
    const auto store = [&](RefinedSphere* r, VoxelFitResult* f) {
      r->sensitivity = std::move(f->sensitivity);
      r->centre_vox = f->centre;
      r->radius_vox = f->radius;
      r->centre_sigma_vox = f->centre_sigma;
      r->radius_sigma_vox = f->radius_sigma;
      r->holes.clear();
      for (const FoundHole& h : f->holes) r->holes.push_back({h.dir, h.a, h.depth, h.z});
      r->pore_grey = levels.pore + f->pore * (levels.solid - levels.pore);
      r->solid_grey = levels.pore + f->solid * (levels.solid - levels.pore);
    };
    const auto interior = [&](const RefinedSphere& r) { return !CrossesFaces(v, r.centre_vox, r.radius_vox); };
    // Median over the interior voxel fits of centre sigma x R (about constant for one scan's noise
    // and blur: the Cramer-Rao bound of a shell goes as 1/R); 0 with fewer than 8 such fits.
    const auto MedianInteriorQ = [&] {
      std::vector<double> q;
      for (std::size_t i = 0; i < n; ++i)
        if (out[i].valid && ok[i] && interior(out[i])) q.push_back(out[i].centre_sigma_vox * out[i].radius_vox);
      return q.size() >= 8 ? Median(q) : 0.0;
    };
    for (int round = 0; round < (model ? kRounds : 1); ++round) {
#pragma omp parallel for schedule(dynamic, 4)
      for (std::size_t i = 0; i < n; ++i) {
        if (!out[i].valid || !redo[i]) continue;
        RefinedSphere& r = out[i];
        VoxelFitResult f;
        bool fitted = VoxelFit(v, smp, nbs[i], balls, fit_settings, r.centre_vox, r.radius_vox, &f);
        if (!fitted && model && round == 0) {
          // The profile fit, from few or one-sided profiles, can be further off than the voxel fit
          // follows (SNR 5, 6-10 necks): a second start from the distance maximum.
          fitted = VoxelFit(v, smp, nbs[i], balls, fit_settings, cand[i].centre_vox, cand[i].radius_vox, &f);
        }
        if (!fitted && model && round == 0) {
          // A sphere cut by the faces, its centre perhaps outside: starts beyond the face
          // (FaceStarts). Neighbours whose centre the start's sphere holds are other candidates of
          // this sphere, not neighbours. The start lies off the centre sideways by as much as along
          // the normal, so these fits may travel kFaceReach R over kFaceShells shells (the default
          // 0.5 R and 3 lost 7 of 33 such spheres on an independent 96^3 packing, 0.8 R and 5 lost
          // 4). Of the fits that converge with the candidate's centre inside, the one with the
          // smallest centre uncertainty is kept (a fit that walks onto a neighbour is its duplicate,
          // removed below), except a small sphere mostly outside (under kFaceMinShare of it inside
          // and under 0.7 of the median radius of the profile fits): the piece of a larger sphere in
          // an edge reads as one (in a window cut from a larger packing two R ~ 5.5 fits beside
          // R ~ 10 spheres, 8-16 % inside; true spheres in edges have as little inside). Before
          // 2026-12-23 these spheres were lost: on independent 128^3 packings 24-36 of the 50-65
          // spheres whose centre lies up to 0.3 R outside were found, partners of 0.09-0.13
          // contacts per interior sphere; now 48-58 (docs/segmentation.md).
          const double extent[3] = {double(v.nx()), double(v.ny()), double(v.nz())};
          double best = std::numeric_limits<double>::infinity();
          std::vector<std::pair<Vec3, double>> starts = FaceStarts(cand[i], extent);
          const std::size_t n_face_starts = starts.size();
          std::vector<Vec3> component;  // the visible solid of the last start
          if (!starts.empty()) {
            Vec3 vc;
            double vr = 0.0;
            if (VisibleSolidStart(smp, v, cand[i], nbs[i], &vc, &vr, &component)) starts.emplace_back(vc, vr);
          }
          for (std::size_t k = 0; k < starts.size(); ++k) {
            const auto& [start, start_r] = starts[k];
            std::vector<Neighbour> nb;
            for (const Neighbour& q : nbs[i])
              if ((q.centre - start).norm() >= start_r) nb.push_back(q);
            VoxelFitSettings far = fit_settings;
            far.reach = kFaceReach;
            far.max_shells = kFaceShells;
            VoxelFitResult f2;
            if (!VoxelFit(v, smp, nb, balls, far, start, start_r, &f2)) continue;
            if ((f2.centre - cand[i].centre_vox).norm() >= f2.radius ||
                (InsideShare(f2.centre, f2.radius, extent) < kFaceMinShare && f2.radius < face_small) ||
                !(f2.centre_sigma < best))
              continue;
            if (k >= n_face_starts) {  // from the visible solid: the fit must hold half of it (not a fragment)
              std::size_t held = 0;
              for (const Vec3& q : component) held += (q - f2.centre).norm() < f2.radius;
              if (2 * held < component.size()) continue;
            }
            best = f2.centre_sigma;
            f = std::move(f2);
            fitted = true;
          }
        }
        if (fitted) {
          store(&r, &f);
          ok[i] = 1;
        }
      }
      if (round == kRounds - 1 || !model) break;
      std::vector<char> moved(n, 0);
      std::vector<State> first = st;
      for (std::size_t i = 0; i < n; ++i)
        if (ok[i]) {
          moved[i] = (out[i].centre_vox - st[i].centre).norm() + std::abs(out[i].radius_vox - st[i].radius) > 0.1;
          st[i].centre = out[i].centre_vox;
          st[i].radius = out[i].radius_vox;
        }
      for (std::size_t i = 0; i < n; ++i) {
        redo[i] = 0;
        for (Neighbour& nb : nbs[i]) {
          // The neighbour's surface facing this sphere moved by more than kRedoShift.
          const std::size_t j = nb.index;
          const Vec3 u = (st[i].centre - first[j].centre).normalized();
          const double shift = (st[j].centre - first[j].centre).dot(u) + st[j].radius - first[j].radius;
          redo[i] = redo[i] || (moved[j] && std::abs(shift) > kRedoShift);
          nb.centre = st[j].centre;
          nb.radius = st[j].radius;
        }
      }
#pragma omp parallel for schedule(dynamic, 16)
      for (std::size_t i = 0; i < n; ++i)
        if (moved[i]) balls[i] = NeighbourBall(st[i].radius, std::max(0.3, data_sigma));
    }
    if (model) {
      // A second look at the outliers: an interior sphere whose centre uncertainty times its radius
      // (about constant for one scan's noise and blur: the Cramer-Rao bound of a shell goes as 1/R)
      // exceeds kOutlierRatio times the median is refitted, with the final neighbours, from its
      // distance maximum and from its profile fit. A refit that is no longer an outlier and lies more
      // than kOutlierMove away replaces the fit (the smaller uncertainty of the two where both do),
      // and the sphere's neighbours are refitted once with it. A fit can settle in the wrong basin of
      // the rounds' masks: on an independent PSF 1.5, SNR 10 packing (one noise realisation of four)
      // a sphere stood 0.71 voxel off with 2.5x the median uncertainty, refitted 0.16; smaller
      // moves (0.01-0.09 voxel, a different mask of equal merit) are left alone: taking them made
      // the SNR 50 renders worse (docs/segmentation.md).
      constexpr double kOutlierRatio = 2.0, kOutlierMove = 0.2;
      const double q_max = kOutlierRatio * MedianInteriorQ();
      std::vector<char> repaired(n, 0);
#pragma omp parallel for schedule(dynamic, 1)
      for (std::size_t i = 0; i < n; ++i) {
        RefinedSphere& r = out[i];
        if (!(q_max > 0.0) || !r.valid || !ok[i] || !interior(r) || !(r.centre_sigma_vox * r.radius_vox > q_max)) continue;
        const std::pair<Vec3, double> starts[2] = {{cand[i].centre_vox, cand[i].radius_vox},
                                                   {profile_fits[i].centre, profile_fits[i].radius}};
        double best = std::numeric_limits<double>::infinity();
        const Vec3 was = r.centre_vox;
        for (const auto& [c0, r0] : starts) {
          VoxelFitResult f;
          if (!VoxelFit(v, smp, nbs[i], balls, fit_settings, c0, r0, &f) || !(f.centre_sigma * f.radius <= q_max) ||
              !(f.centre_sigma < best) || (f.centre - was).norm() <= kOutlierMove)
            continue;
          best = f.centre_sigma;
          store(&r, &f);
          repaired[i] = 1;
        }
      }
      std::vector<char> refit(n, 0);
      for (std::size_t i = 0; i < n; ++i) {
        if (!repaired[i]) continue;
        ++rs.outliers_refitted;
        st[i].centre = out[i].centre_vox;
        st[i].radius = out[i].radius_vox;
        balls[i] = NeighbourBall(st[i].radius, std::max(0.3, data_sigma));
      }
      for (std::size_t i = 0; i < n; ++i)
        for (Neighbour& nb : nbs[i])
          if (repaired[nb.index]) {
            nb.centre = st[nb.index].centre;
            nb.radius = st[nb.index].radius;
            refit[i] = out[i].valid && ok[i] && !repaired[i];
          }
#pragma omp parallel for schedule(dynamic, 1)
      for (std::size_t i = 0; i < n; ++i) {
        if (!refit[i]) continue;
        RefinedSphere& r = out[i];
        VoxelFitResult f;
        if (VoxelFit(v, smp, nbs[i], balls, fit_settings, r.centre_vox, r.radius_vox, &f)) store(&r, &f);
      }
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (!out[i].valid) continue;
      RefinedSphere& r = out[i];
      if (ok[i] && st[i].weak) {
        if (CrossesFaces(v, r.centre_vox, r.radius_vox)) r.flags |= kParticleTouchesBorder;
      } else if (!ok[i] && st[i].weak) {
        r.valid = false;  // too few profiles and no voxel fit: no sphere found here
      }
      if (i >= n_candidates && r.valid) {
        const std::vector<Vec3>& blocks = solid_blocks[i - n_candidates];
        std::size_t held = 0;
        for (const Vec3& q : blocks) held += (q - r.centre_vox).norm() < r.radius_vox;
        if (2 * held < blocks.size()) r.valid = false;
      }
      // With modelled neighbours the voxel fit is the measurement and the flag says whether it
      // converged: a sphere kept for it from few profiles (flagged above) is cleared, and one where
      // the profile fit stands flagged (in dense packings the profile fits it did not follow were the
      // ones off by 2-4 voxels; 0.21 voxel was the worst voxel fit on the R 10 packing at blur 1.5, SNR 5).
      if (model && r.valid) {
        if (ok[i]) r.flags &= ~static_cast<std::uint32_t>(kParticlePoorFit);
        else r.flags |= kParticlePoorFit;
      }
    }
  } else {
    for (std::size_t i = 0; i < n; ++i)
      if (st[i].weak) out[i].valid = false;
  }
  // Duplicates: two fits of which one has its centre inside the other sphere. Two candidates that
  // converged on one sphere lie within a fraction of its radius; a candidate from a sphere's fat neck
  // or lens whose fit did not converge stands as its profile fit inside the sphere (the noise-free
  // render of the bundled sample, scan 4: a radius-9 fit 8.5 voxels from the centre of a radius-14
  // sphere). Neither is a particle of a sintered packing: a sphere whose centre lies inside another has
  // lost more than half of itself to the overlap. Of the two, the one whose voxel fit converged (with
  // modelled neighbours: not flagged poor fit), then the one with more inlier profiles, is kept.
  const auto better = [&](const RefinedSphere& a, const RefinedSphere& b) {
    const bool ga = !(a.flags & kParticlePoorFit), gb = !(b.flags & kParticlePoorFit);
    if (ga != gb) return ga;
    return a.num_profiles > b.num_profiles;
  };
  // Pairs in index order (i, then j > i), each sphere's partners found on a grid of cells of the
  // largest radius (all pairs took ~10 s for the ~95,000 spheres of a 2048^3 scan).
  double r_max = 0.0;
  for (const auto& r : out)
    if (r.valid) r_max = std::max(r_max, r.radius_vox);
  // Two fits that both cross the volume's faces are duplicates closer than kBorderDuplicate (r_i + r_j)
  // (a neck a/R ~ 0.71 between equal spheres, beyond sintering): pieces of one sphere cut by an edge
  // or corner, fitted from several candidates (an independent render at SNR 5: three fits of one
  // edge sphere, 4.8-8.7 voxels from its centre, were its only fits).
  constexpr double kBorderDuplicate = 0.7;
  const auto crosses_faces = [&](const RefinedSphere& r) { return CrossesFaces(v, r.centre_vox, r.radius_vox); };
  CentreGrid grid(std::max(1.0, 2.0 * kBorderDuplicate * r_max));  // cells hold every pair either rule takes
  for (std::size_t i = 0; i < n; ++i)
    if (out[i].valid) grid.Add(out[i].centre_vox, i);
  std::vector<std::size_t> partners;
  for (std::size_t i = 0; i < n; ++i) {
    if (!out[i].valid) continue;
    partners.clear();
    grid.ForNear(out[i].centre_vox, [&](std::size_t j) {
      if (j <= i) return;
      const double d = (out[i].centre_vox - out[j].centre_vox).norm();
      if (d < std::max(out[i].radius_vox, out[j].radius_vox) ||
          (d < kBorderDuplicate * (out[i].radius_vox + out[j].radius_vox) && crosses_faces(out[i]) && crosses_faces(out[j])))
        partners.push_back(j);
    });
    std::sort(partners.begin(), partners.end());
    for (std::size_t j : partners) {
      if (!out[j].valid) continue;
      if (better(out[j], out[i])) {
        out[i].valid = false;
        break;
      }
      out[j].valid = false;
    }
  }
  for (std::size_t i = 0; i < out.size(); ++i) {
    if (i < n_candidates) rs.rejected += out[i].valid ? 0 : 1;
    else rs.from_unexplained_solid += out[i].valid ? 1 : 0;
  }
  PropagateNeighbourErrors(&out);
  return out;
}

void PropagateNeighbourErrors(std::vector<RefinedSphere>* spheres) {
  std::vector<RefinedSphere>& s = *spheres;
  const std::size_t n = s.size();
  std::vector<double> vc(n), vr(n);
  for (std::size_t i = 0; i < n; ++i) {
    vc[i] = s[i].centre_sigma_vox * s[i].centre_sigma_vox;
    vr[i] = s[i].radius_sigma_vox * s[i].radius_sigma_vox;
  }
  for (int sweep = 0; sweep < 2; ++sweep) {
    std::vector<double> nc(n), nr(n);
    for (std::size_t i = 0; i < n; ++i) {
      nc[i] = s[i].centre_sigma_vox * s[i].centre_sigma_vox;
      nr[i] = s[i].radius_sigma_vox * s[i].radius_sigma_vox;
      if (!s[i].valid) continue;
      for (const NeighbourSensitivity& a : s[i].sensitivity) {
        if (a.index >= n || !s[a.index].valid) continue;
        nc[i] += (a.cc * vc[a.index] + a.cr * vr[a.index]) / 3.0;
        nr[i] += a.rc * vc[a.index] + a.rr * vr[a.index];
      }
    }
    vc.swap(nc);
    vr.swap(nr);
  }
  for (std::size_t i = 0; i < n; ++i) {
    s[i].centre_sigma_marginal_vox = s[i].sensitivity.empty() ? s[i].centre_sigma_vox : std::sqrt(vc[i]);
    s[i].radius_sigma_marginal_vox = s[i].sensitivity.empty() ? s[i].radius_sigma_vox : std::sqrt(vr[i]);
  }
}

template std::vector<RefinedSphere> RefineSpheres(const Volume<std::uint8_t>&, const std::vector<Candidate>&,
                                                  const GreyLevels&, const RefineOptions&, RefineStats*,
                                                  const ProgressCallback&);
template std::vector<RefinedSphere> RefineSpheres(const Volume<std::uint16_t>&, const std::vector<Candidate>&,
                                                  const GreyLevels&, const RefineOptions&, RefineStats*,
                                                  const ProgressCallback&);
template std::vector<RefinedSphere> RefineSpheres(const Volume<float>&, const std::vector<Candidate>&,
                                                  const GreyLevels&, const RefineOptions&, RefineStats*,
                                                  const ProgressCallback&);

}  // namespace tomosinter
