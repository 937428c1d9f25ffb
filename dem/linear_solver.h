// The linear solver of the implicit step (PHYSICS.md "Time integration", docs/dem.md "Integrators"):
// (R + K) u = b with R the pseudo-inertia (6 unknowns per particle, fixed particles held at 0).
//
// Up to kDirectSolveMaxParticles the system is factorised every solve (sparse LDL^T, exact and
// deterministic). Above, CG warm-started from *u and preconditioned by a sparse Cholesky factor of
// (R + K) kept from an earlier solve (ViscousFactorCache): K changes slowly between steps, and the
// factor holds the rigid and rolling near-null modes that only R fixes, which a 6x6 block-Jacobi
// preconditioner cannot (1,000-1,700 iterations a step at 1,000-5,000 particles, docs/performance.md).
//
// The factor is CHOLMOD's supernodal LL^T when the build found SuiteSparse (TOMOSINTER_HAVE_CHOLMOD),
// with a fill-reducing ordering computed on the particle graph (N x N, 36 times fewer entries than
// the matrix) and expanded to the 6 unknowns of each particle; else Eigen's simplicial LDL^T (AMD).
//
// When to refactorise is a cost model in floating-point operations (deterministic, no timings):
// the factorisation costs F / r (F: CHOLMOD's flop count of the symbolic analysis; r: how much faster
// its dense supernodal BLAS-3 runs than the memory-bound triangular solves, FactorSpeedup), a CG
// iteration C = 4 nnz(L) + 2 nnz(A) + 12 n (two triangular solves, the product, the vector updates). Over a
// cycle of m solves after a factorisation the average cost per solve is (F / r + sum_k it_k C) / m; its
// minimum over m is where the marginal solve costs as much as the average (a solve's iterations grow
// with the factor's staleness), so the factor is rebuilt before a solve when the previous solve cost
// at least the cycle's average so far. Within a solve the stale factor is dropped once that solve's
// iterations have cost as much as a factorisation (rent-or-buy: at most twice the better choice's
// cost), and the solve goes on from its current iterate with a fresh factor. The size or the fixed set
// changing forces a fresh factor. A run resumed from a checkpoint starts with a fresh factor, so it
// agrees with the uninterrupted run to the CG tolerance, not bit for bit (above the direct range).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "dem/network.h"

