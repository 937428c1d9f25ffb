// dem_bench: performance figures of the sintering DEM (docs/performance.md). Plain main; figures to
// stdout. Modes:
//   dem_bench tradeoff [--n N] [--end S]     final relative-density error against wall time for both
//                                            integrators at several tolerances on a random packing
//                                            (reference: implicit at tolerance 1e-4)
//   dem_bench scaling [--sizes 100,1000,...] [--end S] [--cap S] [--integrators implicit,explicit]
//                     [--tile-above N] [--orderings amd,metis,nesdis,auto] [--max-gflop G]
//                                            cost (steps, wall, CPU, particle-steps/s, CG iterations,
//                                            factor size, flops and the solver's time split) against N
//                                            for random packings at 0.62; above --tile-above (default
//                                            12,500) particles the periodic packing of N/8 is tiled 2x2x2;
//                                            --orderings: one factorisation + solve of the initial system
//                                            per ordering first (symbolic figures only above --max-gflop,
//                                            default 300); --integrators none skips the runs
//   dem_bench opal [--k 40] [--until 0.9] [--cap S] [--tol T] [--cache FILE] [--orderings LIST [--run no]]
//                                            seed 002's inverse opal (alumina, 1473 K) from the node
//                                            density 0.62 to --until, implicit integrator
//   dem_bench copper [--n 7600] [--cap S] [--tol T] [--voxel 2.1e-6] [--capture-voxels 0.5]
//                    [--presinter-s 600] [--inflate F] [--save FILE] [--compare FILE]
//                                            seed 003's copper scene (cylinder packing, mean diameter
//                                            59.9 um) through its heating schedule, implicit;
//                                            --save writes the end state (densities at the frames,
//                                            positions, orientations), --compare prints this run's
//                                            differences from such a saved reference run
// Common: --threads T (default 2).
// The random packings are phantom/packing.h force-biased packings (periodic box or cylinder) simulated
// with free boundaries; radii are scaled by kContactInflation so that near-touching pairs start as
// contacts (a green compact is connected; seed 002 allows 0.1 % overlap in its fill).
#include <omp.h>
#include <sys/resource.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "core/contacts.h"
#include "core/material.h"
#include "core/measure.h"
#include "core/units.h"
#include "dem/integrators.h"
#include "dem/simulator.h"
#include "phantom/inverse_opal.h"
#include "phantom/packing.h"

using namespace tomosinter;
using namespace tomosinter::dem;

namespace {

// Radii x this: the force-biased packings leave gaps of 1-5 % R between neighbours (measured at 0.62:
// Z = 2.8 for gaps below 2 % R, 6.7 below 5 %); 2 % inflation connects the network (density x 1.06).
constexpr double kContactInflation = 1.02;

double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}
double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

struct Args {
  std::map<std::string, std::string> kv;
  std::string Get(const std::string& k, const std::string& def) const {
    auto it = kv.find(k);
    return it == kv.end() ? def : it->second;
  }
  double D(const std::string& k, double def) const { return kv.count(k) ? std::atof(kv.at(k).c_str()) : def; }
  std::vector<std::string> List(const std::string& k, const std::string& def) const {
    std::vector<std::string> out;
    std::stringstream ss(Get(k, def));
    std::string item;
    while (std::getline(ss, item, ',')) out.push_back(item);
    return out;
  }
};

Scene SceneFrom(ParticleSet p, const Material& m, const HeatingSchedule& schedule = {},
                double inflation = kContactInflation) {
  for (double& r : p.radius_m) r *= inflation;
  for (auto& k : p.material) k = 0;
  Scene s;
  s.particles = std::move(p);
  s.materials = {m};
  s.schedule = schedule;
  return s;
}

// Monodisperse random packing of about n spheres of radius r at density 0.62 in a periodic box; with
// tile > 1 a periodic packing of n / tile^3 copied tile^3 times (the copies join seamlessly: the
// force-biased fill is periodic), which keeps the generator's cost of large N in reach.
ParticleSet RandomPacking(std::int64_t n, double r, std::uint64_t seed, int tile = 1) {
  phantom::PackingOptions po;
  po.container = phantom::ContainerKind::kPeriodicBox;
  po.sizes.mean_radius_m = r;
  po.target_density = 0.62;
  po.seed = seed;
  const double n_cell = static_cast<double>(n) / (tile * tile * tile);
  po.box_size_m = Vec3::Constant(std::cbrt(n_cell * 4.0 / 3.0 * kPi * r * r * r / po.target_density));
  const ParticleSet cell = phantom::GeneratePacking(po);
  if (tile == 1) return cell;
  ParticleSet out;
  out.reserve(cell.size() * tile * tile * tile);
  for (int a = 0; a < tile; ++a)
    for (int b = 0; b < tile; ++b)
      for (int c = 0; c < tile; ++c)
        for (std::int64_t k = 0; k < cell.size(); ++k)
          out.Add(out.size(), cell.position_m[k] + po.box_size_m.cwiseProduct(Vec3(a, b, c)), cell.radius_m[k]);
  return out;
}

