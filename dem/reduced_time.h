// Reduced time theta(t) = integral_0^t Delta_b,ref(T(t')) dt' (PHYSICS.md "The time-scaling
// property"), m^6/J, and its inverse. Delta_b,ref is the Delta_b of the reference material (the first
// sintering material of the scene); the implicit solver integrates in theta, so its trajectory does
// not depend on delta_b D_b0, Q_b or the heating schedule except through theta.
#pragma once

#include <vector>

#include "core/heating.h"
#include "core/material.h"

namespace tomosinter::dem {

class ReducedTimeMap {
 public:
  ReducedTimeMap() = default;
  ReducedTimeMap(const HeatingSchedule& schedule, const Material& reference);
  double Theta(double t_s) const;      // reduced time at physical time t (t >= 0)
  double Time(double theta) const;     // inverse, s (relative accuracy ~1e-14)
  double DeltaB(double t_s) const;     // Delta_b,ref(T(t)), m^6/(J s)
  double Temperature(double t_s) const { return schedule_.TemperatureAt(t_s); }
  bool isothermal() const { return isothermal_; }

 private:
  double Segment(double t0, double t1) const;  // integral over [t0, t1] (no breakpoint inside)
  HeatingSchedule schedule_;
  Material reference_;
  bool isothermal_ = true;
  std::vector<double> knot_t_, knot_theta_;  // cumulative theta at the schedule breakpoints (>= 0)
};

}  // namespace tomosinter::dem
