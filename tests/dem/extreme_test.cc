// Stiff and extreme cases: each either gives a finite, sensible result or a clear refusal naming the
// limit. Also checkpoints (bit-identical resume), options and coarsening volume conservation.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>

#include "core/error.h"
#include "dem/simulator.h"
#include "tests/dem/test_util.h"

namespace tomosinter::dem {
namespace {

bool AllFinite(const DemState& s) {
  for (std::int64_t p = 0; p < s.size(); ++p)
    if (!s.position_m[p].allFinite() || !std::isfinite(s.radius_m[p]) || !s.world_from_particle[p].coeffs().allFinite())
      return false;
  for (const DemContact& c : s.contacts)
    if (!std::isfinite(c.neck_radius_m) || !std::isfinite(c.overlap_m)) return false;
  return true;
}

SimulationOptions Short(const std::string& integrator, double end_s) {
  SimulationOptions o;
  o.integrator = integrator;
  o.temperature_K = 1273;
  o.end_time_s = end_s;
  o.num_frames = 3;
  return o;
}

TEST(DemExtreme, ZeroOneTwoParticlesAndIsolated) {
  for (const std::string integ : {"implicit", "explicit"}) {
    Scene empty;
    empty.materials = {MaterialPreset("copper")};
    const SimulationResult r0 = Simulate(empty, Short(integ, 10));
    EXPECT_EQ(r0.summary.termination, Termination::kEndTime);
    EXPECT_EQ(r0.frames.size(), 3u);
    Scene one = empty;
    one.particles.Add(7, Vec3(1e-6, 2e-6, 3e-6), 5e-6);
    const SimulationResult r1 = Simulate(one, Short(integ, 10));
    EXPECT_EQ(r1.frames.back().particles.position_m[0], Vec3(1e-6, 2e-6, 3e-6));  // isolated: at rest
    const Scene two = testing::TwoSpheres(5e-6, 5e-6, 1e-7, MaterialPreset("copper"));
    Simulator sim(two, Short(integ, 0.1));
    sim.AdvanceTo(0.1);
    EXPECT_TRUE(AllFinite(sim.state()));
    EXPECT_GT(sim.state().contacts[0].overlap_m, 1e-7);
  }
}

TEST(DemExtreme, RadiiFrom50nmTo200umAndSizeRatio20) {
  struct C { double r1, r2; const char* mat; double T; };
  for (const C& c : {C{50e-9, 50e-9, "alumina", 1473}, C{200e-6, 200e-6, "copper", 1273},
                     C{1e-6, 20e-6, "copper", 1273}}) {
    const Material m = MaterialPreset(c.mat);
    const double h0 = 1e-3 * std::min(c.r1, c.r2), R = 2 * c.r1 * c.r2 / (c.r1 + c.r2);
    const double t = 7.0 * h0 * h0 * h0 * 2 * R / (3 * m.alpha * m.gamma_s * m.DeltaB(c.T));  // h doubles
    for (const std::string integ : {"implicit"}) {  // explicit: see docs/performance.md (cost ~ L/tol)
      SimulationOptions o = Short(integ, t);
      o.temperature_K = c.T;
      Simulator sim(testing::TwoSpheres(c.r1, c.r2, h0, m), o);
      sim.AdvanceTo(t);
      ASSERT_TRUE(AllFinite(sim.state())) << c.r1;
      EXPECT_NEAR(sim.state().contacts[0].overlap_m / testing::AnalyticOverlap(h0, R, m.alpha, m.gamma_s, m.DeltaB(c.T), t),
                  1.0, 5e-3) << integ << " r1 " << c.r1 << " r2 " << c.r2;
    }
  }
}

TEST(DemExtreme, TemperatureNearAndAboveMelting) {
  const Material m = MaterialPreset("copper");
  SimulationOptions o = Short("implicit", 1e-3);
  o.temperature_K = 0.95 * m.melting_K;
  Simulator sim(testing::TwoSpheres(10e-6, 10e-6, 1e-8, m), o);
  sim.AdvanceTo(1e-3);
  EXPECT_TRUE(AllFinite(sim.state()));
  o.temperature_K = 1.01 * m.melting_K;
  EXPECT_THROW(Simulator(testing::TwoSpheres(10e-6, 10e-6, 1e-8, m), o), OptionError);
}

TEST(DemExtreme, ZeroNeckContactUsesTheFloor) {
  const Material m = MaterialPreset("copper");
  const double r = 10e-6;
  Simulator sim(testing::TwoSpheres(r, r, 1e-15, m), Short("implicit", 1e-2));
  ASSERT_EQ(sim.state().contacts.size(), 1u);
  EXPECT_DOUBLE_EQ(sim.state().contacts[0].neck_radius_m, 1e-3 * r);  // a_min = 1e-3 R
  sim.AdvanceTo(1e-2);
  EXPECT_TRUE(AllFinite(sim.state()));
  EXPECT_GT(sim.state().contacts[0].neck_radius_m, 1e-3 * r);
}

TEST(DemExtreme, LargeInitialOverlapsRunAndUnphysicalOnesAreRefused) {
  const Material m = MaterialPreset("copper");
  const double r = 10e-6;
  Simulator sim(testing::TwoSpheres(r, r, 0.3 * r, m), Short("implicit", 10));
  sim.AdvanceTo(10);
  EXPECT_TRUE(AllFinite(sim.state()));
  EXPECT_LE(sim.state().contacts[0].neck_radius_m, r);
  try {
    Simulator bad(testing::TwoSpheres(r, r, 0.6 * r, m), Short("implicit", 10));
    FAIL() << "60 % overlap accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("max_initial_overlap_frac") == std::string::npos ? std::string(e.what()).find("Violated") : 0,
              std::string::npos);
  }
}

TEST(DemExtreme, ExplicitStepFarAboveTheBoundIsRefusedOrAdapted) {
  const Material m = MaterialPreset("copper");
  const Scene two = testing::TwoSpheres(10e-6, 10e-6, 1e-7, m);
  SimulationOptions o = Short("explicit", 1.0);
  o.explicit_mass_scaling = 1e10;
  o.explicit_dt_s = 1.0;  // about 1000x the bound 2 m_s/C at this scaling
  Simulator refuse(two, o);
  EXPECT_THROW(refuse.AdvanceTo(1.0), NumericalError);
  o.explicit_on_unstable = "adapt";
  Simulator adapt(two, o);
  adapt.AdvanceTo(1.0);
  ASSERT_TRUE(AllFinite(adapt.state()));
  Simulator implicit(two, Short("implicit", 1.0));
  implicit.AdvanceTo(1.0);
  // Densification not stalled: the approach agrees with the implicit solver.
  const double h_exp = adapt.state().contacts[0].overlap_m, h_imp = implicit.state().contacts[0].overlap_m;
  EXPECT_NEAR((h_exp - 1e-7) / (h_imp - 1e-7), 1.0, 0.05);
}

TEST(DemFeatures, CheckpointResumesBitIdentically) {
  for (const std::string integ : {"implicit", "explicit"}) {
    const Scene s = testing::CubicBlock(3, 2, 2, 5e-6, 0.06, 0.1, 0.03, 4, MaterialPreset("copper"));
    const SimulationOptions o = Short(integ, 0.02);
    Simulator a(s, o);
    a.AdvanceTo(0.01);
    const std::string path = std::string(TOMOSINTER_BINARY_DIR) + "/dem_checkpoint_" + integ + ".bin";
    a.SaveCheckpoint(path);
    a.AdvanceTo(0.02);
    Simulator b = Simulator::Resume(path, s, o);
    b.AdvanceTo(0.02);
    ASSERT_EQ(a.state().size(), b.state().size());
    EXPECT_EQ(a.state().step, b.state().step);
    for (std::int64_t p = 0; p < a.state().size(); ++p) {
      EXPECT_EQ(a.state().position_m[p], b.state().position_m[p]) << integ;
      EXPECT_EQ(a.state().world_from_particle[p].coeffs(), b.state().world_from_particle[p].coeffs());
    }
    std::remove(path.c_str());
  }
  EXPECT_THROW(Simulator::Resume("/nonexistent/ckpt.bin", Scene{}, SimulationOptions{}), InputError);
  // Another format version, and a file that is no checkpoint: one-line errors naming the file.
  const Scene scene = testing::CubicBlock(3, 2, 2, 5e-6, 0.06, 0.1, 0.03, 4, MaterialPreset("copper"));
  for (const std::string& head : {std::string("TSDEMCK1"), std::string("GARBAGE!")}) {
    const std::string bad = std::string(TOMOSINTER_BINARY_DIR) + "/dem_checkpoint_bad.bin";
    { std::ofstream(bad, std::ios::binary) << head << std::string(64, '\0'); }
    try {
      Simulator::Resume(bad, scene, Short("implicit", 0.02));
      ADD_FAILURE() << head;
    } catch (const InputError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(bad), std::string::npos) << msg;
      EXPECT_NE(msg.find(head == "TSDEMCK1" ? "format version 1, this build reads version 2" : "bad magic"),
                std::string::npos) << msg;
    }
    std::remove(bad.c_str());
  }
}

