// tomosinter simulate [SCENE.toml] --particles P.csv ...: a sintering DEM run (dem/simulator.h).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "core/error.h"
#include "core/log.h"
#include "core/material.h"
#include "dem/simulator.h"
#include "io/store.h"
#include "io/xdmf.h"
#include "pipeline/commands.h"
#include "pipeline/csv.h"
#include "pipeline/option_reader.h"
#include "pipeline/simulate_run.h"

namespace tomosinter::pipeline {

namespace {

std::string Fmt(double v) { return FormatNumber(v); }

void WriteSimulationCsv(const SimulateOutputs& out, const std::string& dir) {
  WriteFileAtomic(dir + "/density.csv", CurveCsv(out.result.relative_density));
  WriteFileAtomic(dir + "/coordination.csv", CurveCsv(out.result.coordination));
  WriteFileAtomic(dir + "/temperature.csv", CurveCsv(out.result.temperature));
  std::ostringstream p, c;
  p << "time,id,x,y,z,r,qw,qx,qy,qz\n";
  c << "time,i,j,overlap,neck_radius\n";
  for (const auto& f : out.result.frames) {
    const std::string t = Fmt(f.time_s);
    for (std::int64_t k = 0; k < f.particles.size(); ++k) {
      const Vec3& x = f.particles.position_m[k];
      const Quat& q = f.particles.world_from_particle[k];
      p << t << ',' << f.particles.id[k] << ',' << Fmt(x.x()) << ',' << Fmt(x.y()) << ','
        << Fmt(x.z()) << ',' << Fmt(f.particles.radius_m[k]) << ',' << Fmt(q.w()) << ','
        << Fmt(q.x()) << ',' << Fmt(q.y()) << ',' << Fmt(q.z()) << '\n';
    }
    for (std::int64_t k = 0; k < f.contacts.size(); ++k)
      c << t << ',' << f.contacts.i[k] << ',' << f.contacts.j[k] << ','
        << Fmt(f.contacts.overlap_m[k]) << ',' << Fmt(f.contacts.neck_radius_m[k]) << '\n';
  }
  WriteFileAtomic(dir + "/particles.csv", p.str());
  WriteFileAtomic(dir + "/contacts.csv", c.str());
  WriteFileAtomic(dir + "/summary.txt", out.result.summary.BriefReport() + "\n");
  WriteFileAtomic(dir + "/options.toml", out.options_toml);
}

void WriteSimulationStore(const SimulateOutputs& out, const std::string& path, const std::string& name) {
  EnsureParentFolder(path);
  ExperimentStore store = std::filesystem::exists(path)
                              ? ExperimentStore::Open(path, ExperimentStore::Mode::kWrite)
                              : ExperimentStore::Create(path);
  for (std::size_t k = 0; k < out.result.frames.size(); ++k) {
    const auto& f = out.result.frames[k];
    SimulationFrame sf;
    sf.time_s = f.time_s;
    sf.particles = f.particles;
    sf.contacts = f.contacts;
    store.WriteSimulationFrame(name, static_cast<std::int64_t>(k), sf);
  }
  for (const Curve* c : {&out.result.relative_density, &out.result.coordination,
                         &out.result.temperature, &out.result.reduced_time})
    if (!c->empty()) store.WriteSimulationCurve(name, *c);
  store.WriteSimulationOptions(name, out.options_toml);
  store.Commit();
  store.Close();
  WriteXdmf(path, std::filesystem::path(path).replace_extension(".xdmf").string());
}

}  // namespace

void AddSimulateCommand(CLI::App& app, const GlobalFlags& flags, Action* action) {
  CLI::App* sub = app.add_subcommand(
      "simulate", "Sintering DEM from a packing (CSV, segmented scan) on a heating schedule");
  auto in = std::make_shared<SimulateInputs>();
  auto csv_dir = std::make_shared<std::string>();
  auto store_path = std::make_shared<std::string>();
  auto name = std::make_shared<std::string>("simulation");
  sub->add_option("SCENE", in->scene_path, "Scene file (TOML) with a [simulate] table");
  sub->add_option("--particles", in->particles_csv, "Packing CSV: id,x,y,z,r (metres)");
  sub->add_option("--contacts", in->contacts_csv, "Measured contacts CSV: i,j[,overlap],neck_radius");
  sub->add_option("--experiment", in->experiment, "Start from a segmented scan of this experiment file");
  sub->add_option("--scan", in->scan_index, "Scan index in --experiment (default 0)");
  sub->add_option("--material", in->material, "Material preset: " + [] {
    std::string s;
    for (const auto& n : MaterialPresetNames()) s += (s.empty() ? "" : ", ") + n;
    return s;
  }());
  sub->add_option("--set", in->sets, "KEY=VALUE: material parameter (delta_b_D_b0, Q_b, gamma_s, "
                                     "Omega, alpha, beta, eta, dihedral_angle_deg, density) or "
                                     "simulation option")->allow_extra_args(false);
  sub->add_option("--temperature", in->temperature_K, "Isothermal temperature (K)");
  sub->add_option("--schedule", in->schedule_csv, "Heating schedule CSV: time,temperature (s, K)");
  sub->add_option("--until-time", in->until_time_s, "End time (s)");
  sub->add_option("--until-density", in->until_density, "Stop when the relative density reaches this");
  sub->add_option("--integrator", in->integrator, "implicit or explicit")
      ->check(CLI::IsMember({"implicit", "explicit"}));
  sub->add_option("--frames", in->frames, "Number of output frames (>= 2)");
  sub->add_flag("--log-frames", in->log_frames, "Log-spaced frame times");
  sub->add_option("--csv", *csv_dir, "Write density.csv, particles.csv, contacts.csv here");
  sub->add_option("-o,--output", *store_path, "Write frames and curves into this experiment file");
  sub->add_option("--name", *name, "Simulation name in the experiment file");
  sub->callback([=, &flags] {
    *action = [=, &flags]() -> int {
      if (csv_dir->empty() && store_path->empty())
        throw OptionError("simulate: give --csv DIR and/or -o EXPERIMENT.h5 (nowhere to write results)");
      ProgressReporter reporter(flags.quiet);
      in->threads = flags.threads;
      const SimulateOutputs out = RunSimulation(*in, reporter.Callback());
      reporter.Finish();
      if (!csv_dir->empty()) WriteSimulationCsv(out, *csv_dir);
      if (!store_path->empty()) WriteSimulationStore(out, *store_path, *name);
      if (!flags.quiet) {
        std::string report = out.result.summary.BriefReport();
        if (report.empty() || report.back() != '\n') report += '\n';
        std::fputs(report.c_str(), stderr);
      }
      const auto term = out.result.summary.termination;
      return term == dem::Termination::kEndTime || term == dem::Termination::kStopped ||
                     term == dem::Termination::kDensity
                 ? 0
                 : 1;
    };
  });
}

}  // namespace tomosinter::pipeline
