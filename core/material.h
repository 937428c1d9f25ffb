// Material: the parameters of the sintering and elastic contact laws (PHYSICS.md), SI units.
// Names follow PHYSICS.md symbols and are the keys of scene files and `--set KEY=VALUE`.
#pragma once

#include <string>
#include <vector>

namespace tomosinter {

struct Material {
  std::string name;                 // preset or user name
  double density = 8960.0;          // "density": mass density, kg/m^3
  double Omega = 1.18e-29;          // "Omega": atomic volume, m^3
  double gamma_s = 1.7;             // "gamma_s": surface energy, J/m^2
  double delta_b_D_b0 = 5e-15;      // "delta_b_D_b0": GB thickness x pre-exponential D_b0, m^3/s
  double Q_b = 104e3;               // "Q_b": activation energy of GB diffusion, J/mol
  double alpha = 9.0 / 4.0;         // "alpha": sintering-force factor (seed 001 Eq. 1)
  double beta = 4.0;                // "beta": viscous factor (seed 001 Eq. 1)
  double eta = 1e-3;                // "eta": tangential viscosity factor (seed 001 Eq. 2)
  double dihedral_angle_deg = 0.0;  // "dihedral_angle_deg": psi; 0 = no equilibrium cut-off
  double melting_K = 1358.0;        // "melting_K": melting temperature, K (for range checks)
  double youngs_modulus = 0.0;      // "youngs_modulus": E, Pa (elastic inclusions; 0 = not elastic)
  double poisson_ratio = 0.3;       // "poisson_ratio": nu (elastic inclusions)
  bool sintering = true;            // "sintering": false for non-sintering inclusions (seed 000)

  // Delta_b(T) = Omega delta_b D_b0 exp(-Q_b/(R_g T)) / (k_B T), m^6/(J s) (PHYSICS.md).
  double DeltaB(double temperature_K) const;
  // Throws OptionError naming the parameter and the constraint.
  void Check() const;
  // Sets a parameter by its PHYSICS.md name; throws OptionError on an unknown key (with the nearest
  // valid key suggested) or an unparsable value.
  void Set(const std::string& key, const std::string& value);
  static const std::vector<std::string>& Keys();
};

// Named presets; each value's source is cited beside it in material.cc.
//   "copper"          seed 003 (delta_b_D_b0 fitted 9.5e-13 m^3/s) with Frost & Ashby constants
//   "copper-frost-ashby"  Frost & Ashby delta_b D_0b = 5e-15 m^3/s, Q_b = 104 kJ/mol
//   "nacl"            seed 001 Table 2 at 973 K
//   "alumina"         seed 002 Table II (grain-boundary preset, alpha = 9/2, beta = 4)
//   "alumina-surface" seed 002 surface-diffusion preset (alpha = 5/2)
//   "ceramic-inclusion" seed 000: E = 200 GPa, nu = 0.2, non-sintering
Material MaterialPreset(const std::string& name);
std::vector<std::string> MaterialPresetNames();

// Returns the candidate closest to `word` in edit distance (for "did you mean" messages).
std::string NearestKey(const std::string& word, const std::vector<std::string>& candidates);

}  // namespace tomosinter
