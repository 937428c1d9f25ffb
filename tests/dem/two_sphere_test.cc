// Two-sphere free sintering and particle on a plane against PHYSICS.md's analytic h(t)^3 law over
// three decades of time, with both integrators; convergence order of each integrator.
#include <gtest/gtest.h>

#include <cmath>

#include "core/units.h"
#include "dem/simulator.h"
#include "tests/dem/test_util.h"

namespace tomosinter::dem {
namespace {

constexpr double kAnalyticTol = 5e-3;  // the 0.5 % (PHYSICS.md "Reference solutions")
constexpr double kT = 1273.0;

struct Case {
  double r1, r2;
  bool on_plane;
};

// Runs two spheres from h0 = 1e-3 R1 to h ~ 0.1 R1 with log-spaced frames over three decades and
// returns the largest relative deviation of h from the analytic law.
double MaxAnalyticError(const Case& c, const std::string& integrator, double tolerance = 0.0,
                        const std::string& implicit_necks = "travel") {
  Material m = MaterialPreset("copper");
  std::vector<Material> mats{m};
  Scene scene = testing::TwoSpheres(c.r1, c.r2, 1e-3 * c.r1, m);
  double R = 2 * c.r1 * c.r2 / (c.r1 + c.r2);
  if (c.on_plane) {
    scene.materials.push_back(MaterialPreset("ceramic-inclusion"));
    scene.particles.material[1] = 1;
    R = 2 * c.r1;  // seed 000: particle on a plane, R = 2 R_metal
  }
  const double h0 = 1e-3 * c.r1, delta = m.DeltaB(kT);
  const double h_end = 0.1 * c.r1;
  const double t_end = (h_end * h_end * h_end - h0 * h0 * h0) * 2 * R / (3 * m.alpha * m.gamma_s * delta);
  SimulationOptions o;
  o.integrator = integrator;
  o.temperature_K = kT;
  o.end_time_s = t_end;
  o.num_frames = 13;
  o.frame_spacing = "log";
  o.first_frame_s = 1e-3 * t_end;
  if (tolerance > 0) o.implicit_tolerance = o.explicit_tolerance = tolerance;
  o.implicit_necks = implicit_necks;
  const SimulationResult r = Simulate(scene, o);
  EXPECT_EQ(r.summary.termination, Termination::kEndTime);
  double worst = 0.0;
  for (const Frame& f : r.frames) {
    if (f.time_s < 0.999e-3 * t_end) continue;
    EXPECT_EQ(f.contacts.size(), 1);
    const double h = f.contacts.overlap_m[0];
    const double ha = testing::AnalyticOverlap(h0, R, m.alpha, m.gamma_s, delta, f.time_s);
    worst = std::max(worst, std::abs(h / ha - 1.0));
  }
  return worst;
}

TEST(DemTwoSphere, ImplicitEqualSpheresMatchAnalyticLaw) {
  EXPECT_LT(MaxAnalyticError({10e-6, 10e-6, false}, "implicit"), kAnalyticTol);
}
TEST(DemTwoSphere, ExplicitEqualSpheresMatchAnalyticLaw) {
  EXPECT_LT(MaxAnalyticError({10e-6, 10e-6, false}, "explicit"), kAnalyticTol);
}
TEST(DemTwoSphere, UnequalSpheresUseEquivalentRadius) {
  EXPECT_LT(MaxAnalyticError({10e-6, 30e-6, false}, "implicit"), kAnalyticTol);
}
TEST(DemTwoSphere, ParticleOnPlaneMatchesAnalyticLaw) {
  EXPECT_LT(MaxAnalyticError({10e-6, 10e-6, true}, "implicit"), kAnalyticTol);
  EXPECT_LT(MaxAnalyticError({10e-6, 10e-6, true}, "explicit"), kAnalyticTol);
}

// The implicit step integrates the neck's viscosity over the step's own travel (c_n ~ a^4 averaged
// over the linear change of a^2, Network::TravelAverage), which makes the free pair exact at any step:
// what is left is the pseudo-inertia (implicit_regulariser 1e-6) and the solver tolerances. Its order
// is first order with lagged coefficients (ConvergenceOrderIsOne).
TEST(DemTwoSphere, ImplicitFreePairIsExactAtAnyTolerance) {
  for (double tol : {0.04, 0.01}) EXPECT_LT(MaxAnalyticError({10e-6, 10e-6, false}, "implicit", tol), 1e-6) << tol;
  EXPECT_LT(MaxAnalyticError({10e-6, 30e-6, false}, "implicit", 0.04), 1e-6);
}

// The first step searches upwards from the lagged control's trial (which bounds |da|/a of the young
// neck: the code before this search took 25 steps here, 23 of them doublings) to what the
// travel-averaged control allows, which bounds only the approach (4 tol of the distance per step:
// at least 2 steps here); the free pair stays exact.
TEST(DemTwoSphere, ImplicitFirstStepIsNotHeldByTheLaggedControl) {
  const Material m = MaterialPreset("copper");
  const double r = 10e-6, h0 = 1e-3 * r, R = r, delta = m.DeltaB(kT), h_end = 0.1 * r;
  SimulationOptions o;
  o.integrator = "implicit";
  o.temperature_K = kT;
  o.end_time_s = (h_end * h_end * h_end - h0 * h0 * h0) * 2 * R / (3 * m.alpha * m.gamma_s * delta);
  o.num_frames = 2;
  o.implicit_tolerance = 0.01;
  const SimulationResult res = Simulate(testing::TwoSpheres(r, r, h0, m), o);
  ASSERT_EQ(res.summary.termination, Termination::kEndTime);
  EXPECT_LE(res.summary.steps, 5) << res.summary.StepLimitReport();
  const double h = res.frames.back().contacts.overlap_m[0];
  EXPECT_NEAR(h / testing::AnalyticOverlap(h0, R, m.alpha, m.gamma_s, delta, o.end_time_s), 1.0, 1e-6);
}

// Halving the step halves the error where the step is not exact: the explicit leapfrog (its viscous
// force uses the half-step velocity and its mass-scaling lag ~ dt) and the implicit step with lagged
// coefficients (backward Euler; what a periodic cell uses): both first order.
TEST(DemTwoSphere, ConvergenceOrderIsOne) {
  for (const std::string integ : {"implicit", "explicit"}) {
    const double e1 = MaxAnalyticError({10e-6, 10e-6, false}, integ, 0.04, "lagged");
    const double e2 = MaxAnalyticError({10e-6, 10e-6, false}, integ, 0.02, "lagged");
    const double e3 = MaxAnalyticError({10e-6, 10e-6, false}, integ, 0.01, "lagged");
    EXPECT_NEAR(std::log2(e1 / e2), 1.0, 0.25) << integ << " errors " << e1 << " " << e2 << " " << e3;
    EXPECT_NEAR(std::log2(e2 / e3), 1.0, 0.25) << integ << " errors " << e1 << " " << e2 << " " << e3;
  }
}

}  // namespace
}  // namespace tomosinter::dem
