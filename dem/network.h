// The viscous contact network of one step: contact detection (form on touch, break on separation),
// neck update, evaluation of the registered contact laws, and the linear operators both integrators
// use (PHYSICS.md "Time integration"). Unknowns are 6 per particle: u_p = [v_p; w_p] (world frame).
//
// Generalised contact force (PHYSICS.md "Forces"): with B_k u = v_rel of contact k and
// D_k = c_n n n^T + c_t (I - n n^T), the generalised force on the particles is
//   g(u) = b - K u,   b = sum_k B_k^T (-F0_k n_k),   K = sum_k B_k^T D_k B_k  (symmetric PSD),
// where B_k^T f = [f; c_i x f] on i and [-f; -c_j x f] on j. The time unit of velocities is whatever
// the caller's Delta_b is in: the implicit solver passes Delta_b/Delta_b,ref (reduced time theta),
// the explicit solver the physical Delta_b (seconds).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/SparseCore>

#include "core/material.h"
#include "dem/contact_law.h"
#include "dem/neighbors.h"
#include "dem/options.h"
#include "dem/state.h"

namespace tomosinter::dem {

// Loops shorter than this run serially (OpenMP start-up costs more than it saves).
inline constexpr std::int64_t kParallelMin = 2048;

using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

// Linearised data of one contact for the current step.
struct ContactTerm {
  std::int64_t i = 0, j = 0;  // j = kWallIndex for a wall
  Vec3 n = Vec3::UnitX(), c_i = Vec3::Zero(), c_j = Vec3::Zero();
  double c_n = 0.0;   // normal viscosity incl. elastic linearisation / damping
  double c_t = 0.0;   // tangential viscosity
  double f0 = 0.0;    // static normal force (positive = repulsive)
  double k_n = 0.0;   // elastic stiffness dF/dh (before linearisation)
  // Neck of a viscous contact at the start of the step (Network::TravelAverage): the law's
  // coefficients c_n0 ~ a^4 and c_t0 ~ a^2 at a^2 = clamp(a2_raw, a2_min, a2_max) (Coble
  // a^2 = a0^2 + 2 R (h - h0) before floor and cap), 2R, and the equilibrium neck a_eq^2 (inf: none).
  bool travel = false;  // viscous, not elastic: integrated over the step's change of a^2
  double c_n0 = 0.0, c_t0 = 0.0;
  double a2_raw = 0.0, a2_min = 0.0, a2_max = 0.0, two_r = 0.0;
  double a2_eq = 0.0;
};

// What set an implicit or explicit step (StepStats::limit; SimulationSummary counts them).
enum class StepLimit {
  kNone = 0,
  kForce,             // a contact's viscous force changes by 4 tol of its scale (lagged) / tangential travel error
  kNeckEquilibrium,   // a neck would pass its dihedral equilibrium a_eq by more than 2 tol
  kNormalTurn,        // a contact normal turns by 4 tol
  kApproach,          // a contact's centre distance changes by 4 tol d
  kGapClosing,        // a non-contact pair closes its gap (contact formation)
  kGrowth,            // at most twice the previous step
  kTarget,            // the next output time or the end
  kStability,         // explicit: stability bound at the given mass scaling
  kUnresolved,        // implicit: accepted above its limit (shorter trials did not lower the error per step,
                      // or the trial budget ran out); StepStats::over_limit says by how much
  kCount
};
const char* StepLimitName(StepLimit limit);
struct StepLimitInfo {
  StepLimit kind = StepLimit::kNone;
  std::int64_t contact = -1;  // index into DemState::contacts (or -1)
};

// Mean of clamp(s, lo, hi)^p over s in [s0, s0 + x] for p = 1 or 2 (the value at s0 when x = 0):
// the exact step average of a viscous coefficient ~ a^(2p) whose a^2 changes linearly by x.
double ClampedPowerMean(double s0, double x, double lo, double hi, int p);

class Network {
 public:
  // `materials` must outlive the network. Throws OptionError on unknown law names.
  Network(const std::vector<Material>& materials, const SimulationOptions& options);

  // Seeds contact history from the initial state's geometry and measured necks (`measured_a0` per
  // contact of s.contacts, 0 = none). Refuses overlaps above max_initial_overlap_frac (InputError).
  void SeedContacts(DemState* s);

  // Updates contacts (form/break/necks) from the current positions and radii. Returns the number of
  // contacts that formed and broke.
  void UpdateContacts(DemState* s, std::int64_t* formed = nullptr, std::int64_t* broken = nullptr);

  // Evaluates the laws: fills terms(). `delta_b_of_material[m]` is Delta_b of material m in the
  // caller's time unit; `elastic_dt` linearises elastic laws (c_n += k_n * elastic_dt);
  // `masses` (explicit damping of elastic contacts) may be empty.
  // Sets kContactEquilibrium on contacts whose neck reached the dihedral equilibrium.
  void Evaluate(DemState* s, const std::vector<double>& delta_b_of_material, double elastic_dt,
                const std::vector<double>& masses);

  const std::vector<ContactTerm>& terms() const { return terms_; }
  std::int64_t num_particles() const { return num_particles_; }

