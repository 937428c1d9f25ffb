// The two-sphere link model and its fits (neck_model.h).
#include "segmentation/neck_model.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/measure.h"
#include "core/units.h"

namespace tomosinter {

namespace {

// Huber threshold of the bins' residuals (standard deviations) in the link-model fits.
constexpr double kHuber = 3.0;

// exp(-x) I0(x), x >= 0 (series below 30, asymptotic above).
double ScaledBesselI0(double x) {
  if (x < 30.0) return std::exp(-x) * std::cyl_bessel_i(0.0, x);
  const double t = 1.0 / (8.0 * x);
  return (1.0 + t + 4.5 * t * t + 37.5 * t * t * t) / std::sqrt(2.0 * kPi * x);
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
                                      double bin, const std::vector<double>* axial_var, double distance_sigma,
                                      bool fit_lens) {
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
  out.lens_radius_vox = out.neck_radius_vox;
  out.chi2_lens = out.chi2_neck;
  if (fit_lens && a > 0.0 && model.Waist(0.0, e) < out.neck_radius_vox) {
    // The fillet's waist is a weakly determined direction near the lens (a fillet of small radius adds
    // little solid), so the lens is fitted too: from the connected fit's distance, and from the
    // fitted spheres' (the better of the two).
    double best = std::numeric_limits<double>::infinity(), e_best = 0.0;
    for (const double e0 : {e, 0.0}) {
      double ul = 0.0, el = e0;
      const double c = FitNuisance([&](double uu, double ee) { return chi2(0.0, uu, ee); }, &ul, &el, -kShift, kShift,
                                   -kShift, kShift);
      if (c < best) best = c, e_best = el;
    }
    out.lens_radius_vox = model.Waist(0.0, e_best);
    out.chi2_lens = std::max(best, out.chi2_neck);  // the lens is the fillet model's limit a -> 0
  }
  // A "connected" fit that is in fact apart (no fillet, no overlap) is the separated model.
  if (out.neck_radius_vox <= 0.0) out.chi2_neck = std::max(out.chi2_neck, out.chi2_gap);
  // 2 ln (Bayes factor) of the connected model (3 parameters) against the separated one (2), in the
  // BIC approximation; chi-square scaled by the connected fit's reduced chi-square when above 1 (noise
  // underestimated or model misfit: the comparison is not sharper than the fit).
  const double scale = n > 3 ? std::max(1.0, out.chi2_neck / (n - 3)) : 1.0;
  out.chi2_scale = scale;
  out.evidence = (out.chi2_gap - out.chi2_neck) / scale - std::log(static_cast<double>(std::max(n, 2)));
  return out;
}

}  // namespace tomosinter
