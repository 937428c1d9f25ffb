#include "core/material.h"

#include <cmath>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter {
namespace {

TEST(CoreMaterial, PresetsAreValidAndCiteSeedValues) {
  for (const auto& n : MaterialPresetNames()) EXPECT_NO_THROW(MaterialPreset(n)) << n;
  EXPECT_DOUBLE_EQ(MaterialPreset("copper").delta_b_D_b0, 9.5e-13);     // seed 003
  EXPECT_DOUBLE_EQ(MaterialPreset("alumina").delta_b_D_b0, 1.3e-8);     // seed 002 Table II
  EXPECT_DOUBLE_EQ(MaterialPreset("alumina").Q_b, 475e3);               // seed 002 Table II
  EXPECT_DOUBLE_EQ(MaterialPreset("alumina").alpha / MaterialPreset("alumina").beta, 9.0 / 8.0);
  EXPECT_DOUBLE_EQ(MaterialPreset("nacl").gamma_s, 0.28);               // seed 001 Table 2
  EXPECT_DOUBLE_EQ(MaterialPreset("ceramic-inclusion").youngs_modulus, 200e9);  // seed 000
}

TEST(CoreMaterial, DeltaBFormula) {
  const Material m = MaterialPreset("alumina");
  const double T = 1473;
  const double expected = m.Omega * m.delta_b_D_b0 * std::exp(-m.Q_b / (kGasConstant_J_per_molK * T)) /
                          (kBoltzmann_J_per_K * T);
  EXPECT_DOUBLE_EQ(m.DeltaB(T), expected);
}

TEST(CoreMaterial, SetByNameAndErrors) {
  Material m = MaterialPreset("copper");
  m.Set("eta", "0.02");
  EXPECT_DOUBLE_EQ(m.eta, 0.02);
  try {
    m.Set("gamma", "1");
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("gamma_s"), std::string::npos) << e.what();
  }
  EXPECT_THROW(m.Set("eta", "abc"), OptionError);
  EXPECT_THROW(m.Set("eta", "nan"), OptionError);
  m.Set("eta", "-1");
  EXPECT_THROW(m.Check(), OptionError);
  EXPECT_THROW(MaterialPreset("coper"), OptionError);
}

TEST(CoreMaterial, NearestKey) {
  EXPECT_EQ(NearestKey("delta_b_Db0", Material::Keys()), "delta_b_D_b0");
  EXPECT_EQ(NearestKey("omega", Material::Keys()), "Omega");
}

}  // namespace
}  // namespace tomosinter