TEST(DemFeatures, OptionsSetCheckAndUnknownKeys) {
  SimulationOptions o;
  o.Set("implicit_tolerance", "0.01");
  EXPECT_DOUBLE_EQ(o.implicit_tolerance, 0.01);
  o.Set("coarsening", "true");
  EXPECT_TRUE(o.coarsening);
  EXPECT_THROW(o.Set("implicit_tolerence", "0.01"), OptionError);
  EXPECT_THROW(o.Set("num_frames", "many"), OptionError);
  o.integrator = "rk4";
  EXPECT_THROW(o.Check(), OptionError);
  o.integrator = "implicit";
  o.implicit_necks = "midpoint";
  EXPECT_THROW(o.Check(), OptionError);
  o.Set("implicit_necks", "lagged");
  EXPECT_NO_THROW(o.Check());
  o.law_metal_metal = "nonsense";
  EXPECT_THROW(o.Check(), OptionError);
}

TEST(DemFeatures, CoarseningConservesSolidVolume) {
  Scene s = testing::CubicBlock(3, 3, 2, 5e-6, 0.08, 0.25, 0.02, 9, MaterialPreset("copper"));
  SimulationOptions o = Short("implicit", 0.2);
  o.coarsening = true;
  o.coarsening_min_radius_frac = 0.85;
  const SimulationResult r = Simulate(s, o);
  EXPECT_NEAR(r.summary.final_solid_volume_m3 / r.summary.initial_solid_volume_m3, 1.0, 1e-12);
  double changed = 0.0;
  for (std::int64_t p = 0; p < r.frames.back().particles.size(); ++p) {
    const auto k = s.particles.IndexOf(r.frames.back().particles.id[p]);
    changed = std::max(changed, std::abs(r.frames.back().particles.radius_m[p] - s.particles.radius_m[k]));
  }
  EXPECT_GT(changed, 1e-9);  // radii did exchange volume
}

