// dem_bench: prints (1) final relative-density error against wall time for both integrators at
// several tolerances on a reference scene (reference = implicit run at tolerance 1e-4), and (2) cost
// (particle-steps/s, wall time) against N for jittered cubic packings. Plain main; figures to stdout.
//   dem_bench [--sizes 100,1000,10000] [--scene-n 3] [--end 0.3]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

#include "core/material.h"
#include "dem/simulator.h"
#include "tests/dem/test_util.h"

using namespace tomosinter;
using namespace tomosinter::dem;

namespace {
double Run(const Scene& s, SimulationOptions o, double* wall, double* psps, long* steps) {
  const auto t0 = std::chrono::steady_clock::now();
  o.max_wall_time_s = 30.0;  // a row that does not finish reports NaN error
  Simulator sim(s, o);
  sim.AdvanceTo(o.end_time_s);
  const bool finished = sim.state().time_s >= o.end_time_s;
  *wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  *steps = static_cast<long>(sim.state().step);
  *psps = *wall > 0 ? static_cast<double>(*steps) * s.particles.size() / *wall : 0.0;
  return finished ? sim.RelativeDensity() : NAN;
}
}  // namespace

int main(int argc, char** argv) {
  std::vector<int> sizes{100, 1000, 10000};
  int scene_n = 4;
  double end_s = 0.3;
  for (int k = 1; k + 1 < argc; k += 2) {
    if (!std::strcmp(argv[k], "--sizes")) {
      sizes.clear();
      std::stringstream ss(argv[k + 1]);
      std::string item;
      while (std::getline(ss, item, ',')) sizes.push_back(std::atoi(item.c_str()));
    } else if (!std::strcmp(argv[k], "--scene-n")) {
      scene_n = std::atoi(argv[k + 1]);
    } else if (!std::strcmp(argv[k], "--end")) {
      end_s = std::atof(argv[k + 1]);
    }
  }
  const Material cu = MaterialPreset("copper");
  const Scene scene = testing::CubicBlock(scene_n, scene_n, scene_n, 5e-6, 0.06, 0.1, 0.03, 21, cu);
  SimulationOptions o;
  o.temperature_K = 1273;
  o.end_time_s = end_s;
  o.num_frames = 2;
  double wall, psps;
  long steps;
  SimulationOptions ref = o;
  ref.implicit_tolerance = 1e-4;
  const double rho_ref = Run(scene, ref, &wall, &psps, &steps);
  std::printf("# scene: %dx%dx%d jittered cubic copper, R = 5 um, 1273 K, %g s; reference density %.8f "
              "(implicit, tol 1e-4, %ld steps, %.2f s)\n", scene_n, scene_n, scene_n, end_s, rho_ref, steps, wall);
  std::printf("| integrator | tolerance | steps | wall (s) | final-density error | particle-steps/s |\n");
  std::printf("|---|---|---|---|---|---|\n");
  for (const char* integ : {"implicit", "explicit"})
    for (double tol : {1e-2, 2e-3, 5e-4}) {
      SimulationOptions q = o;
      q.integrator = integ;
      q.implicit_tolerance = q.explicit_tolerance = tol;
      const double rho = Run(scene, q, &wall, &psps, &steps);
      std::printf("| %s | %g | %ld | %.3f | %.2e | %.3g |\n", integ, tol, steps, wall, std::abs(rho - rho_ref) / rho_ref, psps);
      std::fflush(stdout);
    }
  std::printf("\n| N | integrator | steps | wall (s) | particle-steps/s |\n|---|---|---|---|---|\n");
  for (int n : sizes) {
    const int side = static_cast<int>(std::round(std::cbrt(static_cast<double>(n))));
    const Scene s = testing::CubicBlock(side, side, side, 5e-6, 0.06, 0.1, 0.03, 5, cu);
    SimulationOptions q = o;
    q.end_time_s = 0.02;
    for (const char* integ : {"implicit", "explicit"}) {
      q.integrator = integ;
      Run(s, q, &wall, &psps, &steps);
      std::printf("| %ld | %s | %ld | %.3f | %.3g |\n", static_cast<long>(s.particles.size()), integ, steps, wall, psps);
      std::fflush(stdout);
    }
  }
  return 0;
}