  // y = K u (u, y: 6 N).
  void Multiply(const Eigen::VectorXd& u, Eigen::VectorXd* y) const;
  // b = sum_k B_k^T (-F0_k n_k).
  void StaticForce(Eigen::VectorXd* b) const;
  // Assembles A = R + K (R = diag(reg_m, reg_m, reg_m, reg_i, reg_i, reg_i) per particle) as a sparse
  // matrix; rows and columns of fixed particles are replaced by the identity.
  void AssembleSparse(const std::vector<double>& reg_m, const std::vector<double>& reg_i,
                      const std::vector<char>& fixed, Eigen::SparseMatrix<double>* a) const;
  // Diagonal 6x6 blocks of K.
  void DiagonalBlocks(std::vector<Mat6>* blocks) const;
  // Gershgorin row bound per particle: max over the particle's rows of sum_c |K_rc| / sqrt(M_r M_c),
  // M = (m, m, m, I, I, I) of `masses`, `inertias`. lambda_max(M^-1 K) <= max_p bound[p].
  void GershgorinBounds(const std::vector<double>& masses, const std::vector<double>& inertias,
                        std::vector<double>* bound) const;
  // Largest omega^2 = 2 k_n / m_min over elastic contacts (explicit spring stability: dt omega < 2).
  double MaxSpringRate(const std::vector<double>& masses) const;
  // Per particle: sum of the normal viscosities of its contacts / mass (1/s): the slowest inertial
  // relaxation rate of the particle's normal approach, used by the explicit lag control.
  void NormalDampingRates(const std::vector<double>& masses, std::vector<double>* rate) const;
  // Viscous dissipation rate u^T K u - (elastic part) is not separated: returns u^T K u.
  double Dissipation(const Eigen::VectorXd& u) const;

  // Largest rate of relative change over contacts for velocities u (per unit of the caller's time):
  // a step tolerance/rate keeps the change of every contact's viscous force over the step below
  // 4 tolerance max(|F0|, c_n |V_n|, c_t |u_t|) (for a free pair |da|/a <= tolerance, da/dt = (R/a) V_n,
  // seed 001; young necks in a stiffer network do not limit the step) and the turn of every contact
  // normal below 4 tolerance; elastic contacts set no limit.
  // `integrated_normal` (the implicit integrator after TravelAverage): the normal viscous force of a
  // viscous contact is integrated exactly over the step, so its change sets no limit; instead a neck
  // below its dihedral equilibrium may pass a_eq^2 by at most 2 tolerance a_eq^2 in one step (the
  // sintering force is switched off at the step's start, PHYSICS.md "Equilibrium neck").
  // `why`, when given, receives the kind of limit and the contact that sets the rate.
  double MaxRelativeRate(const DemState& s, const Eigen::VectorXd& u, double tolerance,
                         bool integrated_normal = false, StepLimitInfo* why = nullptr) const;
  // Replaces c_n, c_t of every viscous contact (ContactTerm::travel) by their averages over the step
  // dtheta along which a^2 changes linearly by X = 2 R V_n dtheta, V_n from u (a Coble neck's exact
  // d(a^2)/dt = 2 R V_n, PHYSICS.md): c_n = c_n0 <clamp(a^2)^2>/a^4, c_t = c_t0 <clamp(a^2)>/a^2.
  // Then c_n V_n dtheta is the exact integral of the normal viscous force over the travel,
  // int c_n(h) dh (path independent), so a free pair is exact at any step. `tangent`: c_n is the
  // derivative of that integral with respect to V_n dtheta, the end value c_n(a^2 + X) (at least the
  // mean, which keeps the Newton matrix SPD where a neck shrinks), for the Newton iteration of the step.
  void TravelAverage(const DemState& s, const Eigen::VectorXd& u, double dtheta, bool tangent);
  // Largest step that lets no non-contact neighbour pair close its gap by more than the gap plus
  // `overshoot_m`: min over pairs (gap + overshoot)/closing speed. +inf when nothing closes.
  double GapClosingLimit(const DemState& s, const Eigen::VectorXd& u, double overshoot_frac) const;

  const ContactLaw& LawFor(const DemState& s, std::int64_t i, std::int64_t j) const;
  double EquivalentRadius(const DemState& s, const DemContact& c) const;
  double mean_radius_m() const { return mean_radius_m_; }

 private:
  void RebuildAdjacency();
  // tolerance / (largest step) of contact k for velocities u, and what sets it (MaxRelativeRate).
  double ContactRate(const DemState& s, const Eigen::VectorXd& u, double tolerance, bool integrated_normal,
                     std::int64_t k, StepLimit* kind) const;
  ContactGeometry Geometry(const DemState& s, const DemContact& c) const;
  bool Sinters(const DemState& s, std::int64_t p) const;

  const std::vector<Material>& materials_;
  SimulationOptions options_;
  ContactLaw law_mm_, law_mi_, law_ii_, law_wall_;
  NeighbourList neighbours_;
  double mean_radius_m_ = 0.0;
  std::int64_t num_particles_ = 0;
  std::vector<ContactTerm> terms_;
  std::vector<std::int64_t> adj_offset_, adj_contact_;  // per particle: contact indices (sign = side)
  mutable std::vector<Vec3> scratch_f_;
};

// Deterministic blocked dot product (fixed block partition, independent of the thread count).
double DeterministicDot(const Eigen::VectorXd& a, const Eigen::VectorXd& b);

}  // namespace tomosinter::dem
