#include "segmentation/refine.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <unordered_map>

#include <Eigen/Dense>

#include "core/units.h"
#include "segmentation/sampler.h"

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

namespace {
double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}
}  // namespace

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
  return std::clamp(n, o.min_directions, o.max_directions);
}

struct Neighbour {
  Vec3 centre;
  double radius;
  std::size_t index;  // into the sphere list
};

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
    if (scarce && o_.voxel_fit && o_.model_neighbours && 2 * usable < n_dir) {
      // Most directions meet neighbours (dense packings, 6-10 contacts) or the border: too few
      // profiles to fit, but no evidence against a sphere. The state stands for the voxel fit, which
      // models the neighbours and decides (the sphere is rejected where it fails).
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
    if (scarce || moved > 0.5 * st.r_peak + 2.0 || fit.radius < 0.5 * st.r_peak - 1.0 ||
        fit.radius > 1.5 * st.r_peak + 2.0)
      return out;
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

std::vector<std::vector<Neighbour>> FindNeighbours(const std::vector<State>& st, double margin, double extra) {
  std::vector<std::vector<Neighbour>> out(st.size());
  double rmax = 0.0;
  for (const auto& s : st)
    if (s.valid) rmax = std::max(rmax, s.radius);
  if (rmax <= 0) return out;
  const double cell = 2.0 * rmax * (1.0 + margin) + extra;
  auto key = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    return (x & 0x1FFFFF) | ((y & 0x1FFFFF) << 21) | ((z & 0x1FFFFF) << 42);
  };
  std::unordered_map<std::int64_t, std::vector<std::size_t>> grid;
  auto cell_of = [&](const Vec3& p) { return (p / cell).array().floor().cast<std::int64_t>().eval(); };
  for (std::size_t i = 0; i < st.size(); ++i) {
    if (!st[i].valid) continue;
    const auto c = cell_of(st[i].centre);
    grid[key(c(0), c(1), c(2))].push_back(i);
  }
  for (std::size_t i = 0; i < st.size(); ++i) {
    if (!st[i].valid) continue;
    const auto c = cell_of(st[i].centre);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          auto it = grid.find(key(c(0) + dx, c(1) + dy, c(2) + dz));
          if (it == grid.end()) continue;
          for (std::size_t j : it->second) {
            if (j == i) continue;
            const double dist = (st[j].centre - st[i].centre).norm();
            if (dist < (st[i].radius + st[j].radius) * (1.0 + margin) + extra)
              out[i].push_back({st[j].centre, st[j].radius, j});
          }
        }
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

namespace {

// Grey value (solid fraction) at distance u from the centre of a ball of radius R blurred by an
// isotropic 3-D Gaussian sigma (exact radial integral of the Gaussian over the ball), with its
// derivatives in u, R and sigma.
struct BallValue {
  double f, du, dr, ds;
};
BallValue BlurredBall(double u_in, double r, double s) {
  const double u = std::max(u_in, 1e-3);
  const double c = 1.0 / std::sqrt(2.0 * kPi);
  const double k = 1.0 / (std::sqrt(2.0) * s), s2 = s * s;
  const double e1 = std::exp(-0.5 * (u - r) * (u - r) / s2), e2 = std::exp(-0.5 * (u + r) * (u + r) / s2);
  const double g = c * s / u;
  BallValue b;
  b.f = 0.5 * (std::erf((r - u) * k) + std::erf((r + u) * k)) - g * (e1 - e2);
  b.du = c / s * (e2 - e1) + g / u * (e1 - e2) + g * ((u - r) * e1 - (u + r) * e2) / s2;
  b.dr = c * r / (u * s) * (e1 - e2);
  b.ds = -c * ((r - u) * e1 + (r + u) * e2) / s2 - c / u * (e1 - e2) -
         g * (e1 * (u - r) * (u - r) - e2 * (u + r) * (u + r)) / (s2 * s);
  return b;
}

// Radial profile of the blurred ball at fixed (R, sigma) tabulated over t = u - R (step h, linear
// interpolation): one exact evaluation per table node and iteration instead of one per voxel. The
// profile's error (<= h^2 / 8 |f''| ~ 1e-4 of the contrast at h = 1/32, sigma >= 0.2) is far below
// the noise; the derivatives only steer Gauss-Newton, their interpolation error does not move the
// fixed point.
class BallTable {
 public:
  static constexpr double kStep = 1.0 / 32.0;
  void Build(double r, double s, double t_lo, double t_hi) {
    t0_ = t_lo;
    const int n = static_cast<int>(std::ceil((t_hi - t_lo) / kStep)) + 2;
    v_.resize(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) {
      const double u = r + t_lo + k * kStep;
      v_[k] = BlurredBall(u, r, s);
    }
    last_ = n - 1.000001;
  }
  // t must lie in [t_lo, t_hi] of the last Build (clamped otherwise).
  BallValue At(double t) const {
    const double x = std::clamp((t - t0_) * (1.0 / kStep), 0.0, last_);
    const int k = static_cast<int>(x);
    const double w = x - k;
    const BallValue& a = v_[k];
    const BallValue& b = v_[k + 1];
    return {a.f + w * (b.f - a.f), a.du + w * (b.du - a.du), a.dr + w * (b.dr - a.dr), a.ds + w * (b.ds - a.ds)};
  }

 private:
  double t0_ = 0.0, last_ = 0.0;
  std::vector<BallValue> v_;
};

// Blurred ball of one neighbour, tabulated once per particle over t = u - R (step 1/16 voxel, value
// only: the neighbours are fixed during a sphere's fit); 1 below the table, 0 beyond it.
class NeighbourBall {
 public:
  static constexpr double kStep = 1.0 / 16.0;
  NeighbourBall() = default;
  NeighbourBall(double r, double s) : reach_(4.0 * s + 0.5), t0_(-reach_) {
    const int n = static_cast<int>(std::ceil(2.0 * reach_ / kStep)) + 2;
    f_.resize(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) f_[k] = static_cast<float>(BlurredBall(std::max(0.0, r + t0_ + k * kStep), r, s).f);
  }
  double reach() const { return reach_; }  // |t| beyond which the value is 1 (inside) or 0
  double At(double t) const {
    const double x = (t - t0_) * (1.0 / kStep);
    if (x <= 0) return 1.0;
    const int k = static_cast<int>(x);
    if (k >= static_cast<int>(f_.size()) - 1) return 0.0;
    const double w = x - k;
    return f_[k] + w * (f_[k + 1] - f_[k]);
  }

 private:
  double reach_ = 0.0, t0_ = 0.0;
  std::vector<float> f_;
};

// Pairs with a surface gap below this (voxels) may be joined by a neck (a neck needs contact; the
// margin covers the fit error of the starting spheres); other neighbours have no lens and no fillet.
constexpr double kNeckGap = 1.0;

// Shell voxel: offset from the fit's starting centre, normalised grey value f and the modelled
// solid g of the neighbours' blurred balls there (fixed during the fit).
struct ShellVoxel {
  float dx, dy, dz, f, g;
};

// Voxels of the shell |q - c| - R in [-band, band] of a sphere, in raster order, each with the sum of
// its neighbours' blurred balls g (the blurred union of disjoint solids is the sum of their blurred
// indicators, so a neighbour that does not overlap the sphere is modelled exactly and none of its
// voxels is lost). Where two solids overlap or are joined by a neck the sum is wrong (lens counted
// twice, fillet missing): `zone_of` gets, per voxel, the nearest neighbour in the spheroidal
// coordinate s = |q - c| + |q - c_k| - R - R_k (s <= 0 in the lens, small on a neck's fillet, which
// lies between the two surfaces) and `zone_s` its s, for the neck-zone masking (MaskAnomalies);
// -1 where no neighbour is within s < s_max. Each row's x extent is solved from the two shell radii.
template <typename T>
std::vector<ShellVoxel> CollectShell(const Volume<T>& v, const Sampler<T>& smp, const std::vector<Neighbour>& nb,
                                     const std::vector<const NeighbourBall*>& balls, const Vec3& c, double radius,
                                     double band, double s_max, bool model, std::vector<std::int16_t>* zone_of,
                                     std::vector<float>* zone_s) {
  std::vector<ShellVoxel> out;
  zone_of->clear();
  zone_s->clear();
  const double r_out = radius + band, r_in = std::max(0.0, radius - band);
  const std::int64_t z_lo = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(c.z() - r_out)));
  const std::int64_t z_hi = std::min<std::int64_t>(v.nz() - 1, static_cast<std::int64_t>(std::floor(c.z() + r_out)));
  const std::int64_t y_lo = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(c.y() - r_out)));
  const std::int64_t y_hi = std::min<std::int64_t>(v.ny() - 1, static_cast<std::int64_t>(std::floor(c.y() + r_out)));
  const std::size_t expect = static_cast<std::size_t>(4.0 * kPi * radius * radius * 2.0 * band * 1.1) + 64;
  out.reserve(expect);
  zone_of->reserve(expect);
  zone_s->reserve(expect);
  struct Cut {
    double lo, hi;
    int k;
  };
  std::vector<Cut> cut;  // x intervals of this row within a neighbour's reach
  for (std::int64_t z = z_lo; z <= z_hi; ++z)
    for (std::int64_t y = y_lo; y <= y_hi; ++y) {
      const double dy = y - c.y(), dz = z - c.z();
      const double rho2 = dy * dy + dz * dz;
      if (rho2 > r_out * r_out) continue;
      const double w_out = std::sqrt(r_out * r_out - rho2);
      const double w_in = rho2 < r_in * r_in ? std::sqrt(r_in * r_in - rho2) : -1.0;
      cut.clear();
      for (std::size_t k = 0; k < nb.size(); ++k) {
        const Neighbour& n = nb[k];
        // Reach: the neighbour's blurred ball, or, for a neighbour that touches or overlaps (a neck
        // needs contact), its neck zone (s < s_max implies |q - c_k| < R_k + s_max + band).
        const bool touching = (n.centre - c).norm() - n.radius - radius < kNeckGap;
        const double reach = !model   ? n.radius + band
                             : touching ? n.radius + std::max(balls[k]->reach(), s_max + band)
                                        : n.radius + balls[k]->reach();
        const double e2 = reach * reach - (y - n.centre.y()) * (y - n.centre.y()) - (z - n.centre.z()) * (z - n.centre.z());
        if (e2 > 0) cut.push_back({n.centre.x() - std::sqrt(e2), n.centre.x() + std::sqrt(e2), static_cast<int>(k)});
      }
      const std::int64_t x_lo = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(c.x() - w_out)));
      const std::int64_t x_hi = std::min<std::int64_t>(v.nx() - 1, static_cast<std::int64_t>(std::floor(c.x() + w_out)));
      for (std::int64_t x = x_lo; x <= x_hi; ++x) {
        const double dx = x - c.x();
        if (w_in > 0 && std::abs(dx) < w_in) {  // inside the inner radius: jump to the far side
          x = static_cast<std::int64_t>(std::ceil(c.x() + w_in)) - 1;
          continue;
        }
        double g = 0.0, best_s = s_max;
        int zone = -1;
        if (!model) {  // masking: voxels within R_k + band of a neighbour are left out
          bool masked = false;
          for (const Cut& iv : cut) masked = masked || (x > iv.lo && x < iv.hi);
          if (masked) continue;
        } else if (!cut.empty()) {
          const double u = std::sqrt(dx * dx + rho2);
          for (const Cut& iv : cut) {
            if (x <= iv.lo || x >= iv.hi) continue;
            const Neighbour& n = nb[iv.k];
            const double uk = (Vec3(x, y, z) - n.centre).norm();
            g += balls[iv.k]->At(uk - n.radius);
            const double sk = u + uk - radius - n.radius;  // >= s_max for a neighbour that does not touch
            if (sk < best_s) best_s = sk, zone = iv.k;
          }
        }
        out.push_back({static_cast<float>(dx), static_cast<float>(dy), static_cast<float>(dz),
                       static_cast<float>(smp.Voxel(x, y, z)), static_cast<float>(g)});
        zone_of->push_back(static_cast<std::int16_t>(zone));
        zone_s->push_back(static_cast<float>(best_s));
      }
    }
  return out;
}

