#include "core/material.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter {

double Material::DeltaB(double T) const {
  return Omega * delta_b_D_b0 * std::exp(-Q_b / (kGasConstant_J_per_molK * T)) /
         (kBoltzmann_J_per_K * T);
}

void Material::Check() const {
  const std::string p = "material '" + name + "' ";
  CheckOption(density > 0 && std::isfinite(density), p + "density (kg/m^3)", density, "> 0");
  CheckOption(Omega > 0 && Omega < 1e-26, p + "Omega (m^3)", Omega, "0 < Omega < 1e-26 m^3");
  CheckOption(gamma_s >= 0 && gamma_s < 100, p + "gamma_s (J/m^2)", gamma_s, "0 <= gamma_s < 100");
  CheckOption(delta_b_D_b0 >= 0 && std::isfinite(delta_b_D_b0), p + "delta_b_D_b0 (m^3/s)",
              delta_b_D_b0, ">= 0 and finite");
  CheckOption(Q_b >= 0 && Q_b < 2e6, p + "Q_b (J/mol)", Q_b, "0 <= Q_b < 2e6 J/mol");
  CheckOption(alpha > 0 && alpha < 100, p + "alpha", alpha, "0 < alpha < 100");
  CheckOption(beta > 0 && beta < 100, p + "beta", beta, "0 < beta < 100");
  CheckOption(eta >= 0 && eta <= 10, p + "eta", eta, "0 <= eta <= 10");
  CheckOption(dihedral_angle_deg >= 0 && dihedral_angle_deg < 180, p + "dihedral_angle_deg",
              dihedral_angle_deg, "0 <= psi < 180");
  CheckOption(melting_K > 0, p + "melting_K", melting_K, "> 0");
  CheckOption(youngs_modulus >= 0, p + "youngs_modulus (Pa)", youngs_modulus, ">= 0");
  CheckOption(poisson_ratio > -1 && poisson_ratio < 0.5, p + "poisson_ratio", poisson_ratio,
              "-1 < nu < 0.5");
  if (!sintering)
    CheckOption(youngs_modulus > 0, p + "youngs_modulus (Pa)", youngs_modulus,
                "> 0 for a non-sintering (elastic) material");
}

const std::vector<std::string>& Material::Keys() {
  static const std::vector<std::string> keys{
      "density", "Omega", "gamma_s", "delta_b_D_b0", "Q_b", "alpha", "beta", "eta",
      "dihedral_angle_deg", "melting_K", "youngs_modulus", "poisson_ratio", "sintering"};
  return keys;
}

void Material::Set(const std::string& key, const std::string& value) {
  if (key == "sintering") {
    if (value == "true" || value == "1") sintering = true;
    else if (value == "false" || value == "0") sintering = false;
    else throw OptionError("material key sintering = " + value + ". Violated constraint: true or false");
    return;
  }
  double* target = nullptr;
  if (key == "density") target = &density;
  else if (key == "Omega") target = &Omega;
  else if (key == "gamma_s") target = &gamma_s;
  else if (key == "delta_b_D_b0") target = &delta_b_D_b0;
  else if (key == "Q_b") target = &Q_b;
  else if (key == "alpha") target = &alpha;
  else if (key == "beta") target = &beta;
  else if (key == "eta") target = &eta;
  else if (key == "dihedral_angle_deg") target = &dihedral_angle_deg;
  else if (key == "melting_K") target = &melting_K;
  else if (key == "youngs_modulus") target = &youngs_modulus;
  else if (key == "poisson_ratio") target = &poisson_ratio;
  if (!target)
    throw OptionError("unknown material key '" + key + "' (did you mean '" + NearestKey(key, Keys()) +
                      "'?)");
  char* end = nullptr;
  const double v = std::strtod(value.c_str(), &end);
  if (value.empty() || end == nullptr || *end != '\0' || !std::isfinite(v))
    throw OptionError("material key " + key + " = '" + value + "'. Violated constraint: a finite number");
  *target = v;
}

