#include "dem/simulator.h"

#include <omp.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <unordered_map>

#include "core/error.h"
#include "core/measure.h"
#include "core/units.h"
#include "dem/coarsening.h"
#include "dem/integrators.h"
#include "dem/network.h"
#include "dem/periodic_box.h"
#include "dem/reduced_time.h"

namespace tomosinter::dem {

std::string TerminationName(Termination t) {
  switch (t) {
    case Termination::kEndTime: return "end_time";
    case Termination::kStopped: return "stopped";
    case Termination::kMaxSteps: return "max_steps";
    case Termination::kWallTime: return "wall_time";
    case Termination::kDensity: return "density";
  }
  return "unknown";
}

std::string SimulationSummary::BriefReport() const {
  std::ostringstream os;
  os << "DEM " << integrator << ": " << TerminationName(termination) << ", " << steps << " steps, t = "
     << final_time_s << " s, " << num_particles_final << " particles, " << wall_time_s << " s wall ("
     << particle_steps_per_s << " particle-steps/s)";
  if (!message.empty()) os << "; " << message;
  return os.str();
}

std::string SimulationSummary::StepLimitReport() const {
  std::vector<std::pair<std::int64_t, int>> order;
  for (int k = 0; k < static_cast<int>(steps_by_limit.size()); ++k)
    if (steps_by_limit[k] > 0) order.emplace_back(-steps_by_limit[k], k);
  std::sort(order.begin(), order.end());
  std::ostringstream os;
  for (std::size_t k = 0; k < order.size(); ++k) {
    os << (k ? ", " : "") << StepLimitName(static_cast<StepLimit>(order[k].second)) << " " << -order[k].first;
    if (static_cast<StepLimit>(order[k].second) == StepLimit::kUnresolved)
      os << " (at most " << std::setprecision(3) << max_over_limit << "x its limit)";
  }
  return os.str();
}

struct Simulator::Impl {
  SimulationOptions options;
  std::vector<Material> materials;
  HeatingSchedule schedule;
  ReducedTimeMap time_map;
  std::int32_t reference_material = 0;
  DemState state;
  std::unique_ptr<Network> network;
  std::unique_ptr<Integrator> integrator;
  std::unordered_map<ParticleId, Vec3> initial_position;
  double initial_density = std::numeric_limits<double>::quiet_NaN();
  double initial_box_volume = 0.0;  // periodic: V0 of rho = rho0 V0 / V (dem/periodic_box.h)
  Vec3 box_extent = Vec3::Zero();
  double sampling_m = 0.0, min_radius_m = 0.0;
  SimulationSummary summary;
  const ProgressCallback* progress = nullptr;
  bool stop = false;
  std::chrono::steady_clock::time_point start;

  void Build() {
    network = std::make_unique<Network>(materials, options);
    IntegratorContext c;
    c.materials = &materials;
    c.options = &options;
    c.time_map = &time_map;
    c.reference_material = reference_material;
    c.network = network.get();
    integrator = MakeIntegrator(c);
  }

  double BoxDensity(const DemState& s) const {
    if (s.size() < 4 || (box_extent.array() <= 0.0).any()) return std::numeric_limits<double>::quiet_NaN();
    Vec3 centroid = Vec3::Zero();
    for (const Vec3& x : s.position_m) centroid += x;
    centroid /= static_cast<double>(s.size());
    Box3 box;
    box.lo = centroid - 0.5 * box_extent;
    box.hi = centroid + 0.5 * box_extent;
    return SolidFractionInBox(ToParticleSet(s), box, sampling_m);
  }

  // Relative density from the volumetric strain of the affine fit x = A x0 + b of the centres.
  double AffineDensity(const DemState& s) const {
    std::vector<Vec3> from, to;
    for (std::int64_t p = 0; p < s.size(); ++p) {
      auto it = initial_position.find(s.id[p]);
      if (it == initial_position.end()) continue;
      from.push_back(it->second);
      to.push_back(s.position_m[p]);
    }
    if (from.size() < 4 || !std::isfinite(initial_density)) return std::numeric_limits<double>::quiet_NaN();
    Vec3 cf = Vec3::Zero(), ct = Vec3::Zero();
    for (std::size_t k = 0; k < from.size(); ++k) { cf += from[k]; ct += to[k]; }
    cf /= static_cast<double>(from.size());
    ct /= static_cast<double>(from.size());
    Mat3 xx = Mat3::Zero(), xy = Mat3::Zero();
    for (std::size_t k = 0; k < from.size(); ++k) {
      xx += (from[k] - cf) * (from[k] - cf).transpose();
      xy += (from[k] - cf) * (to[k] - ct).transpose();
    }
    Eigen::SelfAdjointEigenSolver<Mat3> es(xx);
    if (es.eigenvalues()(0) <= 1e-12 * es.eigenvalues()(2)) return std::numeric_limits<double>::quiet_NaN();
    const Mat3 a_t = xx.ldlt().solve(xy);  // A^T
    return initial_density / a_t.determinant();
  }

