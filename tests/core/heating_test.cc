#include "core/heating.h"

#include <cmath>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter {
namespace {

constexpr double kTolQuadrature = 1e-9;  // relative; adaptive GK15 at 1e-12 requested

TEST(CoreHeating, PiecewiseLinearEvaluation) {
  HeatingSchedule s({0, 100, 200}, {300, 400, 400});
  EXPECT_DOUBLE_EQ(s.TemperatureAt(-5), 300);
  EXPECT_DOUBLE_EQ(s.TemperatureAt(50), 350);
  EXPECT_DOUBLE_EQ(s.TemperatureAt(150), 400);
  EXPECT_DOUBLE_EQ(s.TemperatureAt(1e9), 400);
  EXPECT_DOUBLE_EQ(s.MaxTemperature(), 400);
}

TEST(CoreHeating, IsothermalIntegralIsExact) {
  const auto s = HeatingSchedule::Isothermal(1000);
  const double Q = 100e3;
  const double expected = 50.0 * std::exp(-Q / (kGasConstant_J_per_molK * 1000)) / 1000;
  EXPECT_NEAR(s.IntegrateArrhenius(0, 50, Q, 1.0), expected, kTolQuadrature * expected);
}

TEST(CoreHeating, RampIntegralMatchesSubstitution) {
  // On a linear ramp T = T0 + r t with p = 0: integral exp(-Q/RT) dt = (1/r) integral exp(-Q/RT) dT.
  // Reference by composite Simpson with 200001 points (error ~ h^4, far below the tolerance).
  const double T0 = 400, T1 = 1300, r = 10.0 / 60.0, Q = 104e3;
  HeatingSchedule s({0, (T1 - T0) / r}, {T0, T1});
  const int n = 200000;
  const double h = (T1 - T0) / n;
  double sum = 0;
  for (int k = 0; k <= n; ++k) {
    const double T = T0 + k * h;
    const double w = (k == 0 || k == n) ? 1 : (k % 2 ? 4 : 2);
    sum += w * std::exp(-Q / (kGasConstant_J_per_molK * T));
  }
  const double ref = sum * h / 3 / r;
  EXPECT_NEAR(s.IntegrateArrhenius(0, (T1 - T0) / r, Q, 0.0), ref, 1e-8 * ref);
}

TEST(CoreHeating, RampAndDwellBuildsSeed003Scheme) {
  const auto s = HeatingSchedule::RampAndDwell(CelsiusToKelvin(148), 10.0 / 60.0,
                                               {CelsiusToKelvin(1050)}, {3600});
  EXPECT_NEAR(s.EndTime(), (1050 - 148) / (10.0 / 60.0) + 3600, 1e-6);
  EXPECT_NEAR(s.TemperatureAt(s.EndTime() - 10), CelsiusToKelvin(1050), 1e-9);
}

TEST(CoreHeating, RejectsBadSchedules) {
  EXPECT_THROW(HeatingSchedule({0, 0}, {300, 300}), OptionError);
  EXPECT_THROW(HeatingSchedule({0, 1}, {300, -1}), OptionError);
  EXPECT_THROW(HeatingSchedule({}, {}), InputError);
  EXPECT_THROW(HeatingSchedule::RampAndDwell(300, 0.0, {400}, {1}), OptionError);
}

}  // namespace
}  // namespace tomosinter