Material MaterialPreset(const std::string& name) {
  Material m;
  m.name = name;
  if (name == "copper" || name == "copper-frost-ashby") {
    m.density = 8960.0;        // kg/m^3, handbook value for Cu
    m.Omega = 1.18e-29;        // m^3, Frost & Ashby (1982), Deformation-Mechanism Maps, Cu table
    m.gamma_s = 1.7;           // J/m^2, Frost & Ashby / common Cu surface energy (PHYSICS.md)
    m.Q_b = 104e3;             // J/mol, Frost & Ashby Cu grain-boundary diffusion
    m.melting_K = 1358.0;      // K, Cu melting point
    m.alpha = 9.0 / 4.0;       // seed 001 Eq. 1 (Parhami-McMeeking)
    m.beta = 4.0;              // seed 001 Eq. 1; 2 beta = 8 matches seed 003 Eq. 1's viscous term
    m.eta = 0.01;              // seed 003 (friction parameter eta = 0.01, Fig. 9)
    if (name == "copper") {
      m.delta_b_D_b0 = 9.5e-13;  // m^3/s, seed 003 Sec. "Simulation": fitted to densification
    } else {
      m.delta_b_D_b0 = 5e-15;    // m^3/s, Frost & Ashby delta_b D_0b for Cu
    }
  } else if (name == "nacl") {
    // Seed 001 Table 2 at 973 K: delta = 7.98e-10 m, D_b = 3.7e-9 (printed "m^3/s"; a diffusion
    // coefficient is m^2/s, so delta*D_b = 2.95e-18 m^3/s), Omega = 4.49e-29 m^3, gamma_s = 0.28.
    // The table gives D_b at 973 K only, so Q_b = 0 and the product holds at 973 K (isothermal use).
    m.density = 2165.0;        // kg/m^3, NaCl handbook value
    m.Omega = 4.49e-29;        // seed 001 Table 2
    m.gamma_s = 0.28;          // seed 001 Table 2
    m.delta_b_D_b0 = 7.98e-10 * 3.7e-9;  // seed 001 Table 2 (see above), valid at 973 K
    m.Q_b = 0.0;
    m.melting_K = 1074.0;      // K, NaCl melting point
    m.alpha = 9.0 / 4.0;       // seed 001 Eq. 1
    m.beta = 4.0;              // seed 001 Eq. 1
    m.eta = 1e-3;              // seed 001 Eq. 2
  } else if (name == "alumina" || name == "alumina-surface") {
    m.density = 3950.0;        // seed 002 Table II
    m.Omega = 8.47e-30;        // seed 002 Table II
    m.gamma_s = 1.1;           // seed 002 Table II
    m.delta_b_D_b0 = 1.3e-8;   // seed 002 Table II
    m.Q_b = 475e3;             // seed 002 Table II (475 kJ/mol)
    m.eta = 0.01;              // seed 002 Table II sliding friction coefficient
    m.melting_K = 2345.0;      // K, alumina melting point
    m.beta = 4.0;              // seed 002 Eq. 3 (same viscous form as seed 001)
    // seed 002: alpha/beta = 9/8 (alpha = 9/2) grain-boundary, alpha = 5/2 surface diffusion.
    m.alpha = (name == "alumina") ? 4.5 : 2.5;
  } else if (name == "ceramic-inclusion") {
    m.sintering = false;
    m.youngs_modulus = 200e9;  // seed 000: E = 200 GPa
    m.poisson_ratio = 0.2;     // seed 000: nu = 0.2
    m.density = 3950.0;        // alumina-like inclusion (seed 000 does not state it)
    m.melting_K = 2345.0;
    m.delta_b_D_b0 = 0.0;
  } else {
    throw OptionError("unknown material preset '" + name + "' (did you mean '" +
                      NearestKey(name, MaterialPresetNames()) + "'?)");
  }
  m.Check();
  return m;
}

std::vector<std::string> MaterialPresetNames() {
  return {"copper", "copper-frost-ashby", "nacl", "alumina", "alumina-surface", "ceramic-inclusion"};
}

std::string NearestKey(const std::string& word, const std::vector<std::string>& candidates) {
  auto lower = [](std::string s) {
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
    return s;
  };
  const std::string w = lower(word);
  std::string best;
  std::size_t best_d = static_cast<std::size_t>(-1);
  for (const auto& c0 : candidates) {
    const std::string c = lower(c0);
    std::vector<std::size_t> prev(c.size() + 1), cur(c.size() + 1);
    for (std::size_t j = 0; j <= c.size(); ++j) prev[j] = j;
    for (std::size_t i = 1; i <= w.size(); ++i) {
      cur[0] = i;
      for (std::size_t j = 1; j <= c.size(); ++j)
        cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (w[i - 1] == c[j - 1] ? 0 : 1)});
      std::swap(prev, cur);
    }
    if (prev[c.size()] < best_d) { best_d = prev[c.size()]; best = c0; }
  }
  return best;
}

}  // namespace tomosinter