struct RunFigures {
  double wall_s = 0, cpu_s = 0, density = NAN, final_time_s = 0;
  std::int64_t steps = 0, cg = 0, contacts = 0, formed = 0;
  bool finished = false;
  LinearSolverStats solver;
};

FactorOrdering OrderingFrom(const std::string& name) {
  if (name == "amd") return FactorOrdering::kAmd;
  if (name == "metis") return FactorOrdering::kMetis;
  if (name == "nesdis") return FactorOrdering::kNesdis;
  if (name != "auto") {
    std::fprintf(stderr, "dem_bench: --ordering %s: expected auto, amd, metis or nesdis\n", name.c_str());
    std::exit(2);
  }
  return FactorOrdering::kAuto;
}

// The linear solver's figures as table cells: factorisations (analyses / of them with a new ordering), nnz(L), GFlop of one
// factorisation, seconds per analysis and per factorisation, ms per triangular-solve pair and per
// product, assembly seconds in all.
std::string SolverCells(const LinearSolverStats& st) {
  if (st.solves == 0) return "- | - | - | - | - | - | - |";
  char buf[256];
  const double it = std::max<double>(1.0, static_cast<double>(st.iterations + st.factorisations));
  std::snprintf(buf, sizeof(buf), "%lld (%lld / %lld) | %.3g | %.3g | %.2f | %.2f | %.2f | %.2f | %.1f |",
                static_cast<long long>(st.factorisations), static_cast<long long>(st.analyses),
                static_cast<long long>(st.orderings), st.factor_nnz,
                1e-9 * st.factor_flops, st.analyses > 0 ? st.analyse_s / st.analyses : 0.0,
                st.factorisations > 0 ? st.factorise_s / st.factorisations : 0.0, 1e3 * st.precondition_s / it,
                1e3 * st.apply_s / it, st.assemble_s);
  return buf;
}
constexpr const char* kSolverHeader =
    " factorisations (analyses / orderings) | nnz(L) | GFlop/factor | analyse (s) | factor (s) | tri-solve (ms) | product (ms) | "
    "assembly (s) |";

// Solver options every mode takes from the command line (--cg-tol, --reg).
void SolverOptions(const Args& a, SimulationOptions* o) {
  o->cg_tolerance = a.D("--cg-tol", o->cg_tolerance);
  o->implicit_regulariser = a.D("--reg", o->implicit_regulariser);
}

RunFigures RunTo(const Scene& scene, SimulationOptions o, double cap_s) {
  RunFigures f;
  o.max_wall_time_s = cap_s;
  o.num_frames = 2;
  o.record_frames = false;
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = CpuSeconds();
  Simulator sim(scene, o);
  const SimulationResult r = sim.Run();
  f.wall_s = Since(t0);
  f.cpu_s = CpuSeconds() - c0;
  f.steps = r.summary.steps;
  f.cg = r.summary.cg_iterations;
  f.formed = r.summary.contacts_formed;
  f.final_time_s = sim.state().time_s;
  f.contacts = static_cast<std::int64_t>(sim.state().contacts.size());
  f.finished = r.summary.termination == Termination::kEndTime;
  f.density = f.finished ? sim.RelativeDensity() : NAN;
  f.solver = sim.solver_stats();
  return f;
}

