#include "dem/reduced_time.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter::dem {

ReducedTimeMap::ReducedTimeMap(const HeatingSchedule& schedule, const Material& reference)
    : schedule_(schedule), reference_(reference) {
  const auto& T = schedule_.temperatures_K();
  isothermal_ = std::all_of(T.begin(), T.end(), [&](double x) { return x == T.front(); });
  knot_t_.push_back(0.0);
  knot_theta_.push_back(0.0);
  for (double tk : schedule_.times_s()) {
    if (tk <= 0.0) continue;
    knot_theta_.push_back(knot_theta_.back() + Segment(knot_t_.back(), tk));
    knot_t_.push_back(tk);
  }
}

double ReducedTimeMap::DeltaB(double t) const { return reference_.DeltaB(schedule_.TemperatureAt(t)); }

double ReducedTimeMap::Segment(double t0, double t1) const {
  if (t1 <= t0) return 0.0;
  const double T0 = schedule_.TemperatureAt(t0), T1 = schedule_.TemperatureAt(t1);
  if (T0 == T1) return reference_.DeltaB(T0) * (t1 - t0);  // exact for constant T
  // Delta_b = (Omega delta_b D_b0 / k_B) exp(-Q_b/(R_g T)) / T.
  return reference_.Omega * reference_.delta_b_D_b0 / kBoltzmann_J_per_K *
         schedule_.IntegrateArrhenius(t0, t1, reference_.Q_b, 1.0);
}

double ReducedTimeMap::Theta(double t) const {
  if (isothermal_) return DeltaB(0.0) * t;
  const auto it = std::upper_bound(knot_t_.begin(), knot_t_.end(), t);
  const std::size_t k = static_cast<std::size_t>(it - knot_t_.begin()) - 1;
  return knot_theta_[k] + Segment(knot_t_[k], t);
}

double ReducedTimeMap::Time(double theta) const {
  if (theta <= 0.0) return 0.0;
  if (isothermal_) return theta / DeltaB(0.0);
  const auto it = std::upper_bound(knot_theta_.begin(), knot_theta_.end(), theta);
  const std::size_t k = static_cast<std::size_t>(it - knot_theta_.begin()) - 1;
  const double t0 = knot_t_[k], rest = theta - knot_theta_[k];
  if (k + 1 == knot_t_.size()) return t0 + rest / DeltaB(t0);  // constant T after the last knot
  double lo = t0, hi = knot_t_[k + 1];
  double t = t0 + rest / std::max(DeltaB(0.5 * (lo + hi)), 1e-300);
  t = std::clamp(t, lo, hi);
  for (int it2 = 0; it2 < 200; ++it2) {  // safeguarded Newton on a monotone function
    const double f = Segment(t0, t) - rest;
    if (f > 0) hi = t; else lo = t;
    const double d = DeltaB(t);
    double tn = d > 0 ? t - f / d : 0.5 * (lo + hi);
    if (!(tn > lo && tn < hi)) tn = 0.5 * (lo + hi);
    if (std::abs(tn - t) <= 1e-15 * std::max(std::abs(t), 1e-300) || hi - lo <= 1e-15 * hi) return tn;
    t = tn;
  }
  return t;
}

}  // namespace tomosinter::dem
