// Contact kinematics and contact laws of the sintering DEM (PHYSICS.md "Contact kinematics",
// "Sintering contact law", "Other contacts and materials"). Everything here is world frame, SI units.
//
// A contact law is composed from one registered sub-model per role (after LAMMPS granular's
// gran_sub_mod_register.cpp): `radius` (the equivalent radius R used by the law and the neck geometry),
// `normal` (static normal force and normal viscosity), `tangential` (tangential viscosity) and
// `cutoff` (dihedral-angle equilibrium). A law is named by a preset ("sintering", "sintering_on_plane",
// "hertz", ...) or by an explicit composition "radius=pair,normal=parhami_mcmeeking,tangential=viscous,
// cutoff=dihedral". The registry is filled once in contact_law.cc.
//
// Every law is linear in the relative velocity at the contact point (PHYSICS.md):
//   F_n = static_normal_N + c_n V_n  (positive = repulsive),   F_t = -c_t u_t,
// and an elastic law adds a stiffness k_n = dF_n/dh that the implicit solver linearises.
// The sign convention lives in ContactGeometry / RelativeVelocity / ForceOnI below and nowhere else.
#pragma once

#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "core/material.h"
#include "core/types.h"

namespace tomosinter::dem {

// Geometry of a contact between particle i (centre x_i, radius R_i) and particle j (centre x_j, already
// shifted to the periodic image nearest to x_i) or a wall (see WallGeometry).
struct ContactGeometry {
  Vec3 normal = Vec3::UnitX();  // n = (x_j - x_i)/|x_j - x_i|, from i to j
  double distance_m = 0.0;      // |x_j - x_i|
  double overlap_m = 0.0;       // h = R_i + R_j - |x_j - x_i| (> 0 in contact)
  Vec3 arm_i_m = Vec3::Zero();  // c_i = (R_i - h/2) n, from x_i to the contact point
  Vec3 arm_j_m = Vec3::Zero();  // c_j = -(R_j - h/2) n, from x_j to the same point
};

// PHYSICS.md "Contact kinematics". Coincident centres get n = +x (a documented arbitrary choice).
ContactGeometry SphereSphereGeometry(const Vec3& x_i, double r_i, const Vec3& x_j, double r_j);

// A particle against a rigid wall whose surface point nearest to x_i is `wall_point` with unit outward
// normal `wall_normal` (pointing into the particle domain). The wall plays particle j with R_j -> inf:
// n = -wall_normal, h = R_i - dist, c_i = (R_i - h/2) n, c_j unused (the wall does not move).
ContactGeometry SphereWallGeometry(const Vec3& x_i, double r_i, const Vec3& wall_point,
                                   const Vec3& wall_normal);

// v_rel = (v_i + w_i x c_i) - (v_j + w_j x c_j) (PHYSICS.md); the wall case passes v_j = w_j = 0.
Vec3 RelativeVelocity(const ContactGeometry& g, const Vec3& v_i, const Vec3& w_i, const Vec3& v_j,
                      const Vec3& w_j);
// V_n = v_rel . n, positive when the centres approach.
inline double NormalApproachRate(const ContactGeometry& g, const Vec3& v_rel) {
  return v_rel.dot(g.normal);
}

// Linear response of a contact (see the header comment).
struct ContactResponse {
  double static_normal_N = 0.0;  // F_n at V_n = 0 (positive = repulsive; the sintering force is < 0)
  double c_n = 0.0;              // normal viscosity, N s/m
  double c_t = 0.0;              // tangential viscosity, N s/m
  double k_n = 0.0;              // elastic normal stiffness dF_n/dh, N/m (0 for viscous laws)
  bool equilibrium = false;      // the dihedral cut-off dropped the sintering term
  double equilibrium_neck_m = std::numeric_limits<double>::infinity();  // a_eq of the cut-off (inf: none)
};

// Every registered viscous law has c_n ~ a^4 (seed 001 Eq. 1) and c_t ~ a^2 (seed 001 Eq. 2) at fixed
// R and Delta_b; the implicit integrator relies on this to integrate them over a step's change of a^2
// (Network::TravelAverage). A new viscous sub-model with another neck dependence must say so there.
inline constexpr int kNormalViscosityNeckPower = 4;
inline constexpr int kTangentialViscosityNeckPower = 2;

// Force on i for relative velocity v_rel: f_i = -F_n n + F_t (PHYSICS.md); force on j is -f_i,
// torques c_i x f_i on i and c_j x (-f_i) on j.
Vec3 ForceOnI(const ContactGeometry& g, const ContactResponse& r, const Vec3& v_rel);

// What a law may look at.
struct ContactInput {
  ContactGeometry geometry;
  double radius_i_m = 0.0;
  double radius_j_m = 0.0;  // +inf for a wall
  const Material* material_i = nullptr;
  const Material* material_j = nullptr;  // nullptr for a wall
  double delta_b = 0.0;        // Delta_b of the contact at the current temperature, m^6/(J s)
  double neck_radius_m = 0.0;  // current neck radius a (after floor and cap)
  double equivalent_radius_m = 0.0;  // R as given by the law's radius model
};

// Sub-model roles.
class RadiusModel {
 public:
  virtual ~RadiusModel() = default;
  // Equivalent radius R of the sintering law and the Coble neck (PHYSICS.md: R = 2 R_i R_j/(R_i+R_j)).
  virtual double EquivalentRadius(double r_i, double r_j, bool i_sinters, bool j_sinters) const = 0;
};
class NormalModel {
 public:
  virtual ~NormalModel() = default;
  virtual void Evaluate(const ContactInput& in, ContactResponse* out) const = 0;
};
class TangentialModel {
 public:
  virtual ~TangentialModel() = default;
  virtual void Evaluate(const ContactInput& in, ContactResponse* out) const = 0;
};
class CutoffModel {
 public:
  virtual ~CutoffModel() = default;
  // Equilibrium neck radius a_eq (m) of the contact, +inf when there is none.
  virtual double EquilibriumNeckRadius(const ContactInput& in) const = 0;
};

// A composed contact law.
class ContactLaw {
 public:
  // Builds a law from a preset name or an explicit "role=name,..." composition; throws OptionError
  // naming the unknown preset/sub-model (with the nearest valid name).
  static ContactLaw Make(const std::string& spec);
  static std::vector<std::string> PresetNames();
  static std::vector<std::string> SubModelNames(const std::string& role);

