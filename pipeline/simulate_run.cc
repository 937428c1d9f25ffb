#include "pipeline/simulate_run.h"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "core/error.h"
#include "io/store.h"
#include "pipeline/csv.h"
#include "pipeline/option_reader.h"

namespace tomosinter::pipeline {

namespace {

bool IsMaterialKey(const std::string& key) {
  const auto& k = Material::Keys();
  return std::find(k.begin(), k.end(), key) != k.end();
}

void ApplySet(const std::string& kv, Material* material, dem::SimulationOptions* options) {
  const auto eq = kv.find('=');
  if (eq == std::string::npos || eq == 0)
    throw OptionError("--set " + kv + ". Violated constraint: KEY=VALUE");
  const std::string key = kv.substr(0, eq), value = kv.substr(eq + 1);
  if (IsMaterialKey(key)) {
    material->Set(key, value);
    return;
  }
  const auto& sk = dem::SimulationOptions::Keys();
  if (std::find(sk.begin(), sk.end(), key) != sk.end()) {
    options->Set(key, value);
    return;
  }
  std::vector<std::string> all = Material::Keys();
  all.insert(all.end(), sk.begin(), sk.end());
  throw OptionError("--set: unknown key '" + key + "' (did you mean '" + NearestKey(key, all) + "'?)");
}

}  // namespace

void BuildSimulation(const SimulateInputs& in, dem::Scene* scene, dem::SimulationOptions* options,
                     std::string* options_toml) {
  dem::SimulationOptions opt;
  SimulateInputs eff = in;
  std::ostringstream used;
  Material material;
  bool material_from_scene = false;
  if (!in.scene_path.empty()) {
    OptionReader reader = OptionReader::FromFile(in.scene_path);
    OptionReader& sim = reader.Table("simulate");
    for (const auto& key : dem::SimulationOptions::Keys()) {
      std::string text;
      if (sim.GetText(key, &text)) {
        try {
          opt.Set(key, text);
        } catch (const OptionError& e) {
          throw OptionError(in.scene_path + ": simulate." + key + ": " + e.what());
        }
      }
    }
    OptionReader& input = sim.Table("input");
    if (eff.particles_csv.empty()) input.Get("particles", &eff.particles_csv);
    else input.Declare("particles");
    if (eff.contacts_csv.empty()) input.Get("contacts", &eff.contacts_csv);
    else input.Declare("contacts");
    if (eff.schedule_csv.empty()) input.Get("schedule", &eff.schedule_csv);
    else input.Declare("schedule");
    if (eff.experiment.empty()) input.Get("experiment", &eff.experiment);
    else input.Declare("experiment");
    input.Get("scan", &eff.scan_index);
    std::string preset = eff.material;
    OptionReader& mat = sim.Table("material");
    mat.Get("preset", &preset);
    material = MaterialPreset(preset);
    for (const auto& key : Material::Keys()) {
      std::string text;
      if (mat.GetText(key, &text)) material.Set(key, text);
    }
    material_from_scene = true;
    // A scene for the whole pipeline may hold other stages' tables: only [simulate] is read here.
    for (const auto& other : {"title", "phantom", "segmentation", "track", "calibrate", "report", "run"})
      reader.Declare(other);
    reader.RejectUnknown();
    // Relative paths in the scene are relative to the scene file's folder.
    const auto base = std::filesystem::path(in.scene_path).parent_path();
    auto rel = [&](std::string& p) {
      if (!p.empty() && std::filesystem::path(p).is_relative()) p = (base / p).string();
    };
    if (in.particles_csv.empty()) rel(eff.particles_csv);
    if (in.contacts_csv.empty()) rel(eff.contacts_csv);
    if (in.schedule_csv.empty()) rel(eff.schedule_csv);
    if (in.experiment.empty()) rel(eff.experiment);
  }
  if (!material_from_scene || in.material != "copper") material = MaterialPreset(eff.material);
  for (const auto& kv : in.sets) ApplySet(kv, &material, &opt);
  if (in.temperature_K != 0.0) opt.Set("temperature_K", std::to_string(in.temperature_K));
  if (in.until_time_s != 0.0) {
    std::ostringstream os;
    os.precision(17);
    os << in.until_time_s;
    opt.Set("end_time_s", os.str());
  }
  if (in.until_density != 0.0) {
    CheckOption(in.until_density > 0 && in.until_density < 1, "--until-density", in.until_density,
                "0 < density < 1");
    std::ostringstream os;
    os.precision(17);
    os << in.until_density;
    opt.Set("until_density", os.str());
  }
  if (!in.integrator.empty()) opt.Set("integrator", in.integrator);
  if (in.frames != 0) opt.Set("num_frames", std::to_string(in.frames));
  if (in.log_frames) opt.Set("frame_spacing", "log");
  if (in.threads > 0) opt.Set("threads", std::to_string(in.threads));
  material.Check();
  opt.Check();

  dem::Scene s;
  if (!eff.experiment.empty()) {
    if (!eff.particles_csv.empty())
      throw OptionError("simulate: give either --particles or --experiment, not both");
    const ExperimentStore store = ExperimentStore::Open(eff.experiment);
    if (eff.scan_index < 0 || eff.scan_index >= store.NumScans())
      throw OptionError("--scan = " + std::to_string(eff.scan_index) + ". Violated constraint: 0 <= scan < " +
                        std::to_string(store.NumScans()) + " (scans in " + eff.experiment + ")");
    const Scan scan = store.ReadScan(eff.scan_index);
    s.particles = scan.particles;
    s.contacts = scan.contacts;
  } else {
    if (eff.particles_csv.empty())
      throw OptionError("simulate: no packing; give --particles P.csv, --experiment E.h5 or a scene "
                        "with [simulate.input] particles");
    s.particles = ReadParticlesCsv(eff.particles_csv);
    if (!eff.contacts_csv.empty()) s.contacts = ReadContactsCsv(eff.contacts_csv);
  }
  if (s.particles.empty()) throw InputError("simulate: the packing has no particles");
  std::fill(s.particles.material.begin(), s.particles.material.end(), 0);
  s.materials = {material};
  if (!eff.schedule_csv.empty()) s.schedule = ReadScheduleCsv(eff.schedule_csv);
  if (!eff.schedule_csv.empty() && in.temperature_K != 0.0)
    throw OptionError("simulate: give either --temperature or --schedule, not both");

  used.precision(17);
  used << "[simulate]\n";
  {
    // Digest() is "key=value" lines; quote the values that are not numbers or booleans.
    std::istringstream lines(opt.Digest());
    std::string line;
    while (std::getline(lines, line)) {
      const auto eq = line.find('=');
      if (eq == std::string::npos) continue;
      const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
      char* end = nullptr;
      std::strtod(value.c_str(), &end);
      const bool bare = (!value.empty() && end && *end == '\0') || value == "true" || value == "false";
      used << key << " = " << (bare ? value : "\"" + value + "\"") << "\n";
    }
  }
  used << "\n[simulate.material]\npreset = \"" << material.name << "\"\n"
       << "delta_b_D_b0 = " << material.delta_b_D_b0 << "\nQ_b = " << material.Q_b
       << "\ngamma_s = " << material.gamma_s << "\nOmega = " << material.Omega
       << "\nalpha = " << material.alpha << "\nbeta = " << material.beta << "\neta = " << material.eta
       << "\ndihedral_angle_deg = " << material.dihedral_angle_deg << "\ndensity = " << material.density
       << "\n";
  *scene = std::move(s);
  *options = opt;
  *options_toml = used.str();
}

SimulateOutputs RunSimulation(const SimulateInputs& in, const ProgressCallback& progress) {
  dem::Scene scene;
  dem::SimulationOptions options;
  SimulateOutputs out;
  BuildSimulation(in, &scene, &options, &out.options_toml);
  out.result = dem::Simulate(scene, options, progress);
  return out;
}

}  // namespace tomosinter::pipeline
