// Phantom benchmarks; each prints its figures.
//   bench_phantom render [N_VOX=512] [THREADS=2]   packing of ~2,000 spheres, 512^3 scan render:
//                                                  stored uint16 scan in slabs (time, peak memory)
//                                                  and the float solid fraction
//   bench_phantom packing [DENSITY=0.62]           periodic monodisperse packing of ~2,000 spheres
//   bench_phantom opal K [SEED=1] [BOUNDARY=wholly_in_cube]
//                                                  inverse opal of seed 002 (Table I counts);
//                                                  K = 0: analytic counts for k = 10..40 only
//   bench_phantom walled box|cylinder [DIAMETERS=16] [DENSITY=0.58] [SEED=1]
//                                                  walled monodisperse packing: whole and interior
//                                                  density (core > 2 diameters from the walls)
#include <chrono>
#include <cmath>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include "core/measure.h"
#include "core/units.h"
#include "phantom/inverse_opal.h"
#include "phantom/packing.h"
#include "phantom/render.h"
#include "phantom/series.h"

using namespace tomosinter;
using namespace tomosinter::phantom;

namespace {

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Peak resident set size of this process, bytes (Linux VmHWM).
double PeakRssBytes() {
  std::ifstream f("/proc/self/status");
  std::string key;
  while (f >> key) {
    if (key == "VmHWM:") {
      double kb = 0;
      f >> kb;
      return kb * 1024.0;
    }
  }
  return 0.0;
}

int Render(int n, int threads) {
  const double voxel = 2e-6, radius = 21 * voxel;
  PackingOptions po;
  po.container = ContainerKind::kPeriodicBox;
  po.box_size_m = Vec3::Constant(n * voxel);
  po.sizes.mean_radius_m = radius;
  po.target_density = 0.60;
  po.num_threads = threads;
  auto t0 = std::chrono::steady_clock::now();
  PackingSummary ps;
  const ParticleSet p = GeneratePacking(po, &ps);
  std::printf("packing: %s, %.1f s\n", ps.BriefReport().c_str(), Seconds(t0));
  // Necks (Coble from a 1 % shrink-like overlap is not present here: use touching pairs) and markers.
  ContactSet c = FindGeometricContacts(p, 0.02 * radius);
  for (std::int64_t k = 0; k < c.size(); ++k) c.neck_radius_m[k] = 0.15 * radius;
  MarkerSet m;
  for (std::int64_t i = 0; i < p.size(); ++i) {
    m.Add(p.id[i], Vec3(1, 0.3 * (i % 3), -0.2).normalized(), 2.5 * voxel, 4 * voxel);
    m.Add(p.id[i], Vec3(-0.5, 1, 0.1 * (i % 5)).normalized(), 4 * voxel, 6 * voxel,
          MarkerShape::kCylinder);
  }
  RenderOptions ro;
  ro.shape = Shape3{n, n, n};
  ro.voxel_size_m = voxel;
  ro.origin_m = Vec3::Constant(0.5 * voxel);
  ro.num_threads = threads;
  // 1) The stored scan (uint16, blur, rings, Gaussian noise) slab by slab: peak memory first, before
  //    any whole float volume exists in this process.
  RenderOptions ri = ro;
  ri.apply_imaging = true;
  ri.imaging.psf_sigma_vox = 1.0;
  ri.imaging.noise = NoiseKind::kGaussian;
  ri.imaging.ring_amplitude = 0.02;
  const OutputOptions oo;  // uint16
  const double rss0 = PeakRssBytes();
  t0 = std::chrono::steady_clock::now();
  std::clock_t c0 = std::clock();
  const AnyVolume stored = RenderScanOutput(p, c, m, ri, oo);
  const double t_out = Seconds(t0), cpu_out = double(std::clock() - c0) / CLOCKS_PER_SEC;
  const double rss1 = PeakRssBytes();
  const double out_bytes = 2.0 * double(n) * n * n;
  std::printf("stored scan %dx%dx%d uint16 (render + blur 1 vox + rings + Gaussian noise + "
              "conversion, 64-plane slabs), %lld spheres, %lld necks, %lld markers, %d threads: "
              "%.2f s wall, %.2f s CPU, %.3g voxels/s\n",
              n, n, n, static_cast<long long>(p.size()), static_cast<long long>(c.size()),
              static_cast<long long>(m.size()), threads, t_out, cpu_out, double(n) * n * n / t_out);
  std::printf("memory: peak RSS %.1f MiB before, %.1f MiB after; output %.1f MiB; peak/output "
              "%.2f (whole process), (peak - before)/output %.2f\n",
              rss0 / 1048576.0, rss1 / 1048576.0, out_bytes / 1048576.0, rss1 / out_bytes,
              (rss1 - rss0) / out_bytes);
  // 2) The solid fraction alone as a float volume (RenderScan): the rendering speed.
  t0 = std::chrono::steady_clock::now();
  c0 = std::clock();
  const VolumeF32 v = RenderScan(p, c, m, ro);
  const double t_render = Seconds(t0);
  const double cpu_render = double(std::clock() - c0) / CLOCKS_PER_SEC;
  std::printf("render (solid fraction, float) %dx%dx%d, %d threads: %.2f s, %.3g voxels/s; CPU "
              "time %.2f s (wall on %d idle cores would be ~%.1f s)\n",
              n, n, n, threads, t_render, v.size() / t_render, cpu_render, threads,
              cpu_render / threads);
  double solid = 0;
  for (float x : v.span()) solid += x;
  std::printf("solid fraction of the volume %.5f\n", solid / v.size());
  return 0;
}

int Packing(double density) {
  PackingOptions po;
  po.container = ContainerKind::kPeriodicBox;
  po.sizes.mean_radius_m = 10e-6;
  po.target_density = density;
  po.box_size_m = Vec3::Constant(std::cbrt(2000 * 4.0 / 3.0 * kPi * 1e-15 / density));
  const auto t0 = std::chrono::steady_clock::now();
  PackingSummary ps;
  try {
    GeneratePacking(po, &ps);
  } catch (const std::exception& e) {
    std::printf("%s\n", e.what());
  }
  std::printf("%s, %.1f s\n", ps.BriefReport().c_str(), Seconds(t0));
  return 0;
}

int Walled(const std::string& kind, double diameters, double density, std::uint64_t seed) {
  PackingOptions po;
  po.container = ParseContainerKind(kind);
  po.sizes.mean_radius_m = 10e-6;
  po.box_size_m = Vec3::Constant(diameters * 20e-6);
  po.cylinder_radius_m = 0.5 * diameters * 20e-6;
  po.cylinder_height_m = diameters * 20e-6;
  po.target_density = density;
  po.seed = seed;
  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();
  PackingSummary ps;
  try {
    GeneratePacking(po, &ps);
  } catch (const std::exception& e) {
    std::printf("%s\n", e.what());
  }
  std::printf("%s %g diameters: %s, %.1f s wall, %.1f s CPU\n", kind.c_str(), diameters,
              ps.BriefReport().c_str(), Seconds(t0), double(std::clock() - c0) / CLOCKS_PER_SEC);
  return 0;
}

int Opal(double k, std::uint64_t seed, const std::string& boundary) {
  InverseOpalOptions o;
  o.size_ratio_k = k;
  o.shrink_xi = InverseOpalOptions::PaperShrinkFactor(k);
  o.seed = seed;
  o.boundary = ParseOpalSampleBoundary(boundary);
  const double table = k == 10 ? 686 : k == 20 ? 4883 : k == 30 ? 16184 : k == 40 ? 41521 : 0;
  if (k == 0) {  // analytic expectations only, both sample boundaries, seed 002's four k
    for (double kk : {10.0, 20.0, 30.0, 40.0}) {
      o.size_ratio_k = kk;
      o.shrink_xi = InverseOpalOptions::PaperShrinkFactor(kk);
      const double t = kk == 10 ? 686 : kk == 20 ? 4883 : kk == 30 ? 16184 : 41521;
      const double n_fill = std::floor(0.62 * std::pow(std::sqrt(2.0) * kk, 3) / (kPi / 6.0));
      std::printf("k = %g, xi = %g, %.0f filled:", kk, o.shrink_xi, n_fill);
      for (OpalSampleBoundary b : {OpalSampleBoundary::kWhollyInCube, OpalSampleBoundary::kCentreInCube}) {
        o.boundary = b;
        const double e = ExpectedInverseOpalCount(o, n_fill);
        std::printf("  %s %.0f (%+.1f %% of Table I %g)", OpalSampleBoundaryName(b).c_str(), e,
                    100.0 * (e / t - 1.0), t);
      }
      std::printf("\n");
    }
    return 0;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();
  const InverseOpal opal = GenerateInverseOpal(o);
  const double expected = ExpectedInverseOpalCount(o, double(opal.num_filled));
  std::printf("inverse opal k = %g, xi = %g, %s: %lld filled, %lld kept; analytic expectation %.0f "
              "(kept/expected %.4f); seed 002 Table I: %g (kept/table %.3f); %.1f s wall, %.1f s CPU; %s\n",
              k, o.shrink_xi, boundary.c_str(), static_cast<long long>(opal.num_filled),
              static_cast<long long>(opal.filler.size()), expected, opal.filler.size() / expected,
              table, table > 0 ? opal.filler.size() / table : 0.0, Seconds(t0),
              double(std::clock() - c0) / CLOCKS_PER_SEC, opal.fill_summary.BriefReport().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string what = argc > 1 ? argv[1] : "render";
  try {
    if (what == "render") return Render(argc > 2 ? std::atoi(argv[2]) : 512, argc > 3 ? std::atoi(argv[3]) : 2);
    if (what == "packing") return Packing(argc > 2 ? std::atof(argv[2]) : 0.62);
    if (what == "walled")
      return Walled(argc > 2 ? argv[2] : "box", argc > 3 ? std::atof(argv[3]) : 16,
                    argc > 4 ? std::atof(argv[4]) : 0.58, argc > 5 ? std::atoll(argv[5]) : 1);
    if (what == "opal")
      return Opal(argc > 2 ? std::atof(argv[2]) : 10, argc > 3 ? std::atoll(argv[3]) : 1,
                  argc > 4 ? argv[4] : "wholly_in_cube");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_phantom: %s\n", e.what());
    return 1;
  }
  std::fprintf(stderr, "usage: bench_phantom render [N] [THREADS] | packing [DENSITY] | opal K|0 [SEED] [wholly_in_cube|centre_in_cube] | walled box|cylinder [DIAMETERS] [DENSITY] [SEED]\n");
  return 2;
}
