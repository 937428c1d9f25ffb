// Two integrators behind one interface (PHYSICS.md "Time integration").
//
// ImplicitIntegrator: quasi-static backward Euler in the viscous network, integrated in reduced time
//   theta (velocities per unit theta): (R + K) u = b + R u_old, R = eps * (tr diag K / tr M) M a
//   pseudo-inertia that fixes free particles and zero-cost modes in the inertial limit, solved by
//   sparse LDL^T (up to 200 particles) or CG warm-started from u_old and preconditioned by a sparse
//   LDL^T of (R + K) kept from an earlier step (ViscousFactorCache): K changes slowly between steps,
//   and the factor holds the rigid and rolling near-null modes that only R fixes, which a 6x6
//   block-Jacobi preconditioner cannot (1,000-1,700 iterations a step at 1,000-5,000 particles). The
//   step is the largest that keeps the change of every contact force below 4 implicit_tolerance of its
//   scale (a free pair: |da|/a <= tol) and every normal's turn below 4 tol (Network::MaxRelativeRate);
//   StepStats::limit says what set it (docs/dem.md "Integrators").
// ExplicitIntegrator: velocity Verlet in leapfrog form (the viscous force uses the half-step velocity,
//   seed 003 / MUSEN practice) with uniform mass scaling; the step is chosen for accuracy and the mass
//   scaling so that dt * lambda_max(M_s^-1 K) <= 2 * safety (Gershgorin bound over 6x6 rows). A fixed
//   step or mass scaling above the bound is refused (NumericalError naming the limit) or adapted.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/material.h"
#include "dem/linear_solver.h"
#include "dem/network.h"
#include "dem/options.h"
#include "dem/reduced_time.h"
#include "dem/state.h"

namespace tomosinter::dem {

struct StepStats {
  int cg_iterations = 0;
  double cg_residual = 0.0;
  double inertia_ratio = 0.0;   // explicit: inertial power / viscous dissipation
  double stability_number = 0.0;  // explicit: dt * lambda_bound (stable < 2)
  std::int64_t formed = 0, broken = 0;
  int solves = 0;       // implicit: linear solves (Newton iterations of the travel-averaged step)
  int rejections = 0;   // implicit: trial steps redone because their solution failed the step control
  StepLimitInfo limit;  // what set this step's length
  double over_limit = 1.0;  // an unresolved step: its length / the limit its solution implied (> 1)
};

class Integrator {
 public:
  virtual ~Integrator() = default;
  // Advances one step, not beyond physical time `t_target_s`; lands exactly on it when reached.
  virtual StepStats Step(DemState* s, double t_target_s) = 0;
  virtual std::string name() const = 0;
  // Converts the state's velocities to physical m/s (for frames and diagnostics).
  virtual double VelocityToPhysical(const DemState& s) const = 0;
  // Cumulative linear-solver figures (the implicit step's stale-factor CG; empty for the explicit one).
  virtual LinearSolverStats solver_stats() const { return {}; }
};

struct IntegratorContext {
  const std::vector<Material>* materials = nullptr;
  const SimulationOptions* options = nullptr;
  const ReducedTimeMap* time_map = nullptr;
  std::int32_t reference_material = 0;
  Network* network = nullptr;
};

std::unique_ptr<Integrator> MakeIntegrator(const IntegratorContext& context);

// Masses and moments of inertia (solid spheres, 2/5 m r^2) from radii and material densities.
void ParticleMasses(const DemState& s, const std::vector<Material>& materials, std::vector<double>* mass,
                    std::vector<double>* inertia);

}  // namespace tomosinter::dem