using Vec7 = Eigen::Matrix<double, 7, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;
using Mat7 = Eigen::Matrix<double, 7, 7>;

// Normal equations of the blurred-ball model A + B (ball + g) over voxels[0], voxels[stride], ...
// (g: the neighbours' modelled solid); p = (offset of the centre from the shell's origin, R, A, B, sigma). scale > 0: Tukey loss at 4.685 scale, else least
// squares. The gradient is sum psi(r) J; the curvature sum w(r) J J^T (IRLS: robust start, but only
// linear convergence, ~0.2 per step, as the weights follow the residuals) or, with newton, the
// loss's exact curvature sum psi'(r) J J^T (Gauss-Newton on the M-estimator: quadratic convergence
// near the optimum, where it is positive definite). n counts the voxels inside the Tukey cut-off.
// kHessian = false: the gradient and sums only (jtj stays zero), for a chord step.
struct NormalEq {
  Mat7 jtj = Mat7::Zero();
  Vec7 jtr = Vec7::Zero();
  double n = 0.0, sum_psi2 = 0.0, sum_dpsi = 0.0;
};
template <bool kHessian = true>
NormalEq Accumulate(const std::vector<ShellVoxel>& vox, std::size_t stride, const Vec7& p, const BallTable& table,
                    double scale, bool newton) {
  // Lower triangle accumulated by hand (28 terms; Eigen's rank update is not inlined here).
  double h[28] = {}, g[7] = {}, n = 0.0, sum_psi2 = 0.0, sum_dpsi = 0.0;
  const double inv_c2 = scale > 0 ? 1.0 / (4.685 * 4.685 * scale * scale) : 0.0;
  const double px = p(0), py = p(1), pz = p(2), pr = p(3), pa = p(4), pb = p(5);
  const std::size_t count = vox.size();
  for (std::size_t i = 0; i < count; i += stride) {
    const ShellVoxel& q = vox[i];
    const double dx = q.dx - px, dy = q.dy - py, dz = q.dz - pz;
    const double u = std::sqrt(dx * dx + dy * dy + dz * dz);
    const BallValue b = table.At(u - pr);
    const double r = pa + pb * (b.f + q.g) - q.f;
    const double t2 = r * r * inv_c2;
    if (t2 >= 1.0) continue;
    const double w = (1 - t2) * (1 - t2), dpsi = (1 - t2) * (1 - 5 * t2);
    const double wh = newton ? dpsi : w, wr = w * r;
    const double cu = -pb * b.du / std::max(u, 1e-9);
    const double j[7] = {cu * dx, cu * dy, cu * dz, pb * b.dr, 1.0, b.f + q.g, pb * b.ds};
    int k = 0;
    for (int a = 0; a < 7; ++a) {
      const double wa = wh * j[a];
      g[a] += wr * j[a];
      if constexpr (kHessian)
        for (int c = 0; c <= a; ++c) h[k++] += wa * j[c];
    }
    n += 1.0;
    sum_psi2 += wr * wr;
    sum_dpsi += dpsi;
  }
  NormalEq ne;
  int k = 0;
  for (int a = 0; a < 7; ++a) {
    ne.jtr(a) = g[a];
    for (int c = 0; c <= a; ++c, ++k) ne.jtj(a, c) = ne.jtj(c, a) = h[k];
  }
  ne.n = n;
  ne.sum_psi2 = sum_psi2;
  ne.sum_dpsi = sum_dpsi;
  return ne;
}

