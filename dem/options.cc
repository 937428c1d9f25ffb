#include "dem/options.h"

#include <cmath>
#include <cstdlib>
#include <functional>
#include <map>
#include <sstream>

#include "core/error.h"
#include "core/material.h"
#include "dem/contact_law.h"

namespace tomosinter::dem {

namespace {

struct Field {
  std::function<void(SimulationOptions&, const std::string&)> set;
  std::function<std::string(const SimulationOptions&)> get;
};

double ParseDouble(const std::string& key, const std::string& v) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (v.empty() || *end != '\0' || !std::isfinite(x))
    throw OptionError("simulate." + key + " = '" + v + "'. Violated constraint: a finite number");
  return x;
}
long long ParseInt(const std::string& key, const std::string& v) {
  char* end = nullptr;
  const long long x = std::strtoll(v.c_str(), &end, 10);
  if (v.empty() || *end != '\0')
    throw OptionError("simulate." + key + " = '" + v + "'. Violated constraint: an integer");
  return x;
}
bool ParseBool(const std::string& key, const std::string& v) {
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  throw OptionError("simulate." + key + " = '" + v + "'. Violated constraint: true or false");
}
std::string Str(double x) {
  std::ostringstream os;
  os.precision(17);
  os << x;
  return os.str();
}

#define TS_D(name) {#name, {[](SimulationOptions& o, const std::string& v) { o.name = ParseDouble(#name, v); }, \
                            [](const SimulationOptions& o) { return Str(o.name); }}}
#define TS_I(name) {#name, {[](SimulationOptions& o, const std::string& v) { o.name = static_cast<decltype(o.name)>(ParseInt(#name, v)); }, \
                            [](const SimulationOptions& o) { return std::to_string(o.name); }}}
#define TS_B(name) {#name, {[](SimulationOptions& o, const std::string& v) { o.name = ParseBool(#name, v); }, \
                            [](const SimulationOptions& o) { return std::string(o.name ? "true" : "false"); }}}
#define TS_S(name) {#name, {[](SimulationOptions& o, const std::string& v) { o.name = v; }, \
                            [](const SimulationOptions& o) { return o.name; }}}

const std::map<std::string, Field>& Fields() {
  static const std::map<std::string, Field> f{
      TS_S(integrator), TS_D(end_time_s), TS_D(until_density), TS_D(temperature_K), TS_I(max_steps), TS_D(max_wall_time_s),
      TS_I(threads), TS_D(implicit_tolerance), TS_S(implicit_necks), TS_D(implicit_regulariser), TS_D(cg_tolerance),
      TS_I(cg_max_iterations), TS_D(explicit_tolerance), TS_D(explicit_dt_s),
      TS_D(explicit_mass_scaling), TS_D(explicit_stability_safety), TS_S(explicit_on_unstable),
      TS_S(law_metal_metal), TS_S(law_metal_inclusion), TS_S(law_inclusion_inclusion), TS_S(law_wall),
      TS_D(hertz_damping_ratio), TS_D(max_initial_overlap_frac), TS_S(boundary),
      TS_D(box_x_m), TS_D(box_y_m), TS_D(box_z_m),
      TS_D(cylinder_radius_m), TS_D(cylinder_centre_x_m), TS_D(cylinder_centre_y_m),
      TS_D(wall_youngs_modulus), TS_D(wall_poisson_ratio), TS_B(coarsening),
      TS_D(coarsening_min_radius_frac), TS_D(neighbour_skin_frac), TS_I(num_frames),
      TS_S(frame_spacing), TS_D(first_frame_s), TS_S(density_method), TS_D(density_box_fraction),
      TS_D(density_sampling_frac), TS_B(record_frames)};
  return f;
}
#undef TS_D
#undef TS_I
#undef TS_B
#undef TS_S

}  // namespace

