// Physical constants and unit helpers. Everything inside tomosinter is SI (m, s, K, N, J, kg);
// these helpers exist only to make conversions at the boundaries explicit and named.
#pragma once

namespace tomosinter {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kBoltzmann_J_per_K = 1.380649e-23;  // exact (SI 2019)
inline constexpr double kGasConstant_J_per_molK = 8.314462618;  // R_g = N_A k_B
inline constexpr double kZeroCelsius_K = 273.15;

constexpr double CelsiusToKelvin(double celsius) { return celsius + kZeroCelsius_K; }
constexpr double KelvinToCelsius(double kelvin) { return kelvin - kZeroCelsius_K; }
constexpr double MinutesToSeconds(double minutes) { return minutes * 60.0; }
constexpr double MicrometresToMetres(double um) { return um * 1e-6; }
constexpr double DegreesToRadians(double deg) { return deg * kPi / 180.0; }
constexpr double RadiansToDegrees(double rad) { return rad * 180.0 / kPi; }

}  // namespace tomosinter