int Tradeoff(const Args& a) {
  const Material cu = MaterialPreset("copper");
  const std::int64_t n = static_cast<std::int64_t>(a.D("--n", 200));
  const Scene scene = SceneFrom(RandomPacking(n, 5e-6, 7), cu);
  SimulationOptions o;
  o.temperature_K = 1273;
  o.end_time_s = a.D("--end", 2.0);
  SolverOptions(a, &o);
  const double cap = a.D("--cap", 120);
  SimulationOptions ref = o;
  ref.implicit_tolerance = a.D("--ref-tol", 1e-4);
  const RunFigures rf = RunTo(scene, ref, 10 * cap);
  std::printf("# scene: %lld-particle random packing (0.62), copper R = 5 um, 1273 K, %g s; reference "
              "density %.8f (implicit, tol %g, %lld steps, %.2f s wall)\n",
              static_cast<long long>(scene.particles.size()), o.end_time_s, rf.density,
              ref.implicit_tolerance, static_cast<long long>(rf.steps), rf.wall_s);
  std::printf("| integrator | tolerance | steps | wall (s) | CPU (s) | final-density error | particle-steps/s |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  for (const std::string& integ : a.List("--integrators", "implicit,explicit"))
    for (const std::string& tol : a.List("--tols", "0.05,0.02,0.01,0.005,0.002")) {
      SimulationOptions q = o;
      q.integrator = integ;
      q.implicit_tolerance = q.explicit_tolerance = std::atof(tol.c_str());
      const RunFigures f = RunTo(scene, q, cap);
      std::printf("| %s | %s | %lld | %.3f | %.3f | %.2e | %.3g |\n", integ.c_str(), tol.c_str(),
                  static_cast<long long>(f.steps), f.wall_s, f.cpu_s, std::abs(f.density - rf.density) / rf.density,
                  f.steps * static_cast<double>(scene.particles.size()) / f.wall_s);
      std::fflush(stdout);
    }
  return 0;
}

// One factorisation and solve of the scene's initial implicit system (the simulator's network and
// pseudo-inertia, reduced time) per fill-reducing ordering: where the solver's time goes at this N.
void FactorTable(const Scene& scene, const SimulationOptions& o, const std::vector<std::string>& orderings,
                 double max_gflop) {
  DemState st = FromParticleSet(scene.particles);
  const std::size_t n = static_cast<std::size_t>(st.size());
  Network net(scene.materials, o);
  const auto t0 = std::chrono::steady_clock::now();
  net.SeedContacts(&st);
  net.Evaluate(&st, {1.0}, 0.0, {});
  std::vector<double> mass, inertia;
  ParticleMasses(st, scene.materials, &mass, &inertia);
  std::vector<Mat6> blocks;
  net.DiagonalBlocks(&blocks);
  double tr_k = 0.0, tr_m = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    tr_k += blocks[k].trace();
    tr_m += 3.0 * (mass[k] + inertia[k]);
  }
  std::vector<double> reg_m(n), reg_i(n);
  for (std::size_t k = 0; k < n; ++k) {
    reg_m[k] = o.implicit_regulariser * tr_k / tr_m * mass[k];
    reg_i[k] = o.implicit_regulariser * tr_k / tr_m * inertia[k];
  }
  const std::vector<char> fixed(n, 0);
  Eigen::VectorXd b;
  net.StaticForce(&b);
  std::printf("# N = %zu, %zu contacts (network set up in %.1f s); one factorisation and CG solve per ordering:\n",
              n, st.contacts.size(), Since(t0));
  std::printf("| ordering | CG it |%s wall (s) | CPU (s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n", kSolverHeader);
  for (const std::string& name : orderings) {
    const FactorEstimate e = EstimateFactor(net, reg_m, reg_i, fixed, OrderingFrom(name));
    if (1e-9 * e.flops > max_gflop) {  // symbolic figures only: the factorisation is out of reach
      std::printf("| %s | - | - (1) | %.3g | %.3g | %.2f | not run (> %g GFlop) | - | - | - | - | - |\n", name.c_str(),
                  e.nnz, 1e-9 * e.flops, e.analyse_s, max_gflop);
      continue;
    }
    ViscousFactorCache cache;
    cache.ordering = OrderingFrom(name);
    Eigen::MatrixXd x = Eigen::MatrixXd::Zero(b.size(), 1);
    double res = 0.0;
    const auto t1 = std::chrono::steady_clock::now();
    const double c1 = CpuSeconds();
    const int it = SolveViscousNetwork(net, reg_m, reg_i, fixed, b, o.cg_tolerance, o.cg_max_iterations, &x, &res, &cache);
    std::printf("| %s | %d | %s %.2f | %.2f |\n", name.c_str(), it, SolverCells(cache.stats).c_str(), Since(t1),
                CpuSeconds() - c1);
    std::fflush(stdout);
  }
}

