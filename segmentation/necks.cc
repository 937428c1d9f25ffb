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

namespace tomosinter {

namespace {

// Accuracy of the blurred-sphere grey-value model, as a fraction of the contrast: the floor of the
// voxel noise the neck comparison assumes.
constexpr double kModelAccuracy = 0.01;

// 2 ln B at which the connected model is taken (Kass & Raftery 1995: "strong" evidence, posterior
// odds >= 20 with equal priors).
constexpr double kStrongEvidence = 6.0;
// Huber threshold of the bins' residuals (standard deviations) in the link-model fits.
constexpr double kHuber = 3.0;

// exp(-x) I0(x), x >= 0 (series below 30, asymptotic above).
double ScaledBesselI0(double x) {
  if (x < 30.0) return std::exp(-x) * std::cyl_bessel_i(0.0, x);
  const double t = 1.0 / (8.0 * x);
  return (1.0 + t + 4.5 * t * t + 37.5 * t * t * t) / std::sqrt(2.0 * kPi * x);
}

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

NeckFilletProfile::NeckFilletProfile(double r1, double r2, double d, double a_in) : a(a_in) {
  if (!(a > 0.0) || a >= std::min(r1, r2) || d <= 0.0) return;
  if (d < r1 + r2 && a <= IntersectionCircleRadius(r1, r2, d)) return;
  // Centre (z_t, a + rho) at distance r1 + rho from c_i and r2 + rho from c_j: z_t = z0 + k rho, and
  // z_t^2 + (a + rho)^2 = (r1 + rho)^2 is the quadratic A rho^2 + B rho + C = 0 (smallest root > 0).
  const double z0 = (d * d + r1 * r1 - r2 * r2) / (2.0 * d), k = (r1 - r2) / d;
  const double qa = k * k, qb = 2.0 * z0 * k + 2.0 * (a - r1), qc = z0 * z0 + a * a - r1 * r1;
  const double disc = qb * qb - 4.0 * qa * qc;
  if (disc < 0.0 || qc <= 0.0) return;
  const double root = -qb + std::sqrt(disc);
  if (root <= 0.0) return;
  rho = 2.0 * qc / root;
  if (!(rho > 0.0) || !std::isfinite(rho)) return;
  z_t = z0 + k * rho;
  t_lo = z_t * r1 / (r1 + rho);                 // tangent point on sphere i
  t_hi = d - (d - z_t) * r2 / (r2 + rho);       // tangent point on sphere j
  valid = t_lo < t_hi;
}

double NeckFilletProfile::Radius(double t) const {
  if (!valid || t < t_lo || t > t_hi) return 0.0;
  const double u = t - z_t;
  return a + rho - std::sqrt(std::max(0.0, rho * rho - u * u));
}

std::vector<double> DiscBlurTable(double disc, double sigma, double r_max, double dr) {
  // Q(s): probability that a point at distance s from the axis, blurred by N(0, sigma^2 I_2), lands
  // inside the disc (Rice CDF). T(r) = int_0^r 2 pi s Q(s) ds: in-disc mass of a blurred disc.
  const int n = static_cast<int>(std::ceil(r_max / dr)) + 2;
  const int nrho = 160;
  const double drho = disc / nrho;
  std::vector<double> q(n);
  for (int k = 0; k < n; ++k) {
    const double sv = k * dr;
    double acc = 0.0;
    for (int m = 0; m < nrho; ++m) {
      const double rho = (m + 0.5) * drho;
      const double x = rho * sv / (sigma * sigma);
      acc += rho / (sigma * sigma) * std::exp(-0.5 * (rho - sv) * (rho - sv) / (sigma * sigma)) * ScaledBesselI0(x);
    }
    q[k] = acc * drho;
  }
  std::vector<double> t(n, 0.0);
  for (int k = 1; k < n; ++k) {
    const double s0 = (k - 1) * dr, s1 = k * dr;
    t[k] = t[k - 1] + kPi * (s1 * s1 - s0 * s0) * 0.5 * (q[k - 1] + q[k]);
  }
  return t;
}

namespace {

// Predicted in-disc masses of the axial bins for the pair's solid: the two spheres' discs and the
// concave fillet of waist a, blurred in plane (tables) and along the link (Gaussian * bin box).
// The pair may be moved along the link by u and its centre distance changed by e (sphere i at
// t = u - e/2, sphere j at t = distance + u + e/2): the nuisance of the fitted spheres' errors.
class LinkAreaModel {
 public:
  // axial_var (optional, per bin): variance of the bin's voxel positions along the link about its
  // offset, added to sigma^2 (the offsets are then the voxels' mean positions); without it each bin
  // is a uniform box of width `bin` about its offset.
  // The in-plane mass is evaluated once per Chi2 on a common grid t_k = t0 + k dt (per distinct
  // table), and each bin's axial kernel is sampled at the grid points it covers: the bins' kernels
  // (+-4 sigma, bins 1 voxel apart) overlap ~8-fold, and evaluating the mass per bin and kernel point
  // took most of the contact stage.
  LinkAreaModel(double r_i, double r_j, double distance, double sigma, const std::vector<double>& offsets,
                const std::vector<const std::vector<double>*>& tables, double dr, double bin,
                const std::vector<double>* axial_var = nullptr)
      : r_i_(r_i), r_j_(r_j), distance_(distance), dr_(dr) {
    const double s = std::max(sigma, 0.2);
    dt_ = std::min(0.1, 0.2 * s);
    const std::size_t nb = offsets.size();
    double t_min = std::numeric_limits<double>::infinity();
    std::vector<double> sp(nb), box(nb);
    for (std::size_t p = 0; p < nb; ++p) {
      sp[p] = axial_var ? std::sqrt(s * s + std::max(0.0, (*axial_var)[p])) : s;
      box[p] = axial_var ? 0.0 : bin;
      t_min = std::min(t_min, offsets[p] - (4.0 * sp[p] + 0.5 * box[p]));
    }
    t0_ = nb > 0 ? t_min - dt_ : 0.0;
    bins_.resize(nb);
    for (std::size_t p = 0; p < nb; ++p) {
      const double reach = 4.0 * sp[p] + 0.5 * box[p];
      Bin& bn = bins_[p];
      const int k0 = static_cast<int>(std::ceil((offsets[p] - reach - t0_) / dt_));
      const int k1 = static_cast<int>(std::floor((offsets[p] + reach - t0_) / dt_));
      bn.k0 = k0;
      double gsum = 0.0;
      for (int k = k0; k <= k1; ++k) {
        const double u = t0_ + k * dt_ - offsets[p];
        const double g = box[p] > 0 ? 0.5 * (std::erf((u + 0.5 * box[p]) / (std::sqrt(2.0) * sp[p])) -
                                             std::erf((u - 0.5 * box[p]) / (std::sqrt(2.0) * sp[p])))
                                    : std::exp(-0.5 * u * u / (sp[p] * sp[p]));
        bn.g.push_back(g);
        gsum += g;
      }
      for (auto& x : bn.g) x /= gsum;
      // The bin's table: one mass profile per distinct table.
      std::size_t t = 0;
      while (t < tables_.size() && tables_[t] != tables[p]) ++t;
      if (t == tables_.size()) tables_.push_back(tables[p]), span_.push_back({k0, k1});
      span_[t].first = std::min(span_[t].first, k0);
      span_[t].second = std::max(span_[t].second, k1);
      bn.table = static_cast<int>(t);
    }
  }

