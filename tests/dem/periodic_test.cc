// Periodic box (seed 000): lattices in a periodic cell behave like the infinite lattice (each contact
// follows PHYSICS.md's two-sphere law, the cell shrinks with the contacts), a cluster across a face
// equals the same cluster unwrapped, densities follow rho0 V0 / V, and the limits are refused.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "core/error.h"
#include "core/units.h"
#include "dem/contact_law.h"
#include "dem/periodic_box.h"
#include "dem/simulator.h"
#include "tests/dem/test_util.h"

namespace tomosinter::dem {
namespace {

constexpr double kT = 1273.0;
constexpr double kR = 10e-6;
constexpr double kH0 = 5e-3 * kR;  // initial overlap of every lattice contact

// Lattice of n^3 cubic cells of equal spheres, neighbours at 2R - h0; returns the cell edge in `box`.
Scene Lattice(int n, bool fcc, const Material& m, double* box) {
  Scene s;
  s.materials = {m};
  *box = testing::PeriodicLattice(n, fcc, kR, kH0 / kR, 0.0, 0.0, 1, &s);
  return s;
}

SimulationOptions PeriodicOptions(double box, double t_end) {
  SimulationOptions o = testing::PeriodicOptions(box, t_end, kT);
  o.num_frames = 8;
  o.frame_spacing = "log";
  o.first_frame_s = 1e-3 * t_end;
  return o;
}

// Every contact of the lattice follows h^3 = h0^3 + 3 alpha gamma_s Delta_b t/(2R) (zero stress and
// symmetry leave F_n = 0 on each contact), the cell edge stays n (2R - h) per neighbour direction,
// and the density is rho0 V0/V with rho0 the analytic solid fraction.
void CheckLattice(int n, bool fcc, int contacts_per_particle) {
  const Material m = MaterialPreset("copper");
  double box = 0.0;
  const Scene scene = Lattice(n, fcc, m, &box);
  const double delta = m.DeltaB(kT), h_end = 0.05 * kR;
  const double t_end = (std::pow(h_end, 3) - std::pow(kH0, 3)) * 2.0 * kR / (3.0 * m.alpha * m.gamma_s * delta);
  Simulator sim(scene, PeriodicOptions(box, t_end));
  const std::int64_t np = scene.particles.size();
  const double per_particle = fcc ? 4.0 : 1.0;
  const double rho0 = (np / per_particle) *
                      (per_particle * 4.0 / 3.0 * kPi * kR * kR * kR -
                       0.5 * per_particle * contacts_per_particle * LensVolume(kR, kR, 2.0 * kR - kH0)) /
                      std::pow(box, 3);
  EXPECT_NEAR(sim.initial_relative_density(), rho0, 1e-12 * rho0);
  const SimulationResult r = sim.Run();
  ASSERT_EQ(r.summary.termination, Termination::kEndTime);
  double worst = 0.0;
  for (const Frame& f : r.frames) {
    ASSERT_EQ(f.contacts.size(), np * contacts_per_particle / 2) << "t = " << f.time_s;
    if (f.time_s == 0.0) continue;
    const double ha = testing::AnalyticOverlap(kH0, kR, m.alpha, m.gamma_s, delta, f.time_s);
    for (std::int64_t k = 0; k < f.contacts.size(); ++k)
      worst = std::max(worst, std::abs(f.contacts.overlap_m[k] / ha - 1.0));
  }
  EXPECT_LT(worst, 5e-3) << "largest deviation from the two-sphere law";
  // Infinite lattice: the cell edge follows the contacts, L = n a(h), a = c (2R - h).
  const DemState& st = sim.state();
  const double h = st.contacts[0].overlap_m;
  const double edge = n * (fcc ? std::sqrt(2.0) : 1.0) * (2.0 * kR - h);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(st.box_m[k], edge, 1e-9 * edge);
  for (const DemContact& c : st.contacts) EXPECT_NEAR(c.overlap_m, h, 1e-7 * h);  // LDL^T round-off x cond ~ 1/eps, over ~500 steps
  EXPECT_GT(h, 0.9 * h_end);
  // Density: rho0 V0 / V (the curve) and > rho0.
  const double rho_end = r.relative_density.value.back();
  EXPECT_NEAR(rho_end, rho0 * std::pow(box / edge, 3), 1e-9);
  EXPECT_GT(rho_end, rho0);
  std::printf("%s %d^3 periodic lattice: %lld contacts, h/h_analytic - 1 <= %.2e, rho %.5f -> %.5f, %lld steps\n",
              fcc ? "fcc" : "sc", n, static_cast<long long>(st.contacts.size()), worst, rho0, rho_end,
              static_cast<long long>(r.summary.steps));
}

TEST(DemPeriodic, SimpleCubicCellIsTheInfiniteLattice) { CheckLattice(3, false, 6); }
TEST(DemPeriodic, FccCellIsTheInfiniteLattice) { CheckLattice(2, true, 12); }

// A jittered, polydisperse cluster straddling two faces of a large cell evolves exactly like the same
// cluster without a box: same overlaps, necks, minimum-image branch vectors and orientations.
TEST(DemPeriodic, ClusterAcrossFacesEqualsUnwrapped) {
  const Material m = MaterialPreset("copper");
  Scene free_scene = testing::CubicBlock(3, 2, 2, kR, 0.04, 0.1, 0.04, 7, m);
  const double box = 16.0 * kR;
  SimulationOptions o;
  o.temperature_K = kT;
  o.end_time_s = 200.0;
  o.num_frames = 2;
  o.implicit_necks = "lagged";  // the step scheme a periodic cell uses (docs/dem.md "Integrators")
  const SimulationResult rf = Simulate(free_scene, o);
  // Shift so that the block's centre sits on the edge x = y = 0 of the cell (it wraps across two faces).
  Scene wrapped = free_scene;
  Vec3 centre = Vec3::Zero();
  for (const Vec3& x : free_scene.particles.position_m) centre += x;
  centre /= static_cast<double>(free_scene.particles.size());
  for (Vec3& x : wrapped.particles.position_m) x += Vec3(0.0, 0.0, 0.5 * box) - centre;
  SimulationOptions op = o;
  op.boundary = "periodic";
  op.box_x_m = op.box_y_m = op.box_z_m = box;
  Simulator sim(wrapped, op);
  int across = 0;
  for (const DemContact& c : sim.state().contacts)
    across += !PeriodicShift(sim.state(), c.i, c.j).isZero();
  EXPECT_GT(across, 3) << "the cluster must cross the faces";
  const SimulationResult rp = sim.Run();
  const ParticleSet& pf = rf.frames.back().particles;
  const ParticleSet& pp = rp.frames.back().particles;
  const ContactSet& cf = rf.frames.back().contacts;
  const ContactSet& cp = rp.frames.back().contacts;
  ASSERT_EQ(cf.size(), cp.size());
  double h_max = 0.0;
  for (std::int64_t k = 0; k < cf.size(); ++k) h_max = std::max(h_max, cf.overlap_m[k]);
  EXPECT_GT(h_max, 0.05 * kR) << "the cluster must have sintered";
  for (std::int64_t k = 0; k < cf.size(); ++k) {
    EXPECT_EQ(cf.i[k], cp.i[k]);
    EXPECT_EQ(cf.j[k], cp.j[k]);
    EXPECT_NEAR(cp.overlap_m[k], cf.overlap_m[k], 1e-9 * kR);
    EXPECT_NEAR(cp.neck_radius_m[k], cf.neck_radius_m[k], 1e-9 * kR);
  }
  const Vec3 L = Vec3::Constant(box);  // the cell hardly moves for an isolated cluster
  EXPECT_LT((sim.state().box_m - L).norm(), 1e-9 * box);
  for (std::int64_t p = 1; p < pf.size(); ++p) {
    const Vec3 bf = pf.position_m[p] - pf.position_m[0];
    const Vec3 bp = MinimumImage(pp.position_m[p] - pp.position_m[0], sim.state().box_m);
    EXPECT_LT((bf - bp).norm(), 1e-9 * kR) << "particle " << p;
    const Quat dq = pf.world_from_particle[p].conjugate() * pp.world_from_particle[p];
    EXPECT_LT(2.0 * std::atan2(dq.vec().norm(), std::abs(dq.w())), 1e-8) << "particle " << p;
    for (int k = 0; k < 3; ++k) {
      EXPECT_GE(pp.position_m[p][k], 0.0);
      EXPECT_LT(pp.position_m[p][k], sim.state().box_m[k]);
    }
  }
}

TEST(DemPeriodic, MinimumImageAndWrapping) {
  const Vec3 box(10.0, 20.0, 30.0);
  EXPECT_TRUE(MinimumImage(Vec3(6.0, -11.0, 14.0), box).isApprox(Vec3(-4.0, 9.0, 14.0)));
  EXPECT_TRUE(MinimumImage(Vec3(6.0, -11.0, 14.0), Vec3::Zero()).isApprox(Vec3(6.0, -11.0, 14.0)));
  DemState s;
  s.box_m = box;
  s.position_m = {Vec3(-1.0, 41.0, 29.0), Vec3(9.5, 0.5, -1e-300)};
  s.WrapPositions();
  EXPECT_TRUE(s.position_m[0].isApprox(Vec3(9.0, 1.0, 29.0)));
  for (const Vec3& x : s.position_m)
    for (int k = 0; k < 3; ++k) {
      EXPECT_GE(x[k], 0.0);
      EXPECT_LT(x[k], box[k]);
    }
  EXPECT_TRUE(s.Branch(0, 1).isApprox(Vec3(0.5, -0.5, 1.0)));
}

TEST(DemPeriodic, RefusesSmallCellsAndTheExplicitIntegrator) {
  const Material m = MaterialPreset("copper");
  double box = 0.0;
  const Scene one = Lattice(1, false, m, &box);  // one particle touching its own images
  EXPECT_THROW(Simulator(one, PeriodicOptions(box, 1.0)), OptionError);
  const Scene fcc1 = Lattice(1, true, m, &box);  // four particles, each image pair twice in reach
  EXPECT_THROW(Simulator(fcc1, PeriodicOptions(box, 1.0)), OptionError);
  SimulationOptions o = PeriodicOptions(1e-3, 1.0);
  o.integrator = "explicit";
  EXPECT_THROW(o.Check(), OptionError);
  o = PeriodicOptions(1e-3, 1.0);
  o.box_y_m = 0.0;
  EXPECT_THROW(o.Check(), OptionError);
}

TEST(DemPeriodic, CheckpointResumesBitIdentically) {
  const Material m = MaterialPreset("copper");
  double box = 0.0;
  Scene scene = Lattice(3, false, m, &box);
  // Jitter so that the particles move and the cell shrinks anisotropically.
  Scene jit = testing::CubicBlock(3, 3, 3, kR, 0.02, 0.05, 0.02, 3, m);
  scene.particles = jit.particles;
  for (Vec3& x : scene.particles.position_m) x += Vec3::Constant(0.25 * (2.0 * kR - kH0));
  SimulationOptions o = PeriodicOptions(3.0 * (2.0 * kR - 0.02 * kR), 100.0);
  o.num_frames = 2;
  const std::string path = (std::filesystem::temp_directory_path() / "demphys_periodic.ckpt").string();
  Simulator a(scene, o);
  a.AdvanceTo(2.0);
  a.SaveCheckpoint(path);
  a.AdvanceTo(5.0);
  Simulator b = Simulator::Resume(path, scene, o);
  b.AdvanceTo(5.0);
  std::filesystem::remove(path);
  EXPECT_EQ(a.state().box_m, b.state().box_m);
  EXPECT_EQ(a.state().box_rate, b.state().box_rate);
  EXPECT_EQ(a.state().position_m, b.state().position_m);
  EXPECT_LT(a.state().box_m.x(), o.box_x_m);
  EXPECT_GT(a.state().step, 20);
}

}  // namespace
}  // namespace tomosinter::dem