  double Density(const DemState& s) const {
    if (s.periodic()) return initial_density * initial_box_volume / s.BoxVolume();
    return options.density_method == "box" ? BoxDensity(s) : AffineDensity(s);
  }

  void Record(SimulationResult* r) {
    const double t = state.time_s;
    const double rho = Density(state);
    if (std::isfinite(rho)) r->relative_density.Add(t, rho);
    const ParticleSet p = ToParticleSet(state);
    const ContactSet c = ToContactSet(state);
    r->coordination.Add(t, ComputeCoordination(p, c, 0.0).all);
    r->temperature.Add(t, time_map.Temperature(t));
    r->reduced_time.Add(t, state.reduced_time);
    if (options.record_frames) r->frames.push_back(Frame{t, p, c});
  }

  std::int64_t AdvanceTo(double t) {
    std::int64_t steps = 0;
    double last_report = 0.0;
    while (state.time_s < t && !stop) {
      if (summary.steps >= options.max_steps) {
        summary.termination = Termination::kMaxSteps;
        stop = true;
        break;
      }
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (options.max_wall_time_s > 0.0 && wall > options.max_wall_time_s) {
        summary.termination = Termination::kWallTime;
        stop = true;
        break;
      }
      if (options.until_density > 0.0) {
        const double rho = Density(state);
        if (std::isfinite(rho) && rho >= options.until_density) {
          summary.termination = Termination::kDensity;
          stop = true;
          break;
        }
      }
      const StepStats st = integrator->Step(&state, t);
      ++steps;
      ++summary.steps;
      summary.cg_iterations += st.cg_iterations;
      summary.linear_solves += st.solves;
      summary.step_rejections += st.rejections;
      summary.contacts_formed += st.formed;
      summary.contacts_broken += st.broken;
      ++summary.steps_by_limit[static_cast<int>(st.limit.kind)];
      summary.max_over_limit = std::max(summary.max_over_limit, st.over_limit);
      if (summary.steps > 10)  // after start-up from rest
        summary.max_inertia_ratio = std::max(summary.max_inertia_ratio, st.inertia_ratio);
      summary.max_stability_number = std::max(summary.max_stability_number, st.stability_number);
      summary.max_mass_scaling = std::max(summary.max_mass_scaling, state.mass_scaling);
      if (options.coarsening) {
        const std::int64_t removed = Coarsen(&state, materials, min_radius_m);
        summary.particles_removed += removed;
        if (removed > 0) network->UpdateContacts(&state);
      }
      if (progress && *progress && wall - last_report > 1.0) {
        last_report = wall;
        ProgressEvent ev;
        ev.stage = "simulate";
        ev.fraction = options.end_time_s > 0.0 ? state.time_s / options.end_time_s : 1.0;
        std::ostringstream os;
        os << "t = " << state.time_s << " s, step " << summary.steps << ", " << state.contacts.size()
           << " contacts";
        ev.message = os.str();
        if (!(*progress)(ev)) {
          summary.termination = Termination::kStopped;
          stop = true;
        }
      }
    }
    return steps;
  }
};

Simulator::~Simulator() = default;
Simulator::Simulator(Simulator&&) noexcept = default;
Simulator& Simulator::operator=(Simulator&&) noexcept = default;

Simulator::Simulator(const Scene& scene, const SimulationOptions& options) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  options.Check();
  m.options = options;
  m.materials = scene.materials;
  if (m.materials.empty()) throw InputError("dem scene: no materials given");
  for (const Material& mat : m.materials) mat.Check();
  scene.particles.Validate("dem scene particles");
  for (std::int64_t p = 0; p < scene.particles.size(); ++p)
    CheckOption(scene.particles.material[p] >= 0 &&
                    scene.particles.material[p] < static_cast<std::int32_t>(m.materials.size()),
                "material index of particle " + std::to_string(scene.particles.id[p]),
                scene.particles.material[p], "0 <= index < number of materials");
  m.schedule = scene.schedule.times_s().empty() ? HeatingSchedule::Isothermal(options.temperature_K)
                                                : scene.schedule;
  // Reference material: the first sintering material used by a particle.
  std::vector<bool> used(m.materials.size(), false);
  for (std::int32_t k : scene.particles.material) used[k] = true;
  m.reference_material = -1;
  for (std::size_t k = 0; k < m.materials.size(); ++k) {
    if (!used[k] || !m.materials[k].sintering) continue;
    if (m.reference_material < 0) m.reference_material = static_cast<std::int32_t>(k);
    CheckOption(m.schedule.MaxTemperature() < m.materials[k].melting_K,
                "maximum temperature (K) for material '" + m.materials[k].name + "'",
                m.schedule.MaxTemperature(), "below melting_K = " + internal::ToString(m.materials[k].melting_K));
  }
  bool sinters = m.reference_material >= 0;
  if (!sinters) m.reference_material = 0;
  if (sinters && !(m.materials[m.reference_material].DeltaB(m.schedule.MaxTemperature()) > 0.0))
    throw OptionError("Delta_b of material '" + m.materials[m.reference_material].name +
                      "' is 0 at the maximum temperature. Violated constraint: delta_b_D_b0 > 0 and T > 0");
  m.time_map = ReducedTimeMap(m.schedule, m.materials[m.reference_material]);