  double MaxWaist(double disc) const { return std::min(0.98 * std::min(r_i_, r_j_), disc); }
  double Distance(double e) const { return distance_ + e; }

  // Waist of the solid: the fillet's a, or the intersection circle of overlapping spheres (0 = apart).
  double Waist(double a, double e) const {
    const NeckFilletProfile f(r_i_, r_j_, Distance(e), a);
    return std::max(f.valid ? a : 0.0, IntersectionCircleRadius(r_i_, r_j_, Distance(e)));
  }

  // sum_p of the Huber loss of the standardised residual sqrt(w_p) (areas_p - model_p) (the
  // chi-square when every bin is within kHuber standard deviations).
  double Chi2(double a, double u, double e, const std::vector<double>& areas, const std::vector<double>& w) const {
    const double d = Distance(e), ci = u - 0.5 * e;
    const NeckFilletProfile fillet(r_i_, r_j_, d, a);
    // In-plane mass of the solid's cross-section at every grid point, per table.
    thread_local std::vector<std::vector<double>> mass;
    if (mass.size() < tables_.size()) mass.resize(tables_.size());
    for (std::size_t tb = 0; tb < tables_.size(); ++tb) {
      const std::vector<double>& table = *tables_[tb];
      const auto [k0, k1] = span_[tb];
      std::vector<double>& m = mass[tb];
      m.assign(static_cast<std::size_t>(k1 - k0 + 1), 0.0);
      for (int k = k0; k <= k1; ++k) {
        const double t = t0_ + k * dt_ - ci;
        const double a2 = r_i_ * r_i_ - t * t, b2 = r_j_ * r_j_ - (d - t) * (d - t);
        const double rf = fillet.Radius(t);
        const double r2 = std::max({rf * rf, a2, b2, 0.0});
        if (r2 <= 0.0) continue;  // mass(0) = 0
        const double x = std::sqrt(r2) / dr_;
        const std::size_t i = std::min(static_cast<std::size_t>(x), table.size() - 2);
        const double f = std::min(1.0, x - static_cast<double>(i));
        m[static_cast<std::size_t>(k - k0)] = table[i] + f * (table[i + 1] - table[i]);
      }
    }
    double c = 0.0;
    for (std::size_t p = 0; p < bins_.size(); ++p) {
      const Bin& bn = bins_[p];
      const double* m = mass[static_cast<std::size_t>(bn.table)].data() + (bn.k0 - span_[bn.table].first);
      double model = 0.0;
      for (std::size_t k = 0; k < bn.g.size(); ++k) model += bn.g[k] * m[k];
      // Huber loss at kHuber standard deviations: a bin holding a marker hole or an unmasked part of
      // another particle (off by 10 sd and more) must not decide the comparison.
      const double z = std::abs(areas[p] - model) * std::sqrt(w[p]);
      c += z <= kHuber ? z * z : 2.0 * kHuber * z - kHuber * kHuber;
    }
    return c;
  }

