#include "phantom/inverse_opal.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter::phantom {

void InverseOpalOptions::Check() const {
  CheckOption(template_diameter_m > 0.0 && std::isfinite(template_diameter_m),
              "InverseOpalOptions::template_diameter_m", template_diameter_m, "finite and > 0");
  CheckOption(size_ratio_k >= 2.0, "InverseOpalOptions::size_ratio_k", size_ratio_k, ">= 2");
  CheckOption(fill_density > 0.0 && fill_density <= 0.64, "InverseOpalOptions::fill_density",
              fill_density, "0 < density <= 0.64 (random close packing, monodisperse)");
  CheckOption(shrink_xi >= 0.0 && shrink_xi < 1.0, "InverseOpalOptions::shrink_xi", shrink_xi,
              "0 <= xi < 1");
  CheckOption(cells_per_axis >= 1 && cells_per_axis <= 16, "InverseOpalOptions::cells_per_axis",
              cells_per_axis, "1..16");
  CheckOption(boundary == OpalSampleBoundary::kWhollyInCube ||
                  boundary == OpalSampleBoundary::kCentreInCube,
              "InverseOpalOptions::boundary", static_cast<int>(boundary),
              "0 (wholly_in_cube) or 1 (centre_in_cube)");
}

double InverseOpalOptions::PaperShrinkFactor(double k) {
  if (k <= 10.0 + 1e-9) return 0.075;
  if (k <= 20.0 + 1e-9) return 0.02;
  return 0.0;
}

OpalSampleBoundary ParseOpalSampleBoundary(const std::string& name) {
  if (name == "wholly_in_cube") return OpalSampleBoundary::kWhollyInCube;
  if (name == "centre_in_cube") return OpalSampleBoundary::kCentreInCube;
  throw OptionError("InverseOpalOptions::boundary = " + name +
                    ". Violated constraint: one of wholly_in_cube, centre_in_cube");
}

std::string OpalSampleBoundaryName(OpalSampleBoundary b) {
  return b == OpalSampleBoundary::kCentreInCube ? "centre_in_cube" : "wholly_in_cube";
}

