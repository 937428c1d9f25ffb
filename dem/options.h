// SimulationOptions: every option of the sintering DEM, with defaults and one-line comments. Field
// names are the scene-file / --set keys (section [simulate]). Check() throws OptionError naming the
// value and the violated constraint. Physics choices behind the options: docs/dem.md.
#pragma once

#include <string>
#include <vector>

namespace tomosinter::dem {

struct SimulationOptions {
  // --- run ---
  std::string integrator = "implicit";  // "implicit" (quasi-static, backward Euler) | "explicit"
  double end_time_s = 3600.0;           // physical end time of the run, s
  double temperature_K = 1273.0;        // isothermal temperature, K (used when no schedule is given)
  long long max_steps = 50000000;       // hard limit on the number of steps
  double until_density = 0.0;           // stop when the relative density reaches this (0 = off), < 1
  double max_wall_time_s = 0.0;         // stop after this wall time (0 = no limit), s
  int threads = 0;                      // OpenMP threads (0 = OpenMP default)

  // --- implicit integrator ---
  double implicit_tolerance = 2e-3;     // step: normal turn, arm change, tangential-force error <= tol (docs/dem.md)
  // "travel": viscous coefficients averaged over the step's change of a^2 (Newton per step; a free pair
  // exact at any step); "lagged": start-of-step coefficients, force change <= 4 tol (periodic boxes
  // always use "lagged", docs/dem.md "Integrators").
  std::string implicit_necks = "travel";
  double implicit_regulariser = 1e-6;   // pseudo-inertia M'/dtheta as a fraction of mean diag(K)/M
  double cg_tolerance = 1e-10;          // CG relative residual ||r||/||b||
  int cg_max_iterations = 5000;         // CG iteration limit per step (NumericalError beyond)

  // --- explicit integrator (velocity Verlet with mass scaling) ---
  double explicit_tolerance = 2e-3;     // accuracy step: largest relative change of a per step
  double explicit_dt_s = 0.0;           // fixed time step, s (0 = automatic from explicit_tolerance)
  double explicit_mass_scaling = 0.0;   // fixed mass-scaling factor >= 1 (0 = automatic per step)
  double explicit_stability_safety = 0.5;  // dt * lambda_max(M^-1 C) <= 2 * safety (Gershgorin bound)
  std::string explicit_on_unstable = "refuse";  // fixed dt/mass above the bound: "refuse" | "adapt"

  // --- contact laws (registered names or "role=name,..." compositions, dem/contact_law.h) ---
  std::string law_metal_metal = "sintering";              // both particles sinter
  std::string law_metal_inclusion = "sintering_on_plane";  // seed 000: particle on a plane
  std::string law_inclusion_inclusion = "hertz";           // seed 000: elastic Hertz
  std::string law_wall = "hertz";                          // particle against the cylinder wall
  double hertz_damping_ratio = 1.0;     // explicit only: normal damping of elastic contacts / critical
  double max_initial_overlap_frac = 0.5;  // refuse initial overlaps h > this * min(R_i, R_j)

  // --- boundaries ---
  std::string boundary = "free";        // "free" | "cylinder" (rigid capillary wall, axis z) | "periodic"
  double box_x_m = 0.0;                 // periodic: cell edge Lx (cell [0, L)^3; implicit only), m
  double box_y_m = 0.0;                 // periodic: cell edge Ly, m
  double box_z_m = 0.0;                 // periodic: cell edge Lz, m
  double cylinder_radius_m = 0.0;       // inner radius of the capillary, m
  double cylinder_centre_x_m = 0.0;     // axis position x, m
  double cylinder_centre_y_m = 0.0;     // axis position y, m
  double wall_youngs_modulus = 70e9;    // capillary wall E (silica glass), Pa
  double wall_poisson_ratio = 0.17;     // capillary wall nu

  // --- coarsening (seed 000) ---
  bool coarsening = false;              // exchange the indentation-volume increment per contact
  double coarsening_min_radius_frac = 0.2;  // remove particles below this fraction of the initial mean R

  // --- neighbour search ---
  double neighbour_skin_frac = 0.3;     // Verlet skin as a fraction of the mean radius

  // --- output ---
  int num_frames = 11;                  // frames returned, including t = 0 and t = end (>= 2)
  std::string frame_spacing = "linear"; // "linear" | "log"
  double first_frame_s = 0.0;           // log spacing: first frame after 0 (0 = end_time_s * 1e-3)
  std::string density_method = "affine";  // "affine" (volumetric strain of centres) | "box"
  double density_box_fraction = 0.5;    // "box": edge of the central measurement box / bounding box
  double density_sampling_frac = 0.1;   // "box": sampling spacing as a fraction of the mean radius
  bool record_frames = true;            // keep frames (off for calibration sweeps: curves only)

  void Check() const;
  // Sets an option by its key (the field name); OptionError on unknown keys (nearest key suggested).
  void Set(const std::string& key, const std::string& value);
  static const std::vector<std::string>& Keys();
  // A stable text form of all fields (stored in checkpoints to detect mismatched resumes).
  std::string Digest() const;
};

}  // namespace tomosinter::dem