 private:
  struct Bin {
    int k0 = 0;             // first grid point of the kernel
    int table = 0;          // index into tables_
    std::vector<double> g;  // axial kernel at grid points k0, k0 + 1, ... (normalised)
  };
  double r_i_, r_j_, distance_;
  double dr_, dt_ = 0.1, t0_ = 0.0;
  std::vector<const std::vector<double>*> tables_;  // distinct tables
  std::vector<std::pair<int, int>> span_;           // grid range [k0, k1] per distinct table
  std::vector<Bin> bins_;
};

// Golden-section minimum of f on [lo, hi] (n iterations); returns the abscissa, *fmin its value.
template <typename F>
double GoldenMin(F&& f, double lo, double hi, int n, double* fmin) {
  const double phi = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = hi - phi * (hi - lo), x2 = lo + phi * (hi - lo);
  double f1 = f(x1), f2 = f(x2);
  for (int it = 0; it < n; ++it) {
    if (f1 < f2) {
      hi = x2, x2 = x1, f2 = f1, x1 = hi - phi * (hi - lo), f1 = f(x1);
    } else {
      lo = x1, x1 = x2, f1 = f2, x2 = lo + phi * (hi - lo), f2 = f(x2);
    }
  }
  *fmin = std::min(f1, f2);
  return f1 < f2 ? x1 : x2;
}

// Coarse scan then golden section of the waist at fixed (u, e). Below the intersection-circle
// radius the cost is flat: the smallest a of the flat minimum is returned.
template <typename F>
double ScanWaist(F&& cost, double amax, double* fmin) {
  constexpr int kScan = 30;
  int best = 0;
  double best_c = cost(0.0);
  for (int k = 1; k <= kScan; ++k) {
    const double c = cost(amax * k / kScan);
    if (c < best_c * (1.0 - 1e-9)) best_c = c, best = k;
  }
  if (best == 0) {
    *fmin = best_c;
    return 0.0;
  }
  double f = 0.0;
  const double a = GoldenMin(cost, amax * (best - 1) / kScan, amax * std::min(kScan, best + 1) / kScan, 22, &f);
  *fmin = std::min(f, best_c);
  return f <= best_c ? a : amax * best / kScan;
}

// Levenberg-Marquardt on the pair's nuisance (u, e) at a fixed waist, within the bounds; returns the
// cost. Forward differences (the cost is smooth in u and e apart from the fillet's span ends).
template <typename F>
double FitNuisance(F&& cost, double* u, double* e, double u_lo, double u_hi, double e_lo, double e_hi) {
  double c = cost(*u, *e), lambda = 1e-3;
  constexpr double kH = 0.01;
  for (int it = 0; it < 12; ++it) {
    // Gradient and Gauss-Newton-like curvature from a quadratic model of the cost (central differences).
    const double cu1 = cost(*u + kH, *e), cu0 = cost(*u - kH, *e);
    const double ce1 = cost(*u, *e + kH), ce0 = cost(*u, *e - kH);
    const double cue = cost(*u + kH, *e + kH);
    const double gu = (cu1 - cu0) / (2 * kH), ge = (ce1 - ce0) / (2 * kH);
    double huu = (cu1 - 2 * c + cu0) / (kH * kH), hee = (ce1 - 2 * c + ce0) / (kH * kH);
    const double hue = (cue - cu1 - ce1 + c) / (kH * kH);
    huu = std::max(huu, 1e-9), hee = std::max(hee, 1e-9);
    bool moved = false;
    for (int tries = 0; tries < 6; ++tries) {
      const double a11 = huu * (1 + lambda), a22 = hee * (1 + lambda), det = a11 * a22 - hue * hue;
      if (!(det > 0)) {
        lambda *= 10;
        continue;
      }
      const double du = -(a22 * gu - hue * ge) / det, de = -(a11 * ge - hue * gu) / det;
      const double nu = std::clamp(*u + du, u_lo, u_hi), ne = std::clamp(*e + de, e_lo, e_hi);
      const double nc = cost(nu, ne);
      if (nc < c) {
        const double step = std::abs(nu - *u) + std::abs(ne - *e);
        *u = nu, *e = ne, c = nc, lambda = std::max(1e-6, lambda * 0.3);
        moved = step > 1e-4;
        break;
      }
      lambda *= 10;
    }
    if (!moved) break;
  }
  return c;
}

}  // namespace

double FitNeckRadius(double r_i, double r_j, double distance, double sigma, double disc,
                     const std::vector<double>& offsets, const std::vector<double>& areas,
                     const std::vector<const std::vector<double>*>& tables, double dr, double bin,
                     const std::vector<double>* axial_var) {
  const LinkAreaModel model(r_i, r_j, distance, sigma, offsets, tables, dr, bin, axial_var);
  const std::vector<double> w(areas.size(), 1.0);
  double c = 0.0;
  const double a = ScanWaist([&](double x) { return model.Chi2(x, 0.0, 0.0, areas, w); }, model.MaxWaist(disc), &c);
  // Flat minimum: the spheres' own overlap explains the discs; the neck is their intersection circle.
  return a > 0.0 ? a : IntersectionCircleRadius(r_i, r_j, distance);
}

LinkModelComparison CompareNeckAndGap(double r_i, double r_j, double distance, double sigma, double disc,
                                      const std::vector<double>& offsets, const std::vector<double>& areas,
                                      const std::vector<double>& variances,
                                      const std::vector<const std::vector<double>*>& tables, double dr,
                                      double bin, const std::vector<double>* axial_var, double distance_sigma) {
  LinkModelComparison out;
  const LinkAreaModel model(r_i, r_j, distance, sigma, offsets, tables, dr, bin, axial_var);
  std::vector<double> w(areas.size());
  for (std::size_t p = 0; p < w.size(); ++p) w[p] = 1.0 / std::max(variances[p], 1e-12);
  // The fitted spheres' own gap as a measurement: a change e of the centre distance costs (e / sd)^2.
  const double inv_sd2 = distance_sigma > 0.0 ? 1.0 / (distance_sigma * distance_sigma) : 0.0;
  auto chi2 = [&](double a, double u, double e) { return model.Chi2(a, u, e, areas, w) + e * e * inv_sd2; };
  const int n = static_cast<int>(areas.size());
  out.num_bins = n;
  const double gap = distance - r_i - r_j;
  // Nuisance bounds: the fitted spheres are good to ~0.1 voxel; +-1 voxel is generous.
  constexpr double kShift = 1.0;
  // Separated model: no fillet, centre distance free with a surface gap >= 0.
  double u_gap = 0.0, e_gap = 0.0;
  {
    const double e_lo = std::max(-gap, -kShift), e_hi = e_lo + 2.0 * kShift;
    double u = 0.0, e = std::clamp(0.0, e_lo, e_hi);
    auto cost = [&](double uu, double ee) { return chi2(0.0, uu, ee); };
    // Start from the best of a few gaps (the cost is not convex over a wide range of e).
    double best = cost(u, e);
    for (int k = 0; k <= 8; ++k) {
      const double ek = e_lo + (e_hi - e_lo) * k / 8.0, ck = cost(0.0, ek);
      if (ck < best) best = ck, e = ek;
    }
    out.chi2_gap = FitNuisance(cost, &u, &e, -kShift, kShift, e_lo, e_hi);
    out.gap_vox = gap + e;
    u_gap = u, e_gap = e;
  }
  // Connected model: waist a (fillet) and the nuisance; alternate the waist scan and the nuisance.
  // Started at the fitted spheres, and again at the separated model's nuisance when that ends worse
  // (the separated model is the connected one's limit a -> 0, so it can never fit better).
  const double amax = model.MaxWaist(disc);
  auto connected = [&](double u, double e, double* a_out, double* e_out) {
    double c = 0.0;
    double a = ScanWaist([&](double x) { return chi2(x, u, e); }, amax, &c);
    for (int round = 0; round < 2; ++round) {
      c = FitNuisance([&](double uu, double ee) { return chi2(a, uu, ee); }, &u, &e, -kShift,
                      kShift, -kShift, kShift);
      const double span = round == 0 ? 1.0 : 0.3;
      double ca = 0.0;
      const double lo = std::max(0.0, a - span), hi = std::min(amax, a + span);
      const double a2 = GoldenMin([&](double x) { return chi2(x, u, e); }, lo, hi, 16, &ca);
      if (ca < c) a = a2, c = ca;
    }
    *a_out = a, *e_out = e;
    return c;
  };
  double a = 0.0, e = 0.0;
  out.chi2_neck = connected(0.0, 0.0, &a, &e);
  if (out.chi2_neck > out.chi2_gap) {
    double a2 = 0.0, e2 = 0.0;
    const double c2 = connected(u_gap, std::clamp(e_gap, -kShift, kShift), &a2, &e2);
    if (c2 < out.chi2_neck) out.chi2_neck = c2, a = a2, e = e2;
  }
  out.neck_radius_vox = model.Waist(a, e);
  out.neck_gap_vox = gap + e;
  // A "connected" fit that is in fact apart (no fillet, no overlap) is the separated model.
  if (out.neck_radius_vox <= 0.0) out.chi2_neck = std::max(out.chi2_neck, out.chi2_gap);
  // 2 ln (Bayes factor) of the connected model (3 parameters) against the separated one (2), in the
  // BIC approximation; chi-square scaled by the connected fit's reduced chi-square when above 1 (noise
  // underestimated or model misfit: the comparison is not sharper than the fit).
  const double scale = n > 3 ? std::max(1.0, out.chi2_neck / (n - 3)) : 1.0;
  out.evidence = (out.chi2_gap - out.chi2_neck) / scale - std::log(static_cast<double>(std::max(n, 2)));
  return out;
}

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
          sum[b] += sampler.Voxel(x, y, z);
          count[b] += 1.0;
        }
      }
  }
  std::vector<double> sum(kBins, 0.0), count(kBins, 0.0);
  for (std::size_t k = 0; k < n; ++k)
    for (int b = 0; b < kBins; ++b) sum[b] += sum_of[k][b], count[b] += count_of[k][b];
  std::vector<double> us, fs;
  for (int b = 0; b < kBins; ++b)
    if (count[b] > 0) us.push_back(-4.0 + 0.1 * b), fs.push_back(sum[b] / count[b]);
  return FitErfWidth(us, fs, fallback);
}

