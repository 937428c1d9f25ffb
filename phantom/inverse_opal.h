// Inverse-opal (3DOM) scene of seed 002 (Besler et al., MUSEN): an FCC array of template spheres of
// diameter D_T (touching: lattice constant sqrt(2) D_T), a cube whose vertices are template
// centres filled with filler spheres of diameter d_P = D_T / k at a random packing of density 0.62
// (periodic box of the lattice period: RSA + force-biased algorithm, phantom/packing.h; seed 002
// asks for a fill "homogeneous ... with no gradients in packing density", which hard walls would
// break with their looser layers), then every filler sphere i
// deleted that overlaps a template sphere j by seed 002 Eq. (9):
//   |r_i - r_T,j| < (R_i + R_T,j) (1 - xi),
// with the shrink factor xi that keeps the struts of small k stable (seed 002: xi = 7.5 % for k = 10,
// 2 % for k = 20, 0 otherwise). Seed 002 Table I: k = 10, 20, 30, 40 give 686, 4883, 16184, 41521
// particles for one unit cell.
//
// Reading of seed 002 kept here: k = D_T / d_P (Table I: D_T = 1000..4000 nm, d_P = 100 nm), the fill
// is 0.62 of the whole cube before the deletion (step (i): "the number of particles is calculated
// from the porosity required and the volume of the simulation box"), and Eq. (9) deletes a filler
// whose centre lies closer than (R_i + R_T,j)(1 - xi) to any template centre (the extracted text
// drops the operators; "+" is the reading for which "overlapping" holds, the "-" reading keeps
// fillers that overlap a template and gives 1.6-2.8x Table I).
//
// The sample is the cube with free faces (seed 002: "free boundary conditions"; MUSEN's package
// generator keeps only spheres lying wholly inside the generation volume), so by default only the
// fillers wholly inside the cube are kept (OpalSampleBoundary::kWhollyInCube); kCentreInCube keeps
// every filler of the periodic fill, some of which cross the faces. With N_fill = 0.62 * 2 sqrt(2)
// D_T^3 / (pi/6 d_P^3) = 3.349 k^3 uniformly distributed centres the expected count is N_fill times
// the kept volume fraction (ExpectedInverseOpalCount); generated scenes (seed 1) agree with it to
// 1.4 % or better (bench_phantom opal K; 629 / 4869 / 16125 / 42225 kept). Expected counts against
// Table I (686 / 4883 / 16184 / 41521):
//   k:                      10            20             30              40
//   kWhollyInCube:   620 (-9.6 %)  4851 (-0.7 %)  16164 (-0.1 %)  42312 (+1.9 %)
//   kCentreInCube:   744 (+8.4 %)  5330 (+9.2 %)  17230 (+6.5 %)  44331 (+6.8 %)
// kWhollyInCube meets the 5 % target for k = 20, 30, 40, not for k = 10 (Table I there needs
// (R_i + R_T)(1 - xi) with xi ~ 8.5 % instead of 7.5 %). Readings that do worse (docs/performance.md,
// "Inverse opal"): xi shrinking R_T alone (R_i + R_T (1 - xi)); a wall-bounded fill (not packable
// without overlaps at 0.62 of a cube 14 diameters wide; with a bulk density of ~0.62 it keeps
// 5.5-6.3 % more than Table I because of the dense contact layer at the walls); a smaller sample
// cell (the FCC cube has 1 complete + 12 quarter octahedral voids, not the "eight quarter" of the
// text).
#pragma once

#include <cstdint>
#include <string>

#include "core/particles.h"
#include "phantom/packing.h"

namespace tomosinter::phantom {

// Which fillers of the fill form the sample after Eq. (9).
enum class OpalSampleBoundary : std::int32_t {
  kWhollyInCube = 0,  // only fillers lying wholly inside the cube (free faces; the default)
  kCentreInCube = 1,  // every filler of the periodic fill (centres in the cube; may cross faces)
};
OpalSampleBoundary ParseOpalSampleBoundary(const std::string& name);  // wholly_in_cube|centre_in_cube
std::string OpalSampleBoundaryName(OpalSampleBoundary b);

struct InverseOpalOptions {
  double template_diameter_m = 1e-6;  // "template_diameter_m": D_T, m, > 0
  double size_ratio_k = 10.0;         // "size_ratio_k": k = D_T / d_P, >= 2
  double fill_density = 0.62;         // "fill_density": relative density of the random fill
  double shrink_xi = 0.075;           // "shrink_xi": xi of Eq. (9), 0 <= xi < 1
  std::int32_t cells_per_axis = 1;    // "cells_per_axis": FCC unit cells along each axis, >= 1
  // "boundary": wholly_in_cube | centre_in_cube (which fillers form the sample)
  OpalSampleBoundary boundary = OpalSampleBoundary::kWhollyInCube;
  double fba_tau = 1000.0;            // "fba_tau": FBA damping of the fill (PackingOptions)
  std::int64_t max_iterations = 200000;  // "max_iterations": FBA iteration limit of the fill
  std::uint64_t seed = 1;             // "seed"
  std::int32_t num_threads = 0;       // "num_threads": 0 = OpenMP default
  void Check() const;
  // Seed 002's xi for its k values (7.5 % for k <= 10, 2 % for k <= 20, else 0).
  static double PaperShrinkFactor(double k);
};

struct InverseOpal {
  ParticleSet filler;        // the remaining filler particles (ids kept from the fill)
  ParticleSet templates;     // the template spheres (centres in and on the cube, radius D_T / 2)
  double cube_edge_m = 0.0;  // cells_per_axis * sqrt(2) * D_T; cube spans [0, edge]^3
  std::int64_t num_filled = 0;  // filler spheres before the deletion
  PackingSummary fill_summary;
};

// Expected number of kept fillers for uniformly distributed centres: n_fill times the volume
// fraction of the cube outside the union of the exclusion spheres of radius (R_i + R_T)(1 - xi)
// (and, for kWhollyInCube, more than R_i from every face). The volume is integrated exactly along
// z (union of chords) and by the midpoint rule over (x, y) (relative error < 1e-4).
double ExpectedInverseOpalCount(const InverseOpalOptions& options, double num_filled);

// Builds the scene; throws OptionError for bad options and NumericalError if the fill fails.
InverseOpal GenerateInverseOpal(const InverseOpalOptions& options,
                                const ProgressCallback& progress = {});

}  // namespace tomosinter::phantom
