// Seed 000 (dp3D, composite powders) reproduced on small periodic packings: densification rate
// ~ 1/R^4, retardation by 20 vol % non-sintering inclusions, the metal-inclusion vs metal-metal
// approach ratio of the law as written (docs/dem.md), and the coarsening growth law with the solid
// volume conserved. The figures are printed; the asserted limits are the physics, not the seed's
// numbers where the law gives others (docs/dem.md "Seed 000 reproductions").
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <algorithm>
#include <random>

#include "core/units.h"
#include "dem/simulator.h"
#include "tests/dem/test_util.h"

namespace tomosinter::dem {
namespace {

constexpr double kT = 1273.0;

double JitteredFcc(int n, double r_mean, double overlap_frac, double jr, double jx, unsigned seed,
                   Scene* scene) {
  return testing::PeriodicLattice(n, true, r_mean, overlap_frac, jr, jx, seed, scene);
}
SimulationOptions Periodic(double box, double end_time_s) { return testing::PeriodicOptions(box, end_time_s, kT); }

// Time for the packing of mean radius r to densify by kDensify from its initial density.
constexpr double kDensify = 0.005;
double TimeToDensify(double r) {
  Scene scene;
  scene.materials = {MaterialPreset("copper")};
  const double box = JitteredFcc(2, r, 0.01, 0.1, 0.03, 11, &scene);
  SimulationOptions o = Periodic(box, 1e12);
  // Geometric similarity makes the step sequence in t / R^4 the same for every radius, so the
  // exponent does not depend on the step tolerance; a coarse one keeps the test fast.
  o.implicit_tolerance = 0.02;
  Simulator probe(scene, o);
  o.until_density = probe.initial_relative_density() + kDensify;
  const SimulationResult res = Simulator(scene, o).Run();
  EXPECT_EQ(res.summary.termination, Termination::kDensity);
  std::printf("R = %.0f um: %lld steps, t = %.4g s\n", 1e6 * r, static_cast<long long>(res.summary.steps), res.summary.final_time_s);
  return res.summary.final_time_s;
}

// Seed 000: "Densification rate scales approximately with 1/R^4". The law's dimensions give it
// exactly: F_n ~ gamma R and c_n ~ a^4 / Delta_b ~ R^4, so V ~ Delta_b gamma / R^3 and the strain rate
// V / R ~ R^-4 for geometrically similar packings. Fitted from three radii (least squares).
TEST(DemSeed000, DensificationRateScalesAsInverseFourthPowerOfRadius) {
  const double radii[3] = {5e-6, 10e-6, 20e-6};
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (double r : radii) {
    const double x = std::log(r), y = std::log(kDensify / TimeToDensify(r));  // rate
    sx += x; sy += y; sxx += x * x; sxy += x * y;
  }
  const double slope = (3 * sxy - sx * sy) / (3 * sxx - sx * sx);
  std::printf("densification rate ~ R^%.4f (seed 000: ~R^-4)\n", slope);
  EXPECT_NEAR(slope, -4.0, 0.2);
}

// Approach of a metal sphere on an equal inclusion (sphere on a plane, R = 2 R_metal) against a metal
// pair: the simulated h^3 - h0^3 grows half as fast (law as written, Coble neck a^2 = 4 R_metal h);
// seed 000 states ~16x slower (docs/dem.md compares the candidate neck geometries).
TEST(DemSeed000, MetalInclusionApproachIsHalfTheMetalMetalRate) {
  const Material cu = MaterialPreset("copper");
  const double r = 10e-6, h0 = 1e-3 * r, t_end = 200.0;  // h ~ 0.15 r: necks below the cap r
  double growth[2];
  for (int incl = 0; incl < 2; ++incl) {
    Scene s = testing::TwoSpheres(r, r, h0, cu);
    if (incl) {
      s.materials.push_back(MaterialPreset("ceramic-inclusion"));
      s.particles.material[1] = 1;
    }
    SimulationOptions o;
    o.temperature_K = kT;
    o.end_time_s = t_end;
    o.num_frames = 2;
    o.implicit_tolerance = 1e-4;  // the pair and the plane law each to ~1e-4 (two_sphere_test: 0.5 %)
    const SimulationResult res = Simulate(s, o);
    const double h = res.frames.back().contacts.overlap_m[0];
    growth[incl] = h * h * h - h0 * h0 * h0;
    const double R = incl ? 2.0 * r : r, delta = cu.DeltaB(kT);
    std::printf("%s: h = %.6g, analytic %.6g, a = %.4g\n", incl ? "plane" : "pair", h,
                testing::AnalyticOverlap(h0, R, cu.alpha, cu.gamma_s, delta, t_end), res.frames.back().contacts.neck_radius_m[0]);
  }
  const double ratio = growth[0] / growth[1];
  std::printf("metal-metal / metal-inclusion h^3 growth at equal time: %.4f (seed 000 claims ~16)\n", ratio);
  EXPECT_NEAR(ratio, 2.0, 0.02);
}

// Relative density of the metal matrix: metal volume / (cell volume - inclusion volume).
double MatrixDensity(const DemState& s, const std::vector<bool>& inclusion) {
  double v_metal = 0.0, v_incl = 0.0;
  for (std::int64_t p = 0; p < s.size(); ++p)
    (inclusion[p] ? v_incl : v_metal) += 4.0 / 3.0 * kPi * std::pow(s.radius_m[p], 3);
  // Overlap lenses are small (h0 = 1e-2 R); the rate compares equal packings.
  return v_metal / (s.BoxVolume() - v_incl);
}

// Seed 000 Fig. 2: 20 vol % inclusions roughly halve the densification rate. A periodic FCC cell of
// 32 equal spheres (a stand-in for the seed's 4,000-40,000-particle random packings at 0.64) with
// ~20 vol % switched to ceramic-inclusion (Hertz inclusion-inclusion, particle-on-plane metal-
// inclusion): the rate is the matrix density gain kMatrixGain over the time it takes, with/without.
TEST(DemSeed000, InclusionsRetardDensification) {
  const double r = 10e-6, kWindow = 400.0, kMatrixGain = 0.05;
  double rate[2];
  for (int with = 0; with < 2; ++with) {
    Scene scene;
    scene.materials = {MaterialPreset("copper"), MaterialPreset("ceramic-inclusion")};
    const double box = JitteredFcc(2, r, 0.01, 0.0, 0.0, 5, &scene);
    const double kNeighbour = (2.0 - 0.01) * r;  // centre distance of FCC neighbours
    const std::int64_t n = scene.particles.size();
    std::vector<bool> inclusion(n, false);
    if (with) {
      std::mt19937 rng(3);
      std::vector<std::int64_t> order(n);
      for (std::int64_t k = 0; k < n; ++k) order[k] = k;
      std::shuffle(order.begin(), order.end(), rng);
      double v_all = 0.0, v_incl = 0.0;
      for (double x : scene.particles.radius_m) v_all += x * x * x;
      for (std::int64_t k : order) {
        if (v_incl >= 0.2 * v_all) break;
        inclusion[k] = true;
        scene.particles.material[k] = 1;
        // Inclusion pairs start touching (h = 0): an initial Hertz overlap of 1e-2 R would first
        // push the cell apart (~300x the sintering force) and mask the rate.
        scene.particles.radius_m[k] = 0.5 * kNeighbour;
        v_incl += std::pow(scene.particles.radius_m[k], 3);
      }
      std::printf("inclusions: %.1f vol %%\n", 100.0 * v_incl / v_all);
    }
    SimulationOptions o = Periodic(box, kWindow);
    o.implicit_tolerance = 0.01;
    Simulator sim(scene, o);
    // Time for the matrix to densify by kMatrixGain (linear interpolation on a log time grid).
    const double rho0 = MatrixDensity(sim.state(), inclusion);
    double t_prev = 0.0, rho_prev = rho0, t_gain = 0.0;
    for (int k = 0; k <= 60 && t_gain == 0.0; ++k) {
      const double t = 1e-2 * kWindow * std::pow(100.0, k / 60.0);
      sim.AdvanceTo(t);
      const double rho = MatrixDensity(sim.state(), inclusion);
      if (rho >= rho0 + kMatrixGain)
        t_gain = t_prev + (t - t_prev) * (rho0 + kMatrixGain - rho_prev) / (rho - rho_prev);
      t_prev = t;
      rho_prev = rho;
    }
    ASSERT_GT(t_gain, 0.0) << "matrix did not densify by " << kMatrixGain << " within " << kWindow << " s";
    rate[with] = kMatrixGain / t_gain;
    std::printf("%s inclusions: %lld steps, matrix density %.4f -> %.4f in %.4g s\n", with ? "with" : "without",
                static_cast<long long>(sim.state().step), rho0, rho0 + kMatrixGain, t_gain);
    EXPECT_GT(rate[with], 0.0);
  }
  std::printf("matrix densification rate with / without 20 vol %% inclusions: %.3f (seed 000: ~0.5)\n",
              rate[1] / rate[0]);
  EXPECT_LT(rate[1], 0.9 * rate[0]);
}

// Seed 000 section 3: coarsening from a polydisperse packing. Solid volume conserved to round-off;
// volume flows from small to large particles, so the size distribution spreads and the volume-weighted
// mean radius R_v = sum r^4 / sum r^3 grows (the number mean falls until particles vanish: seed 000's
// mean size 13 -> 48 um comes with 40,000 -> 740 particles, i.e. from removals late in sintering).
// Seed 000 fits R^n - R0^n ~ t with n = 3 early and n = 2 late; see the fit below for what a short
// run can show.
TEST(DemSeed000, CoarseningConservesVolumeAndFollowsAGrowthLaw) {
  const double r = 10e-6;
  // A free polydisperse block (coarsening needs no cell; a 2-cell periodic FCC is too small for
  // growing radii under the minimum-image limit).
  Scene scene = testing::CubicBlock(3, 3, 3, r, 0.02, 0.15, 0.0, 9, MaterialPreset("copper"));
  SimulationOptions o;
  o.temperature_K = kT;
  o.end_time_s = 200.0;
  // 0.01: the fitted exponent is within 1e-3 of its converged value (0.764 at 0.002; 0.767 at 0.02,
  // 26 steps) in 32 steps (the lagged-coefficient step needed 102 at 0.02 for 0.765).
  o.implicit_tolerance = 0.01;
  o.coarsening = true;
  o.num_frames = 16;
  o.frame_spacing = "log";
  o.first_frame_s = 0.2;
  const SimulationResult res = Simulate(scene, o);
  ASSERT_EQ(res.summary.termination, Termination::kEndTime);
  EXPECT_NEAR(res.summary.final_solid_volume_m3, res.summary.initial_solid_volume_m3,
              1e-12 * res.summary.initial_solid_volume_m3);
  std::vector<double> t, rv;
  double r_min0 = 0, r_max0 = 0, r_min = 0, r_max = 0, r_num0 = 0, r_num = 0;
  for (const Frame& f : res.frames) {
    double s3 = 0.0, s4 = 0.0, s1 = 0.0;
    double lo = 1e300, hi = 0.0;
    for (double x : f.particles.radius_m) {
      s1 += x; s3 += x * x * x; s4 += x * x * x * x;
      lo = std::min(lo, x); hi = std::max(hi, x);
    }
    t.push_back(f.time_s);
    rv.push_back(s4 / s3);
    if (t.size() == 1) { r_min0 = lo; r_max0 = hi; r_num0 = s1 / f.particles.size(); }
    r_min = lo; r_max = hi; r_num = s1 / f.particles.size();
  }
  for (std::size_t k = 1; k < rv.size(); ++k) EXPECT_GE(rv[k], rv[k - 1] * (1.0 - 1e-12));
  EXPECT_LT(r_min, r_min0);
  EXPECT_GT(r_max, r_max0);
  // Early-stage law: the exchanged volume is the lens volume ~ pi h^2 R / 2 per contact and h^3 ~ t, so
  // R_v - R_v0 ~ t^(2/3) while the changes are small. Fitted exponent m (least squares in log-log).
  // Seed 000's R^n - R0^n ~ t (n = 3 -> 2) describes the late stage where particles vanish; at a 1-2 %
  // radius change n is not identifiable (R^n - R0^n ~ n R0^(n-1) dR for every n).
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int m_points = 0;
  for (std::size_t k = 1; k < t.size(); ++k) {
    if (t[k] < 0.1 * t.back()) continue;  // the last decade: h several times the initial overlap
    const double x = std::log(t[k]), y = std::log(rv[k] - rv[0]);
    sx += x; sy += y; sxx += x * x; sxy += x * y;
    ++m_points;
  }
  const double m = (m_points * sxy - sx * sy) / (m_points * sxx - sx * sx);
  std::printf("coarsening (%lld steps): %lld -> %lld particles, R_v %.4f -> %.4f um, number mean %.4f -> %.4f um, "
              "r_min %.3f -> %.3f um, r_max %.3f -> %.3f um; R_v - R_v0 ~ t^%.3f (lens law: 2/3)\n",
              static_cast<long long>(res.summary.steps), static_cast<long long>(res.summary.num_particles_initial),
              static_cast<long long>(res.summary.num_particles_final), 1e6 * rv.front(), 1e6 * rv.back(), 1e6 * r_num0,
              1e6 * r_num, 1e6 * r_min0, 1e6 * r_min, 1e6 * r_max0, 1e6 * r_max, m);
  EXPECT_NEAR(m, 2.0 / 3.0, 0.1);
}

}  // namespace
}  // namespace tomosinter::dem
