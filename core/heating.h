// HeatingSchedule: piecewise-linear temperature T(t) (PHYSICS.md "Temperature"), with the
// Arrhenius integrals the time-scaling property needs.
#pragma once

#include <string>
#include <vector>

namespace tomosinter {

class HeatingSchedule {
 public:
  HeatingSchedule() = default;
  // Isothermal at `temperature_K` for all t.
  static HeatingSchedule Isothermal(double temperature_K);
  // From breakpoints (t_s strictly increasing, T_K > 0); constant before the first and after the last.
  HeatingSchedule(std::vector<double> time_s, std::vector<double> temperature_K);
  // Ramp from T0 at `rate_K_per_s` to each dwell temperature, holding `dwell_s` at each (seed 003).
  static HeatingSchedule RampAndDwell(double start_K, double rate_K_per_s,
                                      const std::vector<double>& dwell_K,
                                      const std::vector<double>& dwell_s);

  double TemperatureAt(double t_s) const;
  const std::vector<double>& times_s() const { return time_s_; }
  const std::vector<double>& temperatures_K() const { return temperature_K_; }
  double MaxTemperature() const;
  double EndTime() const { return time_s_.empty() ? 0.0 : time_s_.back(); }

  // integral_{t0}^{t1} f(T(t)) dt for an Arrhenius-type rate f(T) = exp(-Q/(R_g T)) / T^p
  // (p = 1 for the 1/(k_B T) factor of Delta_b). Adaptive Gauss-Kronrod on each linear segment;
  // relative error < 1e-10 for smooth rates.
  double IntegrateArrhenius(double t0_s, double t1_s, double Q_J_per_mol, double power_of_T) const;

 private:
  std::vector<double> time_s_;
  std::vector<double> temperature_K_;
};

}  // namespace tomosinter
