#include "core/curve.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace tomosinter {

void Curve::Validate(const std::string& what) const {
  if (value.size() != time_s.size() || (!sigma.empty() && sigma.size() != time_s.size()))
    throw InputError(what + ": curve columns differ in length");
  for (std::size_t k = 0; k < time_s.size(); ++k) {
    if (!std::isfinite(time_s[k]) || !std::isfinite(value[k]))
      throw InputError(what + ": row " + std::to_string(k) + " is not finite");
    if (k > 0 && !(time_s[k] > time_s[k - 1]))
      throw InputError(what + ": time " + internal::ToString(time_s[k]) + " at row " +
                       std::to_string(k) + " is not after the previous row (times must increase)");
  }
}

double Curve::Evaluate(double t) const {
  if (time_s.empty()) throw Error("Curve::Evaluate on an empty curve '" + name + "'");
  if (t <= time_s.front()) return value.front();
  if (t >= time_s.back()) return value.back();
  const auto it = std::upper_bound(time_s.begin(), time_s.end(), t);
  const std::size_t k = static_cast<std::size_t>(it - time_s.begin());
  const double w = (t - time_s[k - 1]) / (time_s[k] - time_s[k - 1]);
  return (1.0 - w) * value[k - 1] + w * value[k];
}

}  // namespace tomosinter