namespace {

// FCC lattice points (lattice constant a) of the cells lo..hi-1 and the faces closing them, those
// with every coordinate in [min, max] (within round-off).
std::vector<Vec3> FccPoints(double a, int lo, int hi, double min, double max) {
  std::vector<Vec3> points;
  const double basis[4][3] = {{0, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
  const double tol = 1e-12 * a;
  for (int z = lo; z <= hi; ++z)
    for (int y = lo; y <= hi; ++y)
      for (int x = lo; x <= hi; ++x)
        for (const auto& b : basis) {
          const Vec3 c = a * Vec3(x + b[0], y + b[1], z + b[2]);
          if ((c.array() >= min - tol).all() && (c.array() <= max + tol).all()) points.push_back(c);
        }
  return points;
}

// Distance below which a filler centre is kept out of the cube faces (0: centres anywhere in it).
double FaceMargin(const InverseOpalOptions& o) {
  return o.boundary == OpalSampleBoundary::kWhollyInCube ? 0.5 * o.template_diameter_m / o.size_ratio_k
                                                         : 0.0;
}

}  // namespace

double ExpectedInverseOpalCount(const InverseOpalOptions& o, double num_filled) {
  o.Check();
  const double dt = o.template_diameter_m, a = std::sqrt(2.0) * dt, m = FaceMargin(o);
  const double rex = (0.5 * dt + 0.5 * dt / o.size_ratio_k) * (1.0 - o.shrink_xi);
  const int nc = o.cells_per_axis;
  // The kept set is periodic with the cell, so its volume in [m, nc a - m]^3 is the integral over
  // one cell [0, a)^3 of w(x) w(y) w(z): w counts the images of a coordinate in [m, nc a - m], i.e. nc
  // on [m, a - m] and nc - 1 on the two margin strips.
  const double seg_lo[3] = {0.0, m, a - m}, seg_hi[3] = {m, a - m, a};
  const double seg_w[3] = {nc - 1.0, double(nc), nc - 1.0};
  // Template centres whose exclusion sphere may reach the cell (the cell's lattice points and the
  // neighbouring cells').
  const std::vector<Vec3> centres = FccPoints(a, -1, 2, -rex, a + rex);
  // The cell is symmetric under x -> a - x and y -> a - y (lattice and weights), so the quarter
  // [0, a/2]^2 covers it: midpoint nodes on [0, m] and [m, a/2] separately (w is constant on each),
  // and along each z line the excluded chords united exactly.
  constexpr int kNodes = 320;
  std::vector<std::pair<double, double>> nodes;  // (x, quadrature weight times w(x))
  const double piece[3] = {0.0, m, 0.5 * a};
  for (int p = 0; p < 2; ++p) {
    const double len = piece[p + 1] - piece[p];
    if (len <= 0.0) continue;
    const int n = std::max(2, int(std::ceil(kNodes * len / (0.5 * a))));
    for (int i = 0; i < n; ++i) nodes.emplace_back(piece[p] + (i + 0.5) * len / n, len / n * seg_w[p]);
  }
  std::vector<std::pair<double, double>> chords;
  double volume = 0.0;
  for (const auto& [y, wy] : nodes) {
    for (const auto& [x, wx] : nodes) {
      chords.clear();
      for (const Vec3& c : centres) {
        const double d2 = (x - c.x()) * (x - c.x()) + (y - c.y()) * (y - c.y());
        if (d2 >= rex * rex) continue;
        const double half = std::sqrt(rex * rex - d2);
        chords.emplace_back(c.z() - half, c.z() + half);
      }
      std::sort(chords.begin(), chords.end());
      double line = 0.0;  // weighted free length along z
      for (int s = 0; s < 3; ++s) {
        double excluded = 0.0, reach = seg_lo[s];  // union of the chords clipped to the segment
        for (const auto& [lo, hi] : chords) {
          const double l = std::max(lo, reach), u = std::min(hi, seg_hi[s]);
          if (u > l) {
            excluded += u - l;
            reach = u;
          }
        }
        line += seg_w[s] * (seg_hi[s] - seg_lo[s] - excluded);
      }
      volume += wx * wy * line;
    }
  }
  volume *= 4.0;
  const double edge = nc * a;
  return num_filled * volume / (edge * edge * edge);
}

InverseOpal GenerateInverseOpal(const InverseOpalOptions& o, const ProgressCallback& progress) {
  o.Check();
  const double dt = o.template_diameter_m, rt = 0.5 * dt;
  const double a = std::sqrt(2.0) * dt;  // FCC lattice constant of touching spheres
  InverseOpal out;
  out.cube_edge_m = o.cells_per_axis * a;

  // Template centres in [0, edge]^3: the FCC lattice points (corners + face centres).
  const int nc = o.cells_per_axis;
  ParticleId tid = 1;
  for (const Vec3& c : FccPoints(a, 0, nc, 0.0, out.cube_edge_m)) out.templates.Add(tid++, c, rt);

  PackingOptions fill;
  // Periodic fill: the FCC template lattice has the cube as its period, and hard walls would leave
  // looser layers at the faces of a cube only 14-56 filler diameters wide (packing.h).
  fill.container = ContainerKind::kPeriodicBox;
  fill.box_size_m = Vec3::Constant(out.cube_edge_m);
  fill.target_density = o.fill_density;
  fill.sizes.kind = SizeKind::kMonodisperse;
  fill.sizes.mean_radius_m = 0.5 * dt / o.size_ratio_k;
  fill.fba_tau = o.fba_tau;
  fill.max_iterations = o.max_iterations;
  fill.seed = o.seed;
  fill.num_threads = o.num_threads;
  const ParticleSet filled = GeneratePacking(fill, &out.fill_summary, progress);
  out.num_filled = filled.size();

  // Eq. (9): delete filler i if |r_i - r_T,j| < (R_i + R_T,j)(1 - xi) for any template j; with
  // kWhollyInCube also every filler that crosses a face of the cube (the sample's free faces).
  std::vector<bool> keep(filled.size(), true);
  for (std::int64_t i = 0; i < filled.size(); ++i) {
    const Vec3& xi = filled.position_m[i];
    if (o.boundary == OpalSampleBoundary::kWhollyInCube) {
      const double r = filled.radius_m[i];
      keep[i] = (xi.array() >= r).all() && (xi.array() <= out.cube_edge_m - r).all();
    }
    for (std::int64_t j = 0; j < out.templates.size() && keep[i]; ++j) {
      const double lim = (filled.radius_m[i] + rt) * (1.0 - o.shrink_xi);
      if ((xi - out.templates.position_m[j]).squaredNorm() < lim * lim) keep[i] = false;
    }
  }
  out.filler = filled;
  out.filler.Filter(keep);
  return out;
}

}  // namespace tomosinter::phantom