int Scaling(const Args& a) {
  const Material cu = MaterialPreset("copper");
  SimulationOptions o;
  o.temperature_K = 1273;
  o.end_time_s = a.D("--end", 0.5);
  o.implicit_tolerance = o.explicit_tolerance = a.D("--tol", 1e-2);
  SolverOptions(a, &o);
  const double cap = a.D("--cap", 60);
  std::printf("# random packings at 0.62, copper R = 5 um, 1273 K, %g s of sintering, tolerance %g, cap %g s wall\n",
              o.end_time_s, o.implicit_tolerance, cap);
  const auto integrators = a.List("--integrators", "implicit,explicit");
  const auto orderings = a.List("--orderings", "");
  const std::int64_t tile_above = static_cast<std::int64_t>(a.D("--tile-above", 12500));
  for (const std::string& ns : a.List("--sizes", "100,1000,5000")) {
    const std::int64_t n = std::atoll(ns.c_str());
    const auto t0 = std::chrono::steady_clock::now();
    const Scene s = SceneFrom(RandomPacking(n, 5e-6, 5, n > tile_above ? 2 : 1), cu);
    const double t_pack = Since(t0);
    if (!orderings.empty()) FactorTable(s, o, orderings, a.D("--max-gflop", 300));
    if (integrators.empty() || integrators[0] == "none") continue;
    std::printf("| N | integrator | packing (s) | steps | wall (s) | CPU (s) | particle-steps/s | particle-steps/CPU s | "
                "CG it/step | contacts | done |%s\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
                kSolverHeader);
    for (const std::string& integ : integrators) {
      SimulationOptions q = o;
      q.integrator = integ;
      const RunFigures f = RunTo(s, q, cap);
      std::printf("| %lld | %s | %.1f | %lld | %.2f | %.2f | %.3g | %.3g | %.1f | %lld | %s | %s\n",
                  static_cast<long long>(s.particles.size()), integ.c_str(), t_pack, static_cast<long long>(f.steps),
                  f.wall_s, f.cpu_s, f.steps * static_cast<double>(s.particles.size()) / f.wall_s,
                  f.steps * static_cast<double>(s.particles.size()) / f.cpu_s,
                  f.steps > 0 ? static_cast<double>(f.cg) / f.steps : 0.0, static_cast<long long>(f.contacts),
                  f.finished ? "yes" : "cap", SolverCells(f.solver).c_str());
      std::fflush(stdout);
    }
  }
  return 0;
}

// Relative density of a particle subset from the volumetric strain of the affine fit of its centres
// (the simulator's "affine" measure restricted to a measurement region, like seed 002's spheres).
double SubsetDensity(const DemState& s, const std::vector<std::int64_t>& idx, const std::vector<Vec3>& x0,
                     double rho0) {
  Vec3 cf = Vec3::Zero(), ct = Vec3::Zero();
  for (std::size_t k = 0; k < idx.size(); ++k) { cf += x0[k]; ct += s.position_m[idx[k]]; }
  cf /= static_cast<double>(idx.size());
  ct /= static_cast<double>(idx.size());
  Mat3 xx = Mat3::Zero(), xy = Mat3::Zero();
  for (std::size_t k = 0; k < idx.size(); ++k) {
    xx += (x0[k] - cf) * (x0[k] - cf).transpose();
    xy += (x0[k] - cf) * (s.position_m[idx[k]] - ct).transpose();
  }
  return rho0 / xx.ldlt().solve(xy).determinant();
}

