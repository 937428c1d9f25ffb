// Curve: a sampled function of time (densification, coordination, temperature...), SI units.
#pragma once

#include <string>
#include <vector>

namespace tomosinter {

struct Curve {
  std::string name;   // e.g. "relative_density"
  std::string unit;   // unit of `value`, e.g. "1" or "K"
  std::vector<double> time_s;
  std::vector<double> value;
  std::vector<double> sigma;  // optional 1-sigma uncertainty of value; empty or same size

  std::size_t size() const { return time_s.size(); }
  bool empty() const { return time_s.empty(); }
  void Add(double t, double v) { time_s.push_back(t); value.push_back(v); }
  void Add(double t, double v, double s) { Add(t, v); sigma.push_back(s); }
  // Throws InputError if sizes differ, values are not finite, or times are not strictly increasing.
  void Validate(const std::string& what) const;
  // Linear interpolation (clamped at the ends). Requires a non-empty curve.
  double Evaluate(double t) const;
};

}  // namespace tomosinter