template double EstimateDataSigma(const Volume<std::uint8_t>&, const std::vector<SphereVox>&, const GreyLevels&, double);
template double EstimateDataSigma(const Volume<std::uint16_t>&, const std::vector<SphereVox>&, const GreyLevels&, double);
template double EstimateDataSigma(const Volume<float>&, const std::vector<SphereVox>&, const GreyLevels&, double);

template <typename T>
std::vector<PairContact> MeasureContacts(const Volume<T>& v, const std::vector<SphereVox>& spheres,
                                         const GreyLevels& levels, double sigma, const ContactOptions& o) {
  o.Check();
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
  const Sampler<T> sampler(v, levels, false);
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
  const double noise_s2 = noise.solid * noise.solid, noise_p2 = noise.pore * noise.pore;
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
    for (double t = t0; t <= t1 + 1e-9; t += 0.25) {
      const Vec3 q = a.centre_vox + t * n;
      if (!sampler.Inside(q)) {
        inside = false;
        break;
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
    // (the pair's solid is axisymmetric about the link); the link's bins must lie inside it.
    double face = std::numeric_limits<double>::infinity();
    const std::array<double, 3> ext{static_cast<double>(v.nx() - 1), static_cast<double>(v.ny() - 1),
                                    static_cast<double>(v.nz() - 1)};
    for (const Vec3& e : {p0, p1})
      for (int ax = 0; ax < 3; ++ax) face = std::min({face, e[ax], ext[ax] - e[ax]});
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
    if (disc < 2.5 || face < 0.0) inside = false;
    const int nrings = std::max(1, static_cast<int>(std::lround(disc / kRing)));
    std::vector<double> fsum(nbins * nrings, 0.0), fcount(nbins * nrings, 0.0);
    std::vector<double> tsum(nbins * nrings, 0.0), t2sum(nbins * nrings, 0.0);  // voxel positions
    std::vector<int> keep(nbins, nrings);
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
    if (inside) {
      const int rings = std::clamp(static_cast<int>(std::ceil((a_fixed + 3.0 * s + 1.0) / kRing)),
                                   static_cast<int>(std::ceil(2.5 / kRing)), nrings);
      Bins near;
      const Bins* use = rings < nrings && gather(rings, &near) ? &near : &all;
      // The spheres' gap error: centre_sigma is per axis, so each centre adds it once along the link.
      const double fit2 = a.centre_sigma_vox * a.centre_sigma_vox + b.centre_sigma_vox * b.centre_sigma_vox +
                          a.radius_sigma_vox * a.radius_sigma_vox + b.radius_sigma_vox * b.radius_sigma_vox;
      const double gap_sigma = o.gap_sigma_floor_vox >= 0.0 && fit2 > 0.0
                                   ? std::max(std::sqrt(fit2), o.gap_sigma_floor_vox) : 0.0;
      cmp = CompareNeckAndGap(a.radius_vox, b.radius_vox, d, s, use->disc_max, use->offsets, use->areas,
                              use->variances, use->tabs, kTableStep, kBin, &use->axial_var, gap_sigma);
      pc.gap_fit_vox = cmp.gap_vox;
      pc.evidence = cmp.evidence;
      pc.neck_radius_vox = cmp.neck_radius_vox;
    }
    // Connected when the evidence is strong (2 ln B >= 6: posterior odds >= 20 at equal priors).
    const bool connected = inside && cmp.evidence >= kStrongEvidence && cmp.neck_radius_vox > 0.0;
    const bool neck = connected && pc.neck_radius_vox >= o.min_neck_radius_vox && link_min >= o.solid_fraction_min;
    if (neck) {
      pc.flags = kContactNeck;
    } else if (!inside && pc.overlap_vox >= o.ambiguous_gap_vox && link_min >= o.solid_fraction_min) {
      pc.flags = kContactNone;  // neck not measurable (volume border) but the spheres clearly overlap
    } else if (connected || (inside ? cmp.gap_vox < o.ambiguous_gap_vox || cmp.evidence > 0.0
                                    : gap < o.ambiguous_gap_vox)) {
      // Connected below the counting limit, a fitted gap below ambiguous_gap_vox, or the connected
      // model favoured without strong evidence: neither counted as a contact nor as a gap.
      pc.flags = kContactAmbiguous;
    } else {
      pc.flags = 0xFFFFFFFFu;  // dropped below
    }
    if (!neck) pc.neck_radius_vox = 0.0;
    measured[p] = pc;
  }
  }
  for (const auto& pc : measured)
    if (pc.flags != 0xFFFFFFFFu) out.push_back(pc);
  return out;
}

template std::vector<PairContact> MeasureContacts(const Volume<std::uint8_t>&, const std::vector<SphereVox>&,
                                                  const GreyLevels&, double, const ContactOptions&);
template std::vector<PairContact> MeasureContacts(const Volume<std::uint16_t>&, const std::vector<SphereVox>&,
                                                  const GreyLevels&, double, const ContactOptions&);
template std::vector<PairContact> MeasureContacts(const Volume<float>&, const std::vector<SphereVox>&,
                                                  const GreyLevels&, double, const ContactOptions&);

}  // namespace tomosinter