namespace tomosinter::dem {

// Up to this many particles the implicit step factorises the viscous network every step (sparse
// LDL^T, exact and deterministic); above, CG preconditioned by a factor kept across steps.
inline constexpr std::int64_t kDirectSolveMaxParticles = 200;

// Fill-reducing ordering of the factor (CHOLMOD only; Eigen's simplicial factor always uses AMD).
// kAuto tries AMD, METIS and CHOLMOD's nested dissection on the particle graph and keeps the one
// with the fewest factorisation flops.
enum class FactorOrdering { kAuto, kAmd, kMetis, kNesdis };

// Cumulative figures of a cache's solves (bench/dem/dem_bench.cc prints them). The times are wall
// seconds, for reporting only: no decision depends on them.
struct LinearSolverStats {
  std::int64_t solves = 0, iterations = 0, factorisations = 0, analyses = 0;
  std::int64_t orderings = 0;   // analyses that computed a fill-reducing ordering (the rest reused one)
  double assemble_s = 0.0;      // sparse (R + K) assembly for the factorisations
  double analyse_s = 0.0;       // ordering + symbolic analysis
  double factorise_s = 0.0;     // numeric factorisations
  double precondition_s = 0.0;  // triangular solves with the factor
  double apply_s = 0.0;         // matrix-free products (R + K) x
  double factor_nnz = 0.0, factor_flops = 0.0, matrix_nnz = 0.0;  // of the latest factorisation
  double factor_cost = 0.0;  // its cost in the model: factor_flops / FactorSpeedup (CHOLMOD), else factor_flops
};

// A sparse Cholesky factor of (R + K) from an earlier solve, used as the CG preconditioner of later
// solves, and the state of the refactorisation cost model (see the file comment).
struct ViscousFactorCache {
  ViscousFactorCache();
  ~ViscousFactorCache();
  struct Factor;
  std::unique_ptr<Factor> factor;  // null until the first factorisation
  std::vector<char> fixed;         // the fixed set the factor was built with
  FactorOrdering ordering = FactorOrdering::kAuto;
  double cycle_flops = 0.0;        // F + CG flops of the solves since the latest factorisation
  std::int64_t cycle_solves = 0;   // solves since the latest factorisation
  double last_solve_flops = 0.0;   // CG flops of the latest solve
  // The fill-reducing ordering kept across analyses (CHOLMOD): computing it (AMD/METIS/NESDIS on the
  // particle graph) is most of an analysis, and a step's contact changes move few edges. It is
  // reused while the graph differs from the one it was computed for in at most
  // kOrderingReuseEdgeShare of that graph's edges, the fixed set is the same, and the factor it gives
  // holds at most kOrderingReuseFill x the entries of its first one; else a new one is computed.
  struct KeptOrdering {
    std::vector<std::pair<std::int64_t, std::int64_t>> graph;
    std::vector<char> fixed;
    std::vector<int> perm6;  // the permutation of the 6 N unknowns
    double nnz = 0.0;        // nnz(L) when it was computed
  };
  KeptOrdering kept;
  LinearSolverStats stats;
};
inline constexpr double kOrderingReuseEdgeShare = 0.02;
inline constexpr double kOrderingReuseFill = 1.1;

// r of the cost model: the speed of a factorisation's flops over a triangular solve's. The solves
// stream L once per flop pair and run at memory speed; the factorisation's flops are dense updates
// of supernodes whose width grows with the flops per stored entry w = F / nnz(L), and its speed with
// the width. r = clamp(sqrt(w / 25), 1, 8), fitted to two measured scenes (docs/performance.md
// "Linear solver"): the copper packing, w = 1,015, measured r = 6.4 (19.4 GFlop/s against 3.0);
// the k = 20 inverse opal, w = 146, measured 2.4. A fixed function of the symbolic analysis, so
// the refactorisation decisions and the trajectory stay bit-identical from run to run.
double FactorSpeedup(double factor_flops, double factor_nnz);

// Solves (R + K) X = B for every column of B with `fixed` particles held at 0: one sparse LDL^T
// for all columns in the direct range, else CG per non-zero column warm-started from *x, with the
// stale-factor preconditioner when `cache` is given and SolveBlockJacobiCG otherwise. Returns the
// CG iterations (1 for the direct solve); *residual is the largest relative one.
int SolveViscousNetwork(const Network& network, const std::vector<double>& reg_mass,
                        const std::vector<double>& reg_inertia, const std::vector<char>& fixed,
                        const Eigen::MatrixXd& rhs, double tolerance, int max_iterations,
                        Eigen::MatrixXd* x, double* residual, ViscousFactorCache* cache = nullptr);

// The size of the factor the stale-factor CG would build for this system, from the symbolic analysis
// alone (no numeric factorisation; bench figures for N where factorising is out of reach): stored
// entries of L and flops of one factorisation (CHOLMOD); NaN without CHOLMOD.
struct FactorEstimate {
  double nnz = 0.0, flops = 0.0, analyse_s = 0.0;
};
FactorEstimate EstimateFactor(const Network& network, const std::vector<double>& reg_mass,
                              const std::vector<double>& reg_inertia, const std::vector<char>& fixed,
                              FactorOrdering ordering);

// Preconditioned CG for (R + K) u = rhs with block-Jacobi preconditioner; `fixed` particles held at 0.
// Returns iterations; throws NumericalError when not converged within max_iterations.
int SolveBlockJacobiCG(const Network& network, const std::vector<double>& reg_mass,
                       const std::vector<double>& reg_inertia, const std::vector<char>& fixed,
                       const Eigen::VectorXd& rhs, double tolerance, int max_iterations,
                       Eigen::VectorXd* u, double* residual);

}  // namespace tomosinter::dem
