// The sintering DEM: a scene (particles, measured contacts, materials, heating schedule) in, frames
// and curves out (docs/dem.md). Typed library API under the CLI's `tomosinter simulate`.
//
//   dem::Scene scene{particles, contacts, {MaterialPreset("copper")}, HeatingSchedule::Isothermal(1273)};
//   dem::SimulationOptions options;  options.end_time_s = 3600;
//   dem::SimulationResult result = dem::Simulate(scene, options, progress);
//
// Units: SI; positions in metres (world frame), times in seconds. The input particles' materials index
// scene.materials; kParticleInclusion or a non-sintering material marks an inclusion; kParticleFixed
// holds a particle. Contacts: i, j are particle ids, neck_radius_m > 0 seeds a0 (measured neck); the
// overlap column is ignored (recomputed from positions).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/contacts.h"
#include "core/curve.h"
#include "core/heating.h"
#include "core/log.h"
#include "core/material.h"
#include "core/particles.h"
#include "dem/linear_solver.h"
#include "dem/network.h"
#include "dem/options.h"
#include "dem/state.h"

namespace tomosinter::dem {

struct Scene {
  ParticleSet particles;
  ContactSet contacts;               // measured contacts (necks); may be empty
  std::vector<Material> materials;   // indexed by particles.material
  HeatingSchedule schedule;          // empty (no rows) = isothermal at options.temperature_K
};

struct Frame {
  double time_s = 0.0;
  ParticleSet particles;  // positions, orientations, radii at time_s
  ContactSet contacts;    // overlaps and neck radii at time_s
};

// kDensity: options.until_density reached before end_time_s.
enum class Termination { kEndTime, kStopped, kMaxSteps, kWallTime, kDensity };
std::string TerminationName(Termination t);

struct SimulationSummary {
  Termination termination = Termination::kEndTime;
  std::string message;
  std::string integrator;
  std::int64_t steps = 0;
  std::int64_t num_particles_initial = 0, num_particles_final = 0;
  double final_time_s = 0.0;
  double final_reduced_time = 0.0;   // theta, m^6/J
  double wall_time_s = 0.0;
  double particle_steps_per_s = 0.0;
  std::int64_t cg_iterations = 0;
  std::int64_t linear_solves = 0;     // implicit: solves (Newton iterations of the travel-averaged steps)
  std::int64_t step_rejections = 0;   // implicit: trial steps redone (step control or Newton failure)
  std::int64_t contacts_formed = 0, contacts_broken = 0, particles_removed = 0;
  double max_inertia_ratio = 0.0;    // explicit: max inertial / viscous power (should stay << 1)
  double max_mass_scaling = 1.0;     // explicit
  double max_stability_number = 0.0; // explicit: max dt * lambda_bound (stable < 2)
  // Whether the trajectory depends on delta_b D_b0, Q_b and the schedule only through theta
  // (PHYSICS.md "time-scaling property"), with the reason when it does not.
  bool time_scaling_exact = false;
  std::string time_scaling_reason;
  double initial_solid_volume_m3 = 0.0, final_solid_volume_m3 = 0.0;
  // Steps by what set their length (index: StepLimit), e.g. "normal_turn 80 %" says the run is
  // held by rolling/sliding pairs, "gap_closing" by contact formation.
  std::array<std::int64_t, static_cast<int>(StepLimit::kCount)> steps_by_limit{};
  double max_over_limit = 1.0;  // largest step / limit of an unresolved step (its error bound x this)
  std::string BriefReport() const;
  // "normal_turn 812, gap_closing 40, ..." (most frequent first; empty when no step was taken).
  std::string StepLimitReport() const;
};

struct SimulationResult {
  SimulationSummary summary;
  std::vector<Frame> frames;
  Curve relative_density;   // see options.density_method (empty for < 4 particles with "affine")
  Curve coordination;       // mean contacts per particle, all particles
  Curve temperature;        // K
  Curve reduced_time;       // theta, m^6/J
};

class Simulator {
 public:
  // Validates scene and options (InputError / OptionError naming the value and the constraint).
  Simulator(const Scene& scene, const SimulationOptions& options);
  ~Simulator();
  Simulator(Simulator&&) noexcept;
  Simulator& operator=(Simulator&&) noexcept;

  // Continues a run from a checkpoint written by SaveCheckpoint (same scene materials/schedule and
  // options; a digest mismatch is logged as a warning). The resumed run is bit-identical.
  static Simulator Resume(const std::string& checkpoint_path, const Scene& scene,
                          const SimulationOptions& options);
  void SaveCheckpoint(const std::string& path) const;

  // Runs to options.end_time_s, recording frames and curves at the frame times still ahead.
  SimulationResult Run(const ProgressCallback& progress = {});
  // Advances to physical time t (no frames recorded); returns the number of steps taken.
  std::int64_t AdvanceTo(double t_s);

  const DemState& state() const;
  // Cumulative linear-solver figures of the run so far (dem/linear_solver.h; bench/dem reports them).
  LinearSolverStats solver_stats() const;
  // The run's summary so far (steps, step limits, contacts formed; wall time set by Run only).
  const SimulationSummary& summary() const;
  double initial_relative_density() const;
  // Relative density of the current state (options.density_method); NaN when undefined.
  double RelativeDensity() const;
  // Frame times of options (linear or log-spaced), seconds.
  std::vector<double> FrameTimes() const;

 private:
  Simulator() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

SimulationResult Simulate(const Scene& scene, const SimulationOptions& options,
                          const ProgressCallback& progress = {});

}  // namespace tomosinter::dem