// Robust residual scale (1.4826 MAD about 0) over voxels[0], voxels[stride], ...
double ResidualScale(const std::vector<ShellVoxel>& vox, std::size_t stride, const Vec7& p, const BallTable& table,
                     std::vector<double>& buf) {
  buf.clear();
  for (std::size_t i = 0; i < vox.size(); i += stride) {
    const ShellVoxel& q = vox[i];
    const double u = Vec3(q.dx - p(0), q.dy - p(1), q.dz - p(2)).norm();
    buf.push_back(std::abs(p(4) + p(5) * (table.At(u - p(3)).f + q.g) - q.f));
  }
  return std::max(1e-4, 1.4826 * Median(buf));
}

// Cube-map cell of a direction (n x n cells per face) and the unit direction of a cell's centre.
int CubeCell(double x, double y, double z, int n) {
  const double ax = std::abs(x), ay = std::abs(y), az = std::abs(z);
  int face;
  double u, w, m;
  if (ax >= ay && ax >= az) face = x > 0 ? 0 : 1, m = ax, u = y, w = z;
  else if (ay >= az) face = y > 0 ? 2 : 3, m = ay, u = x, w = z;
  else face = z > 0 ? 4 : 5, m = az, u = x, w = y;
  if (m <= 0) return 0;
  const int iu = std::clamp(static_cast<int>((u / m + 1.0) * 0.5 * n), 0, n - 1);
  const int iw = std::clamp(static_cast<int>((w / m + 1.0) * 0.5 * n), 0, n - 1);
  return (face * n + iu) * n + iw;
}
Vec3 CubeCellCentre(int cell, int n) {
  const int face = cell / (n * n), iu = (cell / n) % n, iw = cell % n;
  const double u = (iu + 0.5) * 2.0 / n - 1.0, w = (iw + 0.5) * 2.0 / n - 1.0, sg = face % 2 == 0 ? 1.0 : -1.0;
  Vec3 d = face < 2 ? Vec3(sg, u, w) : face < 4 ? Vec3(u, sg, w) : Vec3(u, w, sg);
  return d.normalized();
}