  // State.
  const ParticleSet& ps = scene.particles;
  m.state = FromParticleSet(ps);
  DemState& s = m.state;
  for (std::int64_t k = 0; k < scene.contacts.size(); ++k) {
    if (scene.contacts.flags[k] & kContactWall) continue;
    const ParticleIndex a = ps.IndexOf(scene.contacts.i[k]), b = ps.IndexOf(scene.contacts.j[k]);
    if (a < 0 || b < 0)
      throw InputError("dem scene contact " + std::to_string(k) + " names particle id " +
                       std::to_string(a < 0 ? scene.contacts.i[k] : scene.contacts.j[k]) +
                       ". Violated constraint: ids of the particle set");
    if (a == b) throw InputError("dem scene contact " + std::to_string(k) + " joins a particle to itself");
    DemContact c;
    c.i = std::min(a, b);
    c.j = std::max(a, b);
    c.a0_m = std::max(scene.contacts.neck_radius_m[k], 0.0);
    s.contacts.push_back(c);
  }
  if (options.boundary == "periodic") {
    s.box_m = Vec3(options.box_x_m, options.box_y_m, options.box_z_m);
    s.WrapPositions();
  }
  m.Build();
  m.network->SeedContacts(&s);
  for (std::int64_t p = 0; p < s.size(); ++p) m.initial_position[s.id[p]] = s.position_m[p];
  double mean_r = 0.0;
  for (double r : s.radius_m) mean_r += r;
  mean_r = s.size() > 0 ? mean_r / static_cast<double>(s.size()) : 0.0;
  m.min_radius_m = options.coarsening_min_radius_frac * mean_r;
  m.sampling_m = options.density_sampling_frac * mean_r;
  if (s.size() >= 4) {
    Vec3 lo = s.position_m[0], hi = s.position_m[0];
    for (const Vec3& x : s.position_m) { lo = lo.cwiseMin(x); hi = hi.cwiseMax(x); }
    m.box_extent = options.density_box_fraction * (hi - lo);
    m.initial_density = m.BoxDensity(s);
  }
  if (s.periodic()) {
    CheckPeriodicBox(s, options.neighbour_skin_frac * mean_r);
    m.initial_density = PeriodicSolidFraction(s);
    m.initial_box_volume = s.BoxVolume();
  }
  // Time-scaling property.
  SimulationSummary& sum = m.summary;
  sum.integrator = options.integrator;
  sum.num_particles_initial = s.size();
  sum.initial_solid_volume_m3 = s.SolidVolume();
  std::vector<std::string> reasons;
  if (options.integrator == "explicit") reasons.push_back("explicit integrator (inertia, mass scaling)");
  for (std::size_t k = 0; k < m.materials.size(); ++k)
    if (used[k] && m.materials[k].sintering && m.materials[k].Q_b != m.materials[m.reference_material].Q_b &&
        !m.time_map.isothermal())
      reasons.push_back("sintering materials with different Q_b under a non-isothermal schedule");
  sum.time_scaling_exact = reasons.empty();
  for (const auto& r : reasons) sum.time_scaling_reason += (sum.time_scaling_reason.empty() ? "" : "; ") + r;
}

