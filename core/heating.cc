#include "core/heating.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter {

HeatingSchedule HeatingSchedule::Isothermal(double temperature_K) {
  return HeatingSchedule({0.0}, {temperature_K});
}

HeatingSchedule::HeatingSchedule(std::vector<double> time_s, std::vector<double> temperature_K)
    : time_s_(std::move(time_s)), temperature_K_(std::move(temperature_K)) {
  if (time_s_.empty() || time_s_.size() != temperature_K_.size())
    throw InputError("heating schedule: needs >= 1 row and equal numbers of times and temperatures");
  for (std::size_t k = 0; k < time_s_.size(); ++k) {
    CheckOption(std::isfinite(temperature_K_[k]) && temperature_K_[k] > 0.0,
                "heating schedule temperature (K)", temperature_K_[k], "finite and > 0 K");
    CheckOption(std::isfinite(time_s_[k]), "heating schedule time (s)", time_s_[k], "finite");
    if (k > 0)
      CheckOption(time_s_[k] > time_s_[k - 1], "heating schedule time (s)", time_s_[k],
                  "strictly increasing times");
  }
}

HeatingSchedule HeatingSchedule::RampAndDwell(double start_K, double rate_K_per_s,
                                              const std::vector<double>& dwell_K,
                                              const std::vector<double>& dwell_s) {
  CheckOption(rate_K_per_s > 0.0, "heating rate (K/s)", rate_K_per_s, "> 0");
  if (dwell_K.size() != dwell_s.size())
    throw InputError("heating schedule: dwell temperatures and durations differ in number");
  std::vector<double> t{0.0}, T{start_K};
  for (std::size_t k = 0; k < dwell_K.size(); ++k) {
    CheckOption(dwell_s[k] >= 0.0, "dwell duration (s)", dwell_s[k], ">= 0");
    const double dT = std::abs(dwell_K[k] - T.back());
    if (dT > 0.0) { t.push_back(t.back() + dT / rate_K_per_s); T.push_back(dwell_K[k]); }
    if (dwell_s[k] > 0.0) { t.push_back(t.back() + dwell_s[k]); T.push_back(dwell_K[k]); }
  }
  return HeatingSchedule(t, T);
}

double HeatingSchedule::TemperatureAt(double t) const {
  if (time_s_.empty()) throw Error("HeatingSchedule is empty");
  if (t <= time_s_.front()) return temperature_K_.front();
  if (t >= time_s_.back()) return temperature_K_.back();
  const auto it = std::upper_bound(time_s_.begin(), time_s_.end(), t);
  const std::size_t k = static_cast<std::size_t>(it - time_s_.begin());
  const double w = (t - time_s_[k - 1]) / (time_s_[k] - time_s_[k - 1]);
  return (1.0 - w) * temperature_K_[k - 1] + w * temperature_K_[k];
}

double HeatingSchedule::MaxTemperature() const {
  return temperature_K_.empty() ? 0.0 : *std::max_element(temperature_K_.begin(), temperature_K_.end());
}

namespace {
// 7-point Gauss / 15-point Kronrod nodes and weights on [-1, 1].
constexpr double kXgk[8] = {0.991455371120812639, 0.949107912342758525, 0.864864423359769073,
                            0.741531185599394440, 0.586087235467691130, 0.405845151377397167,
                            0.207784955007898468, 0.0};
constexpr double kWgk[8] = {0.022935322010529225, 0.063092092629978553, 0.104790010322250184,
                            0.140653259715525919, 0.169004726639267903, 0.190350578064785410,
                            0.204432940075298892, 0.209482141084727828};
constexpr double kWg[4] = {0.129484966168869693, 0.279705391489276668, 0.381830050505118945,
                           0.417959183673469388};

double Gk15(const std::function<double(double)>& f, double a, double b, double* err) {
  const double c = 0.5 * (a + b), h = 0.5 * (b - a);
  const double fc = f(c);
  double k = fc * kWgk[7], g = fc * kWg[3];
  for (int j = 0; j < 7; ++j) {
    const double x = h * kXgk[j];
    const double s = f(c - x) + f(c + x);
    k += kWgk[j] * s;
    if (j % 2 == 1) g += kWg[j / 2] * s;
  }
  *err = std::abs((k - g) * h);
  return k * h;
}

double Adaptive(const std::function<double(double)>& f, double a, double b, double tol, int depth) {
  double err = 0.0;
  const double v = Gk15(f, a, b, &err);
  if (err <= tol * std::max(std::abs(v), 1e-300) || depth > 40) return v;
  const double m = 0.5 * (a + b);
  return Adaptive(f, a, m, tol, depth + 1) + Adaptive(f, m, b, tol, depth + 1);
}
}  // namespace

double HeatingSchedule::IntegrateArrhenius(double t0, double t1, double Q, double p) const {
  if (t1 < t0) return -IntegrateArrhenius(t1, t0, Q, p);
  if (t1 == t0) return 0.0;
  auto rate = [&](double t) {
    const double T = TemperatureAt(t);
    return std::exp(-Q / (kGasConstant_J_per_molK * T)) / std::pow(T, p);
  };
  // Split at breakpoints so each piece is smooth.
  std::vector<double> cuts{t0};
  for (double tb : time_s_)
    if (tb > t0 && tb < t1) cuts.push_back(tb);
  cuts.push_back(t1);
  double sum = 0.0;
  for (std::size_t k = 0; k + 1 < cuts.size(); ++k) sum += Adaptive(rate, cuts[k], cuts[k + 1], 1e-12, 0);
  return sum;
}

}  // namespace tomosinter