// Flags the shell voxels where the sphere-plus-neighbours model cannot hold, found from the residuals
// (data - model) of the current fit p.
// 1. Neck zones: per neighbour k, the residuals binned by s (0.5 voxel bins; s <= 0 is the lens,
//    counted twice by the sum of balls; a neck's fillet is solid the model lacks, at small s). The
//    zone is s below the upper edge of the last bin whose mean differs from 0 by more than 4
//    standard errors, plus sigma for the blurred tail under the detection limit. A neighbour
//    without lens or neck leaves every bin at noise level and costs no voxel; the zone grows with
//    the actual neck (no assumed neck size, no fixed distance).
// 2. Patches: cube-map cells of about max(2, 2 sigma) voxels on the sphere (the blurred footprint
//    of a marker hole); each cell's residual sum, less the smooth part fitted over all cells
//    (monopole and dipole: the radius and centre errors of p), in units of its noise; a cell beyond
//    4 robust sigmas of these (a marker hole, an unmodelled contact, an artefact: Tukey weights
//    reject only its core, its blurred halo stays inside the cut-off and pulls the centre) is
//    removed with its half-diagonal plus 2 sigma + 0.5 voxel (the halo). Nothing is removed when
//    more than a tenth of the cells are outliers (the model itself is wrong there).
std::vector<char> MaskAnomalies(const std::vector<ShellVoxel>& vox, const std::vector<std::int16_t>& zone_of,
                                const std::vector<float>& zone_s, int num_nb, const Vec7& p, const BallTable& table,
                                double sigma, double s_lo, double s_max, std::vector<double>& buf) {
  const std::size_t n = vox.size();
  std::vector<float> res(n);
  for (std::size_t i = 0; i < n; ++i) {
    const ShellVoxel& q = vox[i];
    const double u = Vec3(q.dx - p(0), q.dy - p(1), q.dz - p(2)).norm();
    res[i] = static_cast<float>(q.f - (p(4) + p(5) * (table.At(u - p(3)).f + q.g)));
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
  constexpr double kBin = 0.5;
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
        if (c >= 8 && std::abs(sum[k * bins + b]) > 4.0 * s0 * std::sqrt(c)) {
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
  std::vector<int> cell_of(n);
  for (std::size_t i = 0; i < n; ++i) {
    const ShellVoxel& q = vox[i];
    cell_of[i] = CubeCell(q.dx - p(0), q.dy - p(1), q.dz - p(2), m);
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
    num_out = 0;
    for (int c : use) {
      outlier[c] = std::abs(z[c]) > 4.0 * sz;
      num_out += outlier[c];
    }
  }
  if (num_out > 0 && 10 * num_out <= static_cast<int>(use.size())) {
    std::vector<Vec3> out_dir;
    for (int c : use)
      if (outlier[c]) out_dir.push_back(centre_dir[c]);
    const double reach = (std::sqrt(2.0) / m * rad + 2.0 * sigma + 0.5) / rad;  // chord on the unit sphere
    const double reach2 = reach * reach;
    for (std::size_t i = 0; i < n; ++i) {
      if (drop[i]) continue;
      const ShellVoxel& q = vox[i];
      const Vec3 d = Vec3(q.dx - p(0), q.dy - p(1), q.dz - p(2)).normalized();
      for (const Vec3& o : out_dir)
        if ((d - o).squaredNorm() < reach2) {
          drop[i] = 1;
          break;
        }
    }
  }
  return drop;
}

// Final sub-voxel fit of the blurred-ball model A + B (ball(|q - c|; R, sigma) + g) to the voxels of
// the sphere's shell (|q - c| - R within 3 sigma + 1), Gauss-Newton with Tukey weights; g is the
// neighbours' blurred balls (their spheres from the profile fit, fixed), so the voxels next to a
// neighbour are modelled rather than masked: in a random packing with 6-10 contacts a mask of
// R_k + 3 sigma + 1 about every neighbour left too little of the shell. Lenses, neck fillets and
// marker holes, which the model lacks, are found from the residuals after a first fit on a subset
// and removed (MaskAnomalies), then the fit is finished on the rest.
// Uses every voxel of the edge, not one sample per profile: the noise-limited error shrinks to
// about the Cramer-Rao bound of the shell, and the model has no curvature bias.
// Cost: the profile (R, sigma) go into a tabulated radial profile per iteration (BallTable, no
// exp/erf per voxel); the IRLS iterations from the profile fit's start run on a regular subset of
// ~kSubset voxels (7 parameters; the start is within a few 0.1 voxel); then, on the whole shell, one
// Newton step of the Tukey M-estimator at a fixed scale and chord steps until the centre/radius
// update (or the next one predicted) is below 1e-4 voxel: typically 1.5 passes over the shell.
template <typename T>
bool VoxelFit(const Volume<T>& v, const Sampler<T>& smp, const std::vector<Neighbour>& nb,
              const std::vector<NeighbourBall>& balls, double sigma, bool model, Vec3* centre, double* radius,
              double* centre_sigma, double* radius_sigma) {
  constexpr std::size_t kSubset = 2500;
  constexpr int kSubsetIterations = 12, kFullIterations = 4, kMaskedIterations = 3;
  Vec7 p;
  p << 0.0, 0.0, 0.0, *radius, 0.0, 1.0, std::max(0.3, sigma);
  const double band = 3.0 * p(6) + 1.0;
  // Neck zones are sought up to s_max: the fillet of a neck a/R = 0.6 between spheres of radius R
  // lies within s < 0.4 R (0.25 R at a/R = 0.5), its blurred halo within 3 sigma + 1 more.
  double r_min = *radius;
  for (const Neighbour& n : nb) r_min = std::min(r_min, n.radius);
  const double s_lo = -2.0 * band - 2.0, s_max = 0.4 * r_min + band;
  std::vector<const NeighbourBall*> nb_balls(nb.size());
  for (std::size_t k = 0; k < nb.size(); ++k) nb_balls[k] = &balls[nb[k].index];
  std::vector<std::int16_t> zone_of;
  std::vector<float> zone_s;
  std::vector<ShellVoxel> vox =
      CollectShell(v, smp, nb, nb_balls, *centre, *radius, band, s_max, model, &zone_of, &zone_s);
  if (vox.size() < 200) return false;
  std::size_t sub = std::max<std::size_t>(1, vox.size() / kSubset);
  // Table range: the shell's t range plus the moves the acceptance test below allows.
  const double t_lo = -band - 2.5, t_hi = band + 2.5;
  BallTable table;
  std::vector<double> buf;
  // Step from the normal equations; < 0 when they are singular or not positive definite.
  auto step = [&](const NormalEq& ne) {
    const Eigen::LDLT<Mat7> ldlt(ne.jtj);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0).all()) return -1.0;
    const Vec7 d = ldlt.solve(-ne.jtr);
    if (!d.allFinite()) return -1.0;
    p += d;
    p(6) = std::clamp(p(6), 0.2, 5.0);
    return d.head<4>().norm();
  };
  // IRLS on the subset (least squares for two steps, then Tukey).
  for (int it = 0; it < kSubsetIterations; ++it) {
    table.Build(p(3), p(6), t_lo, t_hi);
    const double scale = it < 2 ? 0.0 : ResidualScale(vox, sub, p, table, buf);
    const double moved = step(Accumulate(vox, sub, p, table, scale, false));
    if (moved < 0 || std::abs(p(3) - *radius) > 2.0 || p.head<3>().norm() > 2.0) return false;
    if (moved < 1e-3 && it >= 3) break;
  }
  table.Build(p(3), p(6), t_lo, t_hi);
  // Anomalies from the residuals of the subset fit, then refit; repeated once from the whole shell
  // with the refined parameters where the refit moved the centre or radius by more than 0.1 voxel
  // (a start off by a few 0.1 voxel shows as spurious zones and patches).
  const std::vector<ShellVoxel> all = model ? std::move(vox) : std::vector<ShellVoxel>();
  if (model) vox = all;
  for (int round = 0; round < (model ? 2 : 0); ++round) {
    table.Build(p(3), p(6), t_lo, t_hi);
    const std::vector<char> drop =
        MaskAnomalies(all, zone_of, zone_s, static_cast<int>(nb.size()), p, table, p(6), s_lo, s_max, buf);
    vox.clear();
    for (std::size_t i = 0; i < all.size(); ++i)
      if (!drop[i]) vox.push_back(all[i]);
    if (vox.size() < 200) return false;
    if (vox.size() == all.size()) break;
    sub = std::max<std::size_t>(1, vox.size() / kSubset);
    const Vec4 start = p.head<4>();
    const double scale = ResidualScale(vox, sub, p, table, buf);
    for (int it = 0; it < kMaskedIterations; ++it) {
      if (it > 0) table.Build(p(3), p(6), t_lo, t_hi);
      const double moved = step(Accumulate(vox, sub, p, table, scale, false));
      if (moved < 0 || std::abs(p(3) - *radius) > 2.0 || p.head<3>().norm() > 2.0) return false;
      if (moved < 1e-2) break;
    }
    if ((p.head<4>() - start).norm() < 0.1) break;
  }
  // Newton steps on the whole shell with the scale fixed (one objective, quadratic convergence: two
  // passes from the subset's optimum); an IRLS step where the Tukey curvature is not positive definite.
  table.Build(p(3), p(6), t_lo, t_hi);
  const double scale = ResidualScale(vox, sub, p, table, buf);
  NormalEq ne;
  double prev = 0.0;
  for (int it = 0; it < kFullIterations; ++it) {
    if (it > 0) table.Build(p(3), p(6), t_lo, t_hi);
    double moved = -1.0;
    if (it == 1) {
      // Chord step: the new gradient with the last curvature, which has barely changed after a
      // step of a few 0.01 voxel (about half the cost of a Newton pass, error ~ product of steps).
      const NormalEq g = Accumulate<false>(vox, 1, p, table, scale, true);
      ne.jtr = g.jtr;
      ne.n = g.n, ne.sum_psi2 = g.sum_psi2, ne.sum_dpsi = g.sum_dpsi;
      moved = step(ne);
    } else {
      ne = Accumulate(vox, 1, p, table, scale, true);
      moved = step(ne);
      if (moved < 0) {
        ne = Accumulate(vox, 1, p, table, scale, false);
        moved = step(ne);
      }
    }
    if (moved < 0) return false;
    // Done when this step, or the next one predicted from (super-)linear convergence
    // (e_k+1 <= e_k^2 / e_k-1), is below 1e-4 voxel.
    if (moved < 1e-4 || (it > 0 && moved * moved < 1e-4 * prev)) break;
    prev = moved;
  }
  // Accepted moves: 1 voxel from a profile fit, 2 with modelled neighbours (starts from too few profiles).
  const double accept = model ? 2.0 : 1.0;
  if (!p.allFinite() || p.head<3>().norm() > accept || std::abs(p(3) - *radius) > accept || p(5) < 0.5 || ne.n <= 7)
    return false;  // the profile fit stands where the voxel model does not converge nearby  // the profile fit stands where the voxel model does not converge nearby
  // M-estimator covariance (Huber 1981): s^2 H^-1 with s^2 = n sum psi^2 / ((n - 7) sum psi').
  const double s2 = ne.n * ne.sum_psi2 / ((ne.n - 7.0) * std::max(1e-12, ne.sum_dpsi));
  const Mat7 cov = s2 * ne.jtj.inverse();
  *centre += p.head<3>();
  *radius = p(3);
  *centre_sigma = std::sqrt(std::max(0.0, (cov(0, 0) + cov(1, 1) + cov(2, 2)) / 3.0));
  *radius_sigma = std::sqrt(std::max(0.0, cov(3, 3)));
  return true;
}

}  // namespace