// A bent chain 0-1-2 whose ends start 0.5 % of r apart: sintering of the two necks closes the gap and a
// third contact forms. The forming pair passes its touch by at most max(tol, 1e-3) r within the step
// (docs/dem.md "Integrators"), and every step is counted under what set it.
TEST(DemExtreme, FormingContactOvershootIsBoundedAndStepsAreCountedByLimit) {
  const Material m = MaterialPreset("copper");
  const double r = 10e-6, eps = 0.01, gap = 0.005;
  const double half = std::asin((1.0 + gap) / (2.0 * (1.0 - eps)));  // half the angle at sphere 1
  const double arm = 2.0 * r * (1.0 - eps);
  Scene s;
  s.materials = {m};
  s.particles.Add(0, Vec3(arm * std::sin(half), arm * std::cos(half), 0.0), r);
  s.particles.Add(1, Vec3::Zero(), r);
  s.particles.Add(2, Vec3(-arm * std::sin(half), arm * std::cos(half), 0.0), r);
  for (const double tol : {1e-2, 2e-3}) {
    SimulationOptions o = Short("implicit", 1e4);
    o.implicit_tolerance = tol;
    Simulator sim(s, o);
    ASSERT_EQ(sim.state().contacts.size(), 2u);
    sim.AdvanceTo(o.end_time_s);
    ASSERT_EQ(sim.state().contacts.size(), 3u) << "tol " << tol << ": the gap never closed";
    const SimulationSummary& sum = sim.summary();
    EXPECT_EQ(sum.contacts_formed, 1);
    for (const DemContact& c : sim.state().contacts) {
      if (std::min(c.i, c.j) == 0 && std::max(c.i, c.j) == 2) {
        EXPECT_GT(c.h0_m, 0.0);
        EXPECT_LE(c.h0_m, 1.01 * std::max(tol, 1e-3) * r) << "tol " << tol;
        EXPECT_NEAR(c.a0_m, std::sqrt(2.0 * r * c.h0_m), 1e-9 * r);  // Coble a^2 = 2 R h, R = 2 r r/(r + r)
      }
    }
    std::int64_t counted = 0;
    for (std::int64_t n : sum.steps_by_limit) counted += n;
    EXPECT_EQ(counted, sum.steps);
    // The two necks' approach (|V_n| dt <= 4 tol d) sets most steps here.
    EXPECT_GT(sum.steps_by_limit[static_cast<int>(StepLimit::kApproach)], 0) << sum.StepLimitReport();
    EXPECT_NE(sum.StepLimitReport().find("approach"), std::string::npos);
  }
  for (int k = 0; k < static_cast<int>(StepLimit::kCount); ++k)
    EXPECT_STRNE(StepLimitName(static_cast<StepLimit>(k)), "?");
}

}  // namespace
}  // namespace tomosinter::dem