  const std::string& spec() const { return spec_; }
  // Whether the law has a viscous (sintering) normal part; false for purely elastic laws.
  bool viscous() const { return viscous_; }
  double EquivalentRadius(double r_i, double r_j, bool i_sinters, bool j_sinters) const;
  // Fills `out`; `in.neck_radius_m` and `in.equivalent_radius_m` must be set.
  void Evaluate(const ContactInput& in, ContactResponse* out) const;

 private:
  std::string spec_;
  bool viscous_ = true;
  std::shared_ptr<const RadiusModel> radius_;
  std::shared_ptr<const NormalModel> normal_;
  std::shared_ptr<const TangentialModel> tangential_;
  std::shared_ptr<const CutoffModel> cutoff_;
};

// Equilibrium neck radius for two spheres with dihedral angle psi (seed 000; derivation in
// docs/dem.md): the angle at the neck edge between the two radii is pi - psi, so
// d_eq^2 = R_i^2 + R_j^2 + 2 R_i R_j cos(psi) and a_eq = R_i R_j sin(psi)/d_eq
// (= R sin(psi/2) for equal spheres, -> R_i sin(psi) on a plane). psi <= 0 gives +inf (no cut-off).
double DihedralEquilibriumNeckRadius(double r_i, double r_j, double psi_rad);

// Coble neck with matter redistribution (PHYSICS.md): a^2 = a0^2 + 2 R (h - h0), floored at
// a_min = 1e-3 R and capped at the smaller particle radius `r_cap_m`. Returns the unfloored a^2
// through `a2_raw` when not null (a contact breaks when h < 0 and a2_raw <= 0).
double CobleNeckRadius(double a0_m, double h0_m, double h_m, double equivalent_radius_m, double r_cap_m,
                       double* a2_raw = nullptr);
inline constexpr double kNeckFloorFraction = 1e-3;  // a_min = 1e-3 R (PHYSICS.md)

// Lens (intersection) volume of two spheres at centre distance d, m^3 (0 when apart).
double LensVolume(double r_i, double r_j, double d);

}  // namespace tomosinter::dem
