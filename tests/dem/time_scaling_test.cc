// The time-scaling property (PHYSICS.md): in the implicit (quasi-static) solver the trajectory is a
// function of the reduced time theta alone; the solver reports when a scene breaks it.
#include <gtest/gtest.h>

#include <cmath>

#include "core/heating.h"
#include "dem/simulator.h"
#include "tests/dem/test_util.h"

namespace tomosinter::dem {
namespace {

constexpr double kScalingTol = 1e-6;  // issue: "halves the time to each density to 1e-6"

Scene Block(bool inclusions) {
  Scene s = testing::CubicBlock(3, 2, 2, 5e-6, 0.06, 0.1, 0.03, 21, MaterialPreset("copper"));
  if (inclusions) {
    s.materials.push_back(MaterialPreset("ceramic-inclusion"));
    for (int k : {4, 10}) s.particles.material[k] = 1;
  }
  return s;
}

SimulationResult Run(Scene s, double end_s, double dbd0_factor) {
  s.materials[0].delta_b_D_b0 *= dbd0_factor;
  SimulationOptions o;
  o.temperature_K = 1273;
  o.end_time_s = end_s;
  o.num_frames = 6;
  return Simulate(s, o);
}

// Time at which the curve first reaches `level` (linear interpolation).
double TimeToReach(const Curve& c, double level) {
  for (std::size_t k = 1; k < c.size(); ++k)
    if (c.value[k] >= level) {
      const double w = (level - c.value[k - 1]) / (c.value[k] - c.value[k - 1]);
      return c.time_s[k - 1] + w * (c.time_s[k] - c.time_s[k - 1]);
    }
  return NAN;
}

void ExpectHalvedTimes(bool inclusions) {
  const double t_end = 0.1;
  const SimulationResult a = Run(Block(inclusions), t_end, 1.0), b = Run(Block(inclusions), t_end / 2, 2.0);
  ASSERT_EQ(a.relative_density.size(), 6u);
  ASSERT_EQ(b.relative_density.size(), 6u);
  EXPECT_GT(a.relative_density.value.back(), 1.001 * a.relative_density.value.front());  // it densifies
  EXPECT_TRUE(a.summary.time_scaling_exact) << a.summary.time_scaling_reason;
  for (std::size_t k = 0; k < 6; ++k) {
    EXPECT_NEAR(b.relative_density.time_s[k], 0.5 * a.relative_density.time_s[k], 1e-12 * t_end);
    EXPECT_NEAR(b.relative_density.value[k], a.relative_density.value[k], kScalingTol * a.relative_density.value[k]);
  }
  for (double f : {0.3, 0.6, 0.9}) {
    const double level = a.relative_density.value.front() +
                         f * (a.relative_density.value.back() - a.relative_density.value.front());
    EXPECT_NEAR(TimeToReach(b.relative_density, level) / TimeToReach(a.relative_density, level), 0.5, kScalingTol);
  }
}

TEST(DemTimeScaling, DoublingDeltaBHalvesTimeToEachDensity) { ExpectHalvedTimes(false); }
TEST(DemTimeScaling, DoublingDeltaBHalvesTimeWithElasticInclusions) { ExpectHalvedTimes(true); }

TEST(DemTimeScaling, HeatingScheduleMapsOntoReducedTime) {
  const Scene base = Block(false);
  Scene heated = base;
  heated.schedule = HeatingSchedule::RampAndDwell(1073.0, 2000.0, {1173.0, 1273.0}, {0.05, 0.1});
  SimulationOptions o;
  o.end_time_s = heated.schedule.EndTime();
  o.num_frames = 2;
  Simulator sim_h(heated, o);
  sim_h.AdvanceTo(o.end_time_s);
  const double theta = sim_h.state().reduced_time;
  ASSERT_GT(theta, 0.0);
  SimulationOptions oi = o;
  oi.temperature_K = 1273.0;
  oi.end_time_s = theta / base.materials[0].DeltaB(1273.0);
  Simulator sim_i(base, oi);
  sim_i.AdvanceTo(oi.end_time_s);
  EXPECT_NEAR(sim_i.state().reduced_time, theta, 1e-12 * theta);
  double moved = 0.0;
  for (std::int64_t p = 0; p < base.particles.size(); ++p) {
    moved = std::max(moved, (sim_h.state().position_m[p] - base.particles.position_m[p]).norm());
    EXPECT_LT((sim_h.state().position_m[p] - sim_i.state().position_m[p]).norm(), 1e-9 * 5e-6);
  }
  EXPECT_GT(moved, 1e-3 * 5e-6);  // the comparison is not between two resting packings
}

TEST(DemTimeScaling, SolverReportsWhenTheSceneBreaksIt) {
  SimulationOptions o;
  o.end_time_s = 1.0;
  o.num_frames = 2;
  EXPECT_TRUE(Simulator(Block(true), o).Run().summary.time_scaling_exact);
  o.integrator = "explicit";
  const SimulationSummary s = Simulator(Block(false), o).Run().summary;
  EXPECT_FALSE(s.time_scaling_exact);
  EXPECT_NE(s.time_scaling_reason.find("explicit"), std::string::npos);
  // Two sintering materials with different Q_b under a ramp.
  Scene two = Block(false);
  two.materials.push_back(MaterialPreset("copper"));
  two.materials[1].Q_b *= 1.2;
  two.particles.material[5] = 1;
  two.schedule = HeatingSchedule::RampAndDwell(900.0, 1.0, {1273.0}, {1.0});
  o.integrator = "implicit";
  EXPECT_FALSE(Simulator(two, o).Run().summary.time_scaling_exact);
}

}  // namespace
}  // namespace tomosinter::dem