Simulator Simulator::Resume(const std::string& path, const Scene& scene, const SimulationOptions& options) {
  Simulator sim(scene, options);
  std::string digest;
  DemState s = ReadCheckpoint(path, &digest);
  if (digest != options.Digest()) LogWarn("dem checkpoint " + path + ": options differ from the run that wrote it");
  for (const std::int32_t mat : s.material)
    if (mat < 0 || mat >= static_cast<std::int32_t>(sim.impl_->materials.size()))
      throw FileError(path, "checkpoint material index out of range for the scene's materials");
  sim.impl_->state = std::move(s);
  sim.impl_->summary.steps = sim.impl_->state.step;
  return sim;
}

void Simulator::SaveCheckpoint(const std::string& path) const {
  WriteCheckpoint(path, impl_->state, impl_->options.Digest());
}

std::vector<double> Simulator::FrameTimes() const {
  const SimulationOptions& o = impl_->options;
  std::vector<double> t(o.num_frames);
  const int n = o.num_frames;
  if (o.frame_spacing == "linear") {
    for (int k = 0; k < n; ++k) t[k] = o.end_time_s * k / (n - 1);
  } else {
    const double first = o.first_frame_s > 0.0 ? o.first_frame_s : 1e-3 * o.end_time_s;
    t[0] = 0.0;
    for (int k = 1; k < n; ++k)
      t[k] = n == 2 ? o.end_time_s : first * std::pow(o.end_time_s / first, static_cast<double>(k - 1) / (n - 2));
  }
  t.back() = o.end_time_s;
  return t;
}

SimulationResult Simulator::Run(const ProgressCallback& progress) {
  Impl& m = *impl_;
  const int saved_threads = omp_get_max_threads();
  if (m.options.threads > 0) omp_set_num_threads(m.options.threads);
  m.progress = &progress;
  m.stop = false;
  m.start = std::chrono::steady_clock::now();
  const std::int64_t steps0 = m.summary.steps;
  SimulationResult r;
  r.relative_density.name = "relative_density";
  r.relative_density.unit = "1";
  r.coordination.name = "coordination";
  r.coordination.unit = "1";
  r.temperature.name = "temperature";
  r.temperature.unit = "K";
  r.reduced_time.name = "reduced_time";
  r.reduced_time.unit = "m^6/J";
  m.summary.termination = Termination::kEndTime;
  bool recorded_any = false;
  for (double t : FrameTimes()) {
    if (t < m.state.time_s || (recorded_any && t == m.state.time_s)) continue;
    m.AdvanceTo(t);
    if (m.stop) break;
    m.Record(&r);
    recorded_any = true;
  }
  if (m.stop) m.Record(&r);  // the partial state
  m.summary.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - m.start).count();
  m.summary.final_time_s = m.state.time_s;
  m.summary.final_reduced_time = m.state.reduced_time;
  m.summary.num_particles_final = m.state.size();
  m.summary.final_solid_volume_m3 = m.state.SolidVolume();
  const double ps = static_cast<double>(m.summary.steps - steps0) * static_cast<double>(m.state.size());
  m.summary.particle_steps_per_s = m.summary.wall_time_s > 0.0 ? ps / m.summary.wall_time_s : 0.0;
  if (!m.summary.time_scaling_exact) m.summary.message = "time scaling broken: " + m.summary.time_scaling_reason;
  if (m.options.integrator == "explicit" && m.summary.max_inertia_ratio > 0.1) {
    m.summary.message += (m.summary.message.empty() ? "" : "; ") +
                         std::string("inertia not negligible (max inertial/viscous power ") +
                         internal::ToString(m.summary.max_inertia_ratio) + ")";
    LogWarn("dem: " + m.summary.message);
  }
  r.summary = m.summary;
  if (m.options.threads > 0) omp_set_num_threads(saved_threads);
  return r;
}

std::int64_t Simulator::AdvanceTo(double t) {
  impl_->start = std::chrono::steady_clock::now();
  impl_->stop = false;
  impl_->progress = nullptr;
  return impl_->AdvanceTo(t);
}

const DemState& Simulator::state() const { return impl_->state; }
const SimulationSummary& Simulator::summary() const { return impl_->summary; }
LinearSolverStats Simulator::solver_stats() const { return impl_->integrator->solver_stats(); }
double Simulator::initial_relative_density() const { return impl_->initial_density; }
double Simulator::RelativeDensity() const { return impl_->Density(impl_->state); }

SimulationResult Simulate(const Scene& scene, const SimulationOptions& options, const ProgressCallback& progress) {
  Simulator sim(scene, options);
  return sim.Run(progress);
}

}  // namespace tomosinter::dem