template <typename T>
std::vector<RefinedSphere> RefineSpheres(const Volume<T>& v, const std::vector<Candidate>& candidates,
                                         const GreyLevels& levels, const RefineOptions& o, RefineStats* stats,
                                         const ProgressCallback& progress) {
  o.Check();
  RefineStats local;
  RefineStats& rs = stats ? *stats : local;
  rs = RefineStats{};
  const std::size_t n = candidates.size();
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
  // (3 sigma + 1); a candidate closer than half the larger radius is a duplicate, not a neighbour.
  if (o.voxel_fit && !rs.stopped) {
    const double data_sigma = std::sqrt(std::max(0.04, sigma_e * sigma_e - 1.0 / 6.0));
    const double band = 3.0 * std::max(0.3, data_sigma) + 1.0;
    const bool model = o.model_neighbours;
    auto nbs = model ? FindNeighbours(st, 0.0, 2.0 * band + 1.0)
                     : FindNeighbours(st, o.neighbour_margin, 2.0 * sigma_e + 1.0);
    std::vector<NeighbourBall> balls(n);
#pragma omp parallel for schedule(dynamic, 16)
    for (std::size_t i = 0; i < n; ++i)
      if (model && st[i].valid) balls[i] = NeighbourBall(st[i].radius, std::max(0.3, data_sigma));
    const Sampler<T> smp(v, levels, false);
    for (std::size_t i = 0; i < n && model; ++i)
      std::erase_if(nbs[i], [&](const Neighbour& nb) {
        return (nb.centre - st[i].centre).norm() < 0.5 * std::max(nb.radius, st[i].radius);
      });
    // Two rounds: the second refits, from its first result, every sphere facing which a neighbour's
    // surface moved by more than a quarter voxel in the first, with the neighbours' voxel-fitted
    // spheres (in dense packings the profile fits the first round models them with are off by a few
    // 0.1 voxel, and about a third of such an error leaks into the sphere's fit).
    std::vector<char> redo(n, 1), ok(n, 0);
    for (int round = 0; round < (model ? 2 : 1); ++round) {
#pragma omp parallel for schedule(dynamic, 4)
      for (std::size_t i = 0; i < n; ++i) {
        if (!out[i].valid || !redo[i]) continue;
        RefinedSphere& r = out[i];
        Vec3 c = r.centre_vox;
        double rad = r.radius_vox, cs = 0.0, rsg = 0.0;
        if (VoxelFit(v, smp, nbs[i], balls, data_sigma, model, &c, &rad, &cs, &rsg)) {
          r.centre_vox = c;
          r.radius_vox = rad;
          r.centre_sigma_vox = cs;
          r.radius_sigma_vox = rsg;
          ok[i] = 1;
        }
      }
      if (round == 1 || !model) break;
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
          // The neighbour's surface facing this sphere moved by more than a quarter voxel.
          const std::size_t j = nb.index;
          const Vec3 u = (st[i].centre - first[j].centre).normalized();
          const double shift = (st[j].centre - first[j].centre).dot(u) + st[j].radius - first[j].radius;
          redo[i] = redo[i] || (moved[j] && std::abs(shift) > 0.25);
          nb.centre = st[j].centre;
          nb.radius = st[j].radius;
        }
      }
#pragma omp parallel for schedule(dynamic, 16)
      for (std::size_t i = 0; i < n; ++i)
        if (moved[i]) balls[i] = NeighbourBall(st[i].radius, std::max(0.3, data_sigma));
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (!out[i].valid) continue;
      RefinedSphere& r = out[i];
      if (ok[i] && st[i].weak) {
        const Vec3 lo = r.centre_vox - Vec3::Constant(r.radius_vox), hi = r.centre_vox + Vec3::Constant(r.radius_vox);
        if (lo.x() < -0.5 || lo.y() < -0.5 || lo.z() < -0.5 || hi.x() > v.nx() - 0.5 || hi.y() > v.ny() - 0.5 ||
            hi.z() > v.nz() - 0.5)
          r.flags |= kParticleTouchesBorder;
      } else if (!ok[i] && st[i].weak) {
        r.valid = false;  // too few profiles and no voxel fit: no sphere found here
      }
    }
  } else {
    for (std::size_t i = 0; i < n; ++i)
      if (st[i].weak) out[i].valid = false;
  }
  // Duplicates (two candidates converged on one sphere): keep the one with more inlier profiles.
  for (std::size_t i = 0; i < n; ++i) {
    if (!out[i].valid) continue;
    for (std::size_t j = i + 1; j < n; ++j) {
      if (!out[j].valid) continue;
      const double dist = (out[i].centre_vox - out[j].centre_vox).norm();
      if (dist < 0.5 * std::max(out[i].radius_vox, out[j].radius_vox)) {
        if (out[j].num_profiles > out[i].num_profiles) {
          out[i].valid = false;
          break;
        }
        out[j].valid = false;
      }
    }
  }
  for (const auto& r : out) rs.rejected += r.valid ? 0 : 1;
  return out;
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