// Advances in geometrically growing chunks until the measured density reaches `until` (or the cap),
// printing the curve; returns the wall time when `until` was reached (interpolated), NaN otherwise.
template <typename DensityFn>
void RunUntilDensity(Simulator* sim, const DensityFn& density, double until, double t_first, double cap_s,
                     std::int64_t n) {
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = CpuSeconds();
  double t = t_first, rho_prev = density(), wall_prev = 0.0, t_prev = 0.0;
  std::printf("| t (s) | density | steps | contacts | wall (s) | CPU (s) | CG it |%s\n"
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n", kSolverHeader);
  std::printf("| 0 | %.4f | 0 | %zu | 0 | 0 | 0 | %s\n", rho_prev, sim->state().contacts.size(),
              SolverCells(LinearSolverStats{}).c_str());
  while (true) {
    sim->AdvanceTo(t);
    const double rho = density(), wall = Since(t0);
    t = std::min(t, sim->state().time_s);  // a chunk cut by the wall-time cap
    const LinearSolverStats st = sim->solver_stats();
    std::printf("| %.4g | %.4f | %lld | %zu | %.1f | %.1f | %lld | %s\n", t, rho, static_cast<long long>(sim->state().step),
                sim->state().contacts.size(), wall, CpuSeconds() - c0, static_cast<long long>(st.iterations),
                SolverCells(st).c_str());
    std::printf("#   steps by limit: %s; %lld contacts formed\n", sim->summary().StepLimitReport().c_str(),
                static_cast<long long>(sim->summary().contacts_formed));
    std::fflush(stdout);
    if (rho >= until) {
      const double w = (until - rho_prev) / (rho - rho_prev);
      std::printf("# density %.3f reached at t = %.4g s after %.1f s wall (interpolated), %lld steps, "
                  "%.3g particle-steps/s\n", until, t_prev + w * (t - t_prev), wall_prev + w * (wall - wall_prev),
                  static_cast<long long>(sim->state().step), sim->state().step * static_cast<double>(n) / wall);
      return;
    }
    if (wall > cap_s) {
      std::printf("# cap: density %.4f after %.1f s wall (%.1f s CPU), t = %.4g s, %lld steps\n", rho, wall,
                  CpuSeconds() - c0, t, static_cast<long long>(sim->state().step));
      return;
    }
    rho_prev = rho;
    wall_prev = wall;
    t_prev = t;
    t *= 1.25;
  }
}

int Opal(const Args& a) {
  phantom::InverseOpalOptions io;
  io.size_ratio_k = a.D("--k", 40);
  io.shrink_xi = phantom::InverseOpalOptions::PaperShrinkFactor(io.size_ratio_k);
  io.template_diameter_m = io.size_ratio_k * 100e-9;  // d_P = 100 nm (seed 002 Table II)
  const auto t0 = std::chrono::steady_clock::now();
  phantom::InverseOpal opal;
  // --cache FILE: the generated filler (the fill of 3.35 k^3 spheres takes minutes at k = 40) is read
  // from FILE when it exists and written to it otherwise ("edge" line, then "x y z r" per particle).
  const std::string cache = a.Get("--cache", "");
  if (FILE* in = cache.empty() ? nullptr : std::fopen(cache.c_str(), "r")) {
    double x, y, z, r;
    if (std::fscanf(in, "edge %lf", &opal.cube_edge_m) != 1) {
      std::fprintf(stderr, "dem_bench: --cache %s: first line must be 'edge <metres>'\n", cache.c_str());
      return 2;
    }
    while (std::fscanf(in, "%lf %lf %lf %lf", &x, &y, &z, &r) == 4) opal.filler.Add(opal.filler.size(), Vec3(x, y, z), r);
    std::fclose(in);
  } else {
    opal = phantom::GenerateInverseOpal(io);
    if (FILE* out = cache.empty() ? nullptr : std::fopen(cache.c_str(), "w")) {
      std::fprintf(out, "edge %.17g\n", opal.cube_edge_m);
      for (std::int64_t k = 0; k < opal.filler.size(); ++k)
        std::fprintf(out, "%.17g %.17g %.17g %.17g\n", opal.filler.position_m[k].x(), opal.filler.position_m[k].y(),
                     opal.filler.position_m[k].z(), opal.filler.radius_m[k]);
      std::fclose(out);
    }
  }
  std::printf("# inverse opal k = %g: %lld particles of d = 100 nm (%s in %.1f s)\n", io.size_ratio_k,
              static_cast<long long>(opal.filler.size()), cache.empty() ? "generated" : cache.c_str(), Since(t0));
  const Scene scene = SceneFrom(opal.filler, MaterialPreset("alumina"));
  SimulationOptions o;
  o.temperature_K = 1473;
  o.end_time_s = 1e9;
  o.implicit_tolerance = a.D("--tol", 1e-2);
  SolverOptions(a, &o);
  if (a.kv.count("--orderings")) {  // the factor of the initial system first, as in `scaling`
    FactorTable(scene, o, a.List("--orderings", ""), a.D("--max-gflop", 300));
    if (a.Get("--run", "yes") == "no") return 0;
  }
  o.max_wall_time_s = a.D("--cap", 600);  // per chunk (AdvanceTo restarts the clock)
  o.record_frames = false;
  o.num_frames = 2;
  Simulator sim(scene, o);
  // Measurement sphere at the octapodal node (the cube centre): radius 0.8 of the node's inscribed
  // radius (sqrt(2)/2 - 1/2) D_T, initial density from the sampled solid fraction of a cube inside it.
  const Vec3 centre = Vec3::Constant(0.5 * opal.cube_edge_m);
  const double r_node = 0.8 * (std::sqrt(0.5) - 0.5) * io.template_diameter_m;
  std::vector<std::int64_t> idx;
  std::vector<Vec3> x0;
  for (std::int64_t p = 0; p < sim.state().size(); ++p)
    if ((sim.state().position_m[p] - centre).norm() < r_node) { idx.push_back(p); x0.push_back(sim.state().position_m[p]); }
  Box3 box;
  box.lo = centre - Vec3::Constant(r_node / std::sqrt(3.0));
  box.hi = centre + Vec3::Constant(r_node / std::sqrt(3.0));
  const double rho0 = SolidFractionInBox(ToParticleSet(sim.state()), box, 5e-9);
  std::printf("# node measurement sphere: %zu particles, initial density %.4f; implicit tolerance %g, %d threads\n",
              idx.size(), rho0, o.implicit_tolerance, omp_get_max_threads());
  RunUntilDensity(&sim, [&] { return SubsetDensity(sim.state(), idx, x0, rho0); }, a.D("--until", 0.9),
                  a.D("--first", 1.0), a.D("--cap", 600), scene.particles.size());
  return 0;
}

// Contacts of a measured, pre-sintered packing as seed 003's analysis lists them: its SCT cannot tell
// particles divided by a gap below 0.5 voxel from touching ones (seed 003, "Image analysis": "particles
// divided by a small gap of less than 0.5 voxel width cannot be distinguished from contacting
// particles"), so every pair with gap < capture_m is a contact; the sample was pre-sintered (10 min at
// 650 C) before the first scan, so each listed contact has a neck. The generator gives positions and
// radii only: the neck a0 of each listed pair is the one the free two-sphere law grows in that
// pre-sintering (PHYSICS.md: h^3 = 3 alpha gamma_s Delta_b t / (2 R), a^2 = 2 R h), capped at the
// smaller radius. Positions (and so the gaps and overlaps) stay as generated: a neck across a gap is
// a bonded contact (docs/dem.md "Seeding from measurement").
ContactSet PreSinteredContacts(const ParticleSet& p, const Material& m, double capture_m, double presinter_K,
                               double presinter_s) {
  std::vector<std::int64_t> order(p.size());
  for (std::int64_t k = 0; k < p.size(); ++k) order[k] = k;
  std::sort(order.begin(), order.end(), [&](std::int64_t a, std::int64_t b) { return p.position_m[a].z() < p.position_m[b].z(); });
  const double r_max = *std::max_element(p.radius_m.begin(), p.radius_m.end());
  const double delta = m.DeltaB(presinter_K);
  ContactSet c;
  for (std::size_t u = 0; u < order.size(); ++u) {
    const std::int64_t i = order[u];
    for (std::size_t v = u + 1; v < order.size(); ++v) {
      const std::int64_t j = order[v];
      if (p.position_m[j].z() - p.position_m[i].z() > 2.0 * r_max + capture_m) break;
      const double h = p.radius_m[i] + p.radius_m[j] - (p.position_m[j] - p.position_m[i]).norm();
      if (h <= -capture_m) continue;
      const double R = 2.0 * p.radius_m[i] * p.radius_m[j] / (p.radius_m[i] + p.radius_m[j]);
      const double h_pre = std::cbrt(3.0 * m.alpha * m.gamma_s * delta * presinter_s / (2.0 * R));
      c.Add(p.id[i], p.id[j], h, std::min(std::sqrt(2.0 * R * h_pre), std::min(p.radius_m[i], p.radius_m[j])));
    }
  }
  return c;
}

// The end of a run, for the error of a looser tolerance against a reference run (--save, --compare).
struct FinalState {
  std::vector<double> density;  // at the frames
  std::vector<Vec3> position;
  std::vector<Quat> orientation;
  double mean_radius = 0.0;
};
FinalState FinalStateOf(const DemState& st, const Curve& density) {
  FinalState f;
  f.density = density.value;
  f.position = st.position_m;
  f.orientation = st.world_from_particle;
  for (double r : st.radius_m) f.mean_radius += r / static_cast<double>(std::max<std::int64_t>(st.size(), 1));
  return f;
}
void SaveFinalState(const std::string& path, const FinalState& f) {
  std::FILE* out = std::fopen(path.c_str(), "w");
  if (!out) {
    std::fprintf(stderr, "dem_bench: cannot write %s\n", path.c_str());
    std::exit(2);
  }
  std::fprintf(out, "%zu %zu %.17g\n", f.density.size(), f.position.size(), f.mean_radius);
  for (double d : f.density) std::fprintf(out, "%.17g\n", d);
  for (std::size_t k = 0; k < f.position.size(); ++k) {
    const Vec3& x = f.position[k];
    const Quat& q = f.orientation[k];
    std::fprintf(out, "%.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", x.x(), x.y(), x.z(), q.w(), q.x(), q.y(), q.z());
  }
  std::fclose(out);
}
// Prints the differences from the reference run saved in `path`: densities at the frames, positions
// (in mean radii) and orientations (degrees, the angle of q_ref^-1 q) of every particle at the end.
// The reference's own rotations (angle from the start, which is the identity) give the scale.
void CompareFinalState(const std::string& path, const FinalState& f) {
  std::FILE* in = std::fopen(path.c_str(), "r");
  std::size_t nd = 0, np = 0;
  double rm = 0.0;
  if (!in || std::fscanf(in, "%zu %zu %lf", &nd, &np, &rm) != 3 || nd != f.density.size() || np != f.position.size()) {
    std::fprintf(stderr, "dem_bench: %s is no reference of this scene (frames and particles must match)\n", path.c_str());
    std::exit(2);
  }
  const auto truncated = [&] {
    std::fprintf(stderr, "dem_bench: %s is truncated (expected %zu densities and %zu particle rows)\n", path.c_str(), nd, np);
    std::exit(2);
  };
  double dmax = 0.0, dlast = 0.0;
  for (std::size_t k = 0; k < nd; ++k) {
    double d = 0.0;
    if (std::fscanf(in, "%lf", &d) != 1) truncated();
    dmax = std::max(dmax, std::abs(f.density[k] - d));
    dlast = f.density[k] - d;
  }
  double x2 = 0.0, xmax = 0.0, a2 = 0.0, amax = 0.0, ref2 = 0.0;
  for (std::size_t k = 0; k < np; ++k) {
    double v[7];
    for (double& c : v)
      if (std::fscanf(in, "%lf", &c) != 1) truncated();
    const double dx = (f.position[k] - Vec3(v[0], v[1], v[2])).norm() / rm;
    const Quat q_ref(v[3], v[4], v[5], v[6]);
    const double da = 2.0 * std::asin(std::min(1.0, (q_ref.conjugate() * f.orientation[k]).vec().norm())) * 180.0 / kPi;
    const double ar = 2.0 * std::asin(std::min(1.0, q_ref.vec().norm())) * 180.0 / kPi;
    x2 += dx * dx, a2 += da * da, ref2 += ar * ar;
    xmax = std::max(xmax, dx), amax = std::max(amax, da);
  }
  std::fclose(in);
  const double n = static_cast<double>(std::max<std::size_t>(np, 1));
  std::printf("# against %s: density at the frames max |diff| %.2e (final %+.2e); positions RMS %.2e R, max %.2e R; "
              "rotations RMS %.3f deg, max %.3f deg (the reference's rotations: RMS %.3f deg)\n",
              path.c_str(), dmax, dlast, std::sqrt(x2 / n), xmax, std::sqrt(a2 / n), amax, std::sqrt(ref2 / n));
}

int Copper(const Args& a) {
  // Seed 003: ~7,600 measured copper spheres of mean diameter 59.9 um from a 1.3 mm capillary (ESRF);
  // free sintering after pre-sintering at 650 C, heated at 10 K/min to 750, 850, 950 and twice to
  // 1050 C with 10 min dwells (the last 1 h). Here a cylinder packing of the capillary's radius at
  // 0.58 (walled containers jam near that), its height set by the particle count.
  const std::int64_t n = static_cast<std::int64_t>(a.D("--n", 7600));
  const double r = 59.9e-6 / 2.0;
  phantom::PackingOptions po;
  po.container = phantom::ContainerKind::kCylinder;
  po.cylinder_radius_m = 0.65e-3;
  po.target_density = 0.58;
  po.sizes.kind = phantom::SizeKind::kNormal;
  po.sizes.mean_radius_m = r;
  po.sizes.sigma_radius_m = 0.05 * r;
  po.seed = static_cast<std::uint64_t>(a.D("--seed", 3));  // the packing (other trajectories: step counts vary)
  po.cylinder_height_m = n * 4.0 / 3.0 * kPi * r * r * r / (po.target_density * kPi * po.cylinder_radius_m * po.cylinder_radius_m);
  const auto t0 = std::chrono::steady_clock::now();
  const ParticleSet p = phantom::GeneratePacking(po);
  const HeatingSchedule sched = HeatingSchedule::RampAndDwell(923.15, 10.0 / 60.0, {1023.15, 1123.15, 1223.15, 1323.15, 1323.15},
                                                              {600, 600, 600, 600, 3600});
  std::printf("# copper cylinder packing: %lld particles (generated in %.1f s), schedule to %.0f s\n",
              static_cast<long long>(p.size()), Since(t0), sched.EndTime());
  // The generator's walled packing is not a touching compact (gaps of a few % of r; only Z = 0.25
  // below the capture distance at 0.58): radii x kContactInflation (--inflate) connect it as a real
  // settled powder is. Its contacts are then seeded as seed 003's measurement would list them
  // (PreSinteredContacts): 2.1 um voxels (ESRF sample), gaps below 0.5 voxel, necks of 10 min at 650 C
  // (--presinter-s 0: overlaps only, necks a0 = sqrt(2 R h0), the earlier setup).
  Scene scene = SceneFrom(p, MaterialPreset("copper"), sched, a.D("--inflate", kContactInflation));
  if (a.D("--presinter-s", 600) > 0.0) {
    const double capture = a.D("--capture-voxels", 0.5) * a.D("--voxel", 2.1e-6);
    scene.contacts = PreSinteredContacts(scene.particles, scene.materials[0], capture, 923.15, a.D("--presinter-s", 600));
    double a_sum = 0.0;
    for (double nr : scene.contacts.neck_radius_m) a_sum += nr;
    std::printf("# seeded: %lld contacts with gap < %.3g m (Z = %.2f), pre-sintered necks a0/r = %.3f (mean)\n",
                static_cast<long long>(scene.contacts.size()), capture, 2.0 * scene.contacts.size() / static_cast<double>(p.size()),
                a_sum / static_cast<double>(std::max<std::int64_t>(scene.contacts.size(), 1)) / r);
  }
  SimulationOptions o;
  o.end_time_s = a.D("--end", sched.EndTime());  // --end S: the schedule's first S seconds
  o.implicit_tolerance = a.D("--tol", 1e-2);
  SolverOptions(a, &o);
  o.num_frames = 11;
  o.record_frames = false;
  o.max_wall_time_s = a.D("--cap", 600);
  const double c0 = CpuSeconds();
  Simulator sim(scene, o);
  const SimulationResult res = sim.Run();
  std::printf("| t (s) | T (K) | density |\n|---|---|---|\n");
  for (std::size_t k = 0; k < res.relative_density.size(); ++k)
    std::printf("| %.0f | %.0f | %.4f |\n", res.relative_density.time_s[k], res.temperature.value[k],
                res.relative_density.value[k]);
  std::printf("# %s; %.1f s CPU, %lld CG iterations, %lld linear solves, %lld rejected trial steps\n",
              res.summary.BriefReport().c_str(), CpuSeconds() - c0, static_cast<long long>(res.summary.cg_iterations),
              static_cast<long long>(res.summary.linear_solves), static_cast<long long>(res.summary.step_rejections));
  std::printf("# steps by limit: %s; %lld contacts formed\n", res.summary.StepLimitReport().c_str(),
              static_cast<long long>(res.summary.contacts_formed));
  std::printf("# linear solver: |%s\n| %s\n", kSolverHeader, SolverCells(sim.solver_stats()).c_str());
  const FinalState fs = FinalStateOf(sim.state(), res.relative_density);
  if (!a.Get("--save", "").empty()) SaveFinalState(a.Get("--save", ""), fs);
  if (!a.Get("--compare", "").empty()) CompareFinalState(a.Get("--compare", ""), fs);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "tradeoff";
  Args a;
  for (int k = 2; k + 1 < argc; k += 2) a.kv[argv[k]] = argv[k + 1];
  omp_set_num_threads(static_cast<int>(a.D("--threads", 2)));
  if (mode == "tradeoff") return Tradeoff(a);
  if (mode == "scaling") return Scaling(a);
  if (mode == "opal") return Opal(a);
  if (mode == "copper") return Copper(a);
  std::fprintf(stderr, "usage: dem_bench tradeoff|scaling|opal|copper [--key value ...] (see the header)\n");
  return 2;
}