void SimulationOptions::Check() const {
  const std::string p = "SimulationOptions::";
  CheckOption(integrator == "implicit" || integrator == "explicit", p + "integrator", integrator,
              "implicit or explicit");
  CheckOption(end_time_s >= 0.0 && std::isfinite(end_time_s), p + "end_time_s", end_time_s, ">= 0");
  CheckOption(until_density >= 0.0 && until_density < 1.0, p + "until_density", until_density,
              "0 (off) or 0 < density < 1");
  CheckOption(temperature_K > 0.0 && std::isfinite(temperature_K), p + "temperature_K", temperature_K, "> 0");
  CheckOption(max_steps > 0, p + "max_steps", max_steps, "> 0");
  CheckOption(max_wall_time_s >= 0.0, p + "max_wall_time_s", max_wall_time_s, ">= 0");
  CheckOption(threads >= 0, p + "threads", threads, ">= 0");
  CheckOption(implicit_tolerance > 0.0 && implicit_tolerance <= 0.5, p + "implicit_tolerance",
              implicit_tolerance, "0 < tol <= 0.5");
  CheckOption(implicit_necks == "travel" || implicit_necks == "lagged", p + "implicit_necks", implicit_necks,
              "travel | lagged");
  CheckOption(implicit_regulariser > 0.0 && implicit_regulariser < 1.0, p + "implicit_regulariser",
              implicit_regulariser, "0 < eps < 1 (it keeps free particles and zero modes determined)");
  CheckOption(cg_tolerance > 0.0 && cg_tolerance < 1e-2, p + "cg_tolerance", cg_tolerance, "0 < tol < 1e-2");
  CheckOption(cg_max_iterations > 0, p + "cg_max_iterations", cg_max_iterations, "> 0");
  CheckOption(explicit_tolerance > 0.0 && explicit_tolerance <= 0.5, p + "explicit_tolerance",
              explicit_tolerance, "0 < tol <= 0.5");
  CheckOption(explicit_dt_s >= 0.0, p + "explicit_dt_s", explicit_dt_s, ">= 0 (0 = automatic)");
  CheckOption(explicit_mass_scaling == 0.0 || explicit_mass_scaling >= 1.0, p + "explicit_mass_scaling",
              explicit_mass_scaling, "0 (automatic) or >= 1");
  CheckOption(explicit_stability_safety > 0.0 && explicit_stability_safety < 1.0,
              p + "explicit_stability_safety", explicit_stability_safety, "0 < safety < 1");
  CheckOption(explicit_on_unstable == "refuse" || explicit_on_unstable == "adapt",
              p + "explicit_on_unstable", explicit_on_unstable, "refuse or adapt");
  for (const std::string& law : {law_metal_metal, law_metal_inclusion, law_inclusion_inclusion, law_wall})
    (void)ContactLaw::Make(law);  // throws OptionError naming the unknown law
  CheckOption(hertz_damping_ratio >= 0.0, p + "hertz_damping_ratio", hertz_damping_ratio, ">= 0");
  CheckOption(max_initial_overlap_frac > 0.0 && max_initial_overlap_frac < 1.0,
              p + "max_initial_overlap_frac", max_initial_overlap_frac, "0 < f < 1");
  CheckOption(boundary == "free" || boundary == "cylinder" || boundary == "periodic", p + "boundary",
              boundary, "free, cylinder or periodic");
  if (boundary == "periodic") {
    for (const double* l : {&box_x_m, &box_y_m, &box_z_m})
      CheckOption(*l > 0.0 && std::isfinite(*l), p + (l == &box_x_m ? "box_x_m" : l == &box_y_m ? "box_y_m" : "box_z_m"),
                  *l, "> 0 with boundary = periodic");
    CheckOption(integrator == "implicit", p + "integrator", integrator,
                "implicit with boundary = periodic (the cell's strain rate is solved quasi-statically)");
  }
  if (boundary == "cylinder")
    CheckOption(cylinder_radius_m > 0.0, p + "cylinder_radius_m", cylinder_radius_m,
                "> 0 with boundary = cylinder");
  CheckOption(wall_youngs_modulus > 0.0, p + "wall_youngs_modulus", wall_youngs_modulus, "> 0");
  CheckOption(wall_poisson_ratio > -1.0 && wall_poisson_ratio < 0.5, p + "wall_poisson_ratio",
              wall_poisson_ratio, "-1 < nu < 0.5");
  CheckOption(coarsening_min_radius_frac > 0.0 && coarsening_min_radius_frac < 1.0,
              p + "coarsening_min_radius_frac", coarsening_min_radius_frac, "0 < f < 1");
  CheckOption(neighbour_skin_frac > 0.0 && neighbour_skin_frac <= 2.0, p + "neighbour_skin_frac",
              neighbour_skin_frac, "0 < f <= 2");
  CheckOption(num_frames >= 2, p + "num_frames", num_frames, ">= 2");
  CheckOption(frame_spacing == "linear" || frame_spacing == "log", p + "frame_spacing", frame_spacing,
              "linear or log");
  CheckOption(first_frame_s >= 0.0, p + "first_frame_s", first_frame_s, ">= 0");
  if (frame_spacing == "log" && first_frame_s > 0.0)
    CheckOption(first_frame_s < end_time_s, p + "first_frame_s", first_frame_s, "< end_time_s");
  CheckOption(density_method == "affine" || density_method == "box", p + "density_method",
              density_method, "affine or box");
  CheckOption(density_box_fraction > 0.0 && density_box_fraction <= 1.0, p + "density_box_fraction",
              density_box_fraction, "0 < f <= 1");
  CheckOption(density_sampling_frac > 0.0 && density_sampling_frac <= 1.0, p + "density_sampling_frac",
              density_sampling_frac, "0 < f <= 1");
}

void SimulationOptions::Set(const std::string& key, const std::string& value) {
  auto it = Fields().find(key);
  if (it == Fields().end())
    throw OptionError("unknown simulate key '" + key + "' (did you mean '" + NearestKey(key, Keys()) + "'?)");
  it->second.set(*this, value);
}

const std::vector<std::string>& SimulationOptions::Keys() {
  static const std::vector<std::string> keys = [] {
    std::vector<std::string> k;
    for (const auto& kv : Fields()) k.push_back(kv.first);
    return k;
  }();
  return keys;
}

std::string SimulationOptions::Digest() const {
  std::string d;
  for (const auto& kv : Fields()) d += kv.first + "=" + kv.second.get(*this) + "\n";
  return d;
}

}  // namespace tomosinter::dem
