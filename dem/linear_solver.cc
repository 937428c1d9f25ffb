#include "dem/linear_solver.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include <Eigen/SparseCholesky>

#include "core/error.h"

#ifdef TOMOSINTER_HAVE_CHOLMOD
#include <cholmod.h>
#include <dlfcn.h>
#include <omp.h>
#endif

namespace tomosinter::dem {

namespace {

using SparseMatrix = Eigen::SparseMatrix<double>;

class Stopwatch {
 public:
  explicit Stopwatch(double* total) : total_(total), t0_(std::chrono::steady_clock::now()) {}
  ~Stopwatch() { *total_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }
  Stopwatch(const Stopwatch&) = delete;
  Stopwatch& operator=(const Stopwatch&) = delete;

 private:
  double* total_;
  std::chrono::steady_clock::time_point t0_;
};

// y = (R + K) x with fixed particles' rows zeroed.
void ApplyRegularised(const Network& net, const std::vector<double>& reg_m, const std::vector<double>& reg_i,
                      const std::vector<char>& fixed, const Eigen::VectorXd& x, Eigen::VectorXd* y) {
  const std::int64_t n = net.num_particles();
  net.Multiply(x, y);
#pragma omp parallel for schedule(static) if (n > kParallelMin)
  for (std::int64_t p = 0; p < n; ++p) {
    y->segment<3>(6 * p) += reg_m[p] * x.segment<3>(6 * p);
    y->segment<3>(6 * p + 3) += reg_i[p] * x.segment<3>(6 * p + 3);
    if (fixed[p]) y->segment<6>(6 * p).setZero();
  }
}

void MaskFixed(const std::vector<char>& fixed, Eigen::VectorXd* x) {
  for (std::size_t p = 0; p < fixed.size(); ++p)
    if (fixed[p]) x->segment<6>(6 * p).setZero();
}

// rhs = rhs0 and *u with the fixed particles' entries zeroed; returns ||rhs|| (0: *u = 0, *residual = 0).
double MaskedProblem(const std::vector<char>& fixed, const Eigen::VectorXd& rhs0, Eigen::VectorXd* rhs,
                     Eigen::VectorXd* u, double* residual) {
  *rhs = rhs0;
  MaskFixed(fixed, rhs);
  MaskFixed(fixed, u);
  const double b_norm = std::sqrt(DeterministicDot(*rhs, *rhs));
  if (b_norm == 0.0) {
    u->setZero();
    *residual = 0.0;
  }
  return b_norm;
}

// Preconditioned CG on a masked right-hand side from the masked start *u; stops at max_it without
// throwing. Returns iterations; *rel is the final relative residual, *converged whether it met tol.
template <typename Apply, typename Precondition>
int PreconditionedCG(const Apply& apply, const Precondition& precondition, const Eigen::VectorXd& rhs,
                     double b_norm, double tol, int max_it, Eigen::VectorXd* u, double* rel, bool* converged) {
  Eigen::VectorXd r, z, p, ap;
  apply(*u, &ap);
  r = rhs - ap;
  precondition(r, &z);
  p = z;
  double rz = DeterministicDot(r, z);
  double r_norm = std::sqrt(DeterministicDot(r, r));
  int it = 0;
  while (r_norm > tol * b_norm && it < max_it) {
    apply(p, &ap);
    const double pap = DeterministicDot(p, ap);
    if (!(pap > 0.0))
      throw NumericalError("implicit step: CG met a non-positive curvature p^T A p = " +
                           internal::ToString(pap) + " (singular viscous network)");
    const double alpha = rz / pap;
    *u += alpha * p;
    r -= alpha * ap;
    precondition(r, &z);
    const double rz_new = DeterministicDot(r, z);
    p = z + (rz_new / rz) * p;
    rz = rz_new;
    r_norm = std::sqrt(DeterministicDot(r, r));
    ++it;
  }
  *rel = r_norm / b_norm;
  *converged = r_norm <= tol * b_norm;
  return it;
}

[[noreturn]] void ThrowNotConverged(int max_it, double rel, double tol) {
  throw NumericalError("implicit step: CG did not converge in " + std::to_string(max_it) +
                       " iterations (relative residual " + internal::ToString(rel) + " > cg_tolerance " +
                       internal::ToString(tol) + ")");
}

[[noreturn]] void ThrowFactorFailed(const std::string& why) {
  throw NumericalError("implicit step: sparse Cholesky factorisation of the viscous network failed (" + why + ")");
}

// The particle graph of the assembled matrix: the pairs (i < j) of contacts between free particles,
// sorted and unique. With the fixed set it determines the matrix's sparsity pattern exactly.
std::vector<std::pair<std::int64_t, std::int64_t>> ParticleGraph(const Network& net, const std::vector<char>& fixed) {
  std::vector<std::pair<std::int64_t, std::int64_t>> pairs;
  pairs.reserve(net.terms().size());
  for (const ContactTerm& t : net.terms())
    if (t.j >= 0 && !fixed[t.i] && !fixed[t.j]) pairs.emplace_back(std::min(t.i, t.j), std::max(t.i, t.j));
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  return pairs;
}

}  // namespace

#ifdef TOMOSINTER_HAVE_CHOLMOD
// Sets the thread count of OpenBLAS when that is the BLAS CHOLMOD runs on (Debian's alternatives pick
// libopenblas for libblas.so.3 when installed; the symbol is looked up at run time, so the build
// needs no OpenBLAS and other BLAS are left alone). The supernodal factorisation is BLAS-3 and
// gains from the threads; the triangular solves are BLAS-2 on small supernodes and run on one thread
// (OpenBLAS's threads spin in sched_yield between calls, which costs more than they save there).
void SetBlasThreads(int n) {
  using SetThreads = void (*)(int);
  static const SetThreads set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (set != nullptr) set(n);
}
#endif

// The factor with its symbolic analysis; the analysis is kept while the particle graph and the
// fixed set (hence the sparsity pattern) stay the same.
struct ViscousFactorCache::Factor {
  std::vector<std::pair<std::int64_t, std::int64_t>> graph;  // of the analysis
  std::vector<char> fixed;                                   // of the analysis
  Eigen::Index n = 0;
  double nnz = 0.0, flops = 0.0;  // stored entries of L, flops of one factorisation
  double cost = 0.0;              // one factorisation in triangular-solve flops (FactorCost)
#ifdef TOMOSINTER_HAVE_CHOLMOD
  cholmod_common common{};
  cholmod_factor* l = nullptr;
  cholmod_dense *x = nullptr, *y = nullptr, *e = nullptr;  // cholmod_solve2 workspace
  std::vector<int> perm6;  // the ordering of the analysis
  Factor() {
    cholmod_start(&common);
    common.supernodal = CHOLMOD_SUPERNODAL;
    common.print = 0;
  }
  ~Factor() {
    FreeFactor();
    cholmod_free_dense(&x, &common);
    cholmod_free_dense(&y, &common);
    cholmod_free_dense(&e, &common);
    cholmod_finish(&common);
  }
  void FreeFactor() {
    if (l != nullptr) cholmod_free_factor(&l, &common);
  }
  // A CHOLMOD view of a symmetric compressed column matrix of which the lower triangle is used (a
  // pattern when x is null).
  static cholmod_sparse LowerView(std::size_t n, std::size_t nnz, const int* p, const int* i, const double* x) {
    cholmod_sparse v{};
    v.nrow = v.ncol = n;
    v.nzmax = nnz;
    v.p = const_cast<int*>(p);
    v.i = const_cast<int*>(i);
    v.x = const_cast<double*>(x);
    v.stype = -1;
    v.itype = CHOLMOD_INT;
    v.xtype = x != nullptr ? CHOLMOD_REAL : CHOLMOD_PATTERN;
    v.dtype = CHOLMOD_DOUBLE;
    v.sorted = 1;
    v.packed = 1;
    return v;
  }
  static cholmod_sparse View(const SparseMatrix& a) {  // a: full, compressed, column-major
    return LowerView(static_cast<std::size_t>(a.rows()), static_cast<std::size_t>(a.nonZeros()), a.outerIndexPtr(),
                     a.innerIndexPtr(), a.valuePtr());
  }
  // Fill-reducing ordering of the particle graph (N x N pattern, lower triangle), expanded to the six
  // unknowns of every particle (their block is dense, so a block ordering loses nothing).
  std::vector<int> BlockOrdering(std::int64_t num_particles, FactorOrdering ordering) {
    std::vector<int> col(num_particles + 1, 0), row;
    for (std::int64_t p = 0; p < num_particles; ++p) ++col[p + 1];  // the diagonal
    for (const auto& [i, j] : graph) ++col[i + 1];                  // (j, i) in column i
    for (std::int64_t p = 0; p < num_particles; ++p) col[p + 1] += col[p];
    row.resize(col[num_particles]);
    std::vector<int> fill(col.begin(), col.end() - 1);
    for (std::int64_t p = 0; p < num_particles; ++p) row[fill[p]++] = static_cast<int>(p);
    for (const auto& [i, j] : graph) row[fill[i]++] = static_cast<int>(j);  // graph sorted: rows ascend
    cholmod_sparse g = LowerView(static_cast<std::size_t>(num_particles), row.size(), col.data(), row.data(), nullptr);
    switch (ordering) {
      case FactorOrdering::kAmd: common.nmethods = 1; common.method[0].ordering = CHOLMOD_AMD; break;
      case FactorOrdering::kMetis: common.nmethods = 1; common.method[0].ordering = CHOLMOD_METIS; break;
      case FactorOrdering::kNesdis: common.nmethods = 1; common.method[0].ordering = CHOLMOD_NESDIS; break;
      case FactorOrdering::kAuto:
        common.nmethods = 3;
        common.method[0].ordering = CHOLMOD_AMD;
        common.method[1].ordering = CHOLMOD_METIS;
        common.method[2].ordering = CHOLMOD_NESDIS;
        break;
    }
    common.postorder = 1;
    cholmod_factor* symbolic = cholmod_analyze(&g, &common);
    if (symbolic == nullptr) ThrowFactorFailed("ordering of the particle graph, CHOLMOD status " + std::to_string(common.status));
    const int* perm = static_cast<const int*>(symbolic->Perm);
    std::vector<int> perm6(6 * num_particles);
    for (std::int64_t k = 0; k < num_particles; ++k)
      for (int r = 0; r < 6; ++r) perm6[6 * k + r] = 6 * perm[k] + r;
    cholmod_free_factor(&symbolic, &common);
    return perm6;
  }
  // With `given` (a kept ordering of the 6 N unknowns), only the symbolic factorisation is done.
  void Analyse(const SparseMatrix& a, FactorOrdering ordering, const std::vector<int>* given = nullptr) {
    FreeFactor();
    perm6 = given != nullptr ? *given : BlockOrdering(a.rows() / 6, ordering);
    cholmod_sparse v = View(a);
    common.nmethods = 1;
    common.method[0].ordering = CHOLMOD_GIVEN;
    l = cholmod_analyze_p(&v, perm6.data(), nullptr, 0, &common);
    if (l == nullptr) ThrowFactorFailed("symbolic analysis, CHOLMOD status " + std::to_string(common.status));
    flops = common.fl;
    nnz = static_cast<double>(l->is_super ? l->xsize : l->nzmax);
  }
  void Factorise(const SparseMatrix& a) {
    cholmod_sparse v = View(a);
    SetBlasThreads(omp_get_max_threads());
    const int ok = cholmod_factorize(&v, l, &common);
    SetBlasThreads(1);
    if (!ok || common.status != CHOLMOD_OK || l->minor < l->n)
      ThrowFactorFailed(common.status == CHOLMOD_OUT_OF_MEMORY ? std::string("out of memory for nnz(L) = ") +
                                                                     internal::ToString(nnz)
                                                               : "CHOLMOD status " + std::to_string(common.status) +
                                                                     ", not positive definite at column " +
                                                                     std::to_string(l->minor));
  }
  void Solve(const Eigen::VectorXd& r, Eigen::VectorXd* z) {
    cholmod_dense b{};
    b.nrow = b.nzmax = b.d = static_cast<std::size_t>(r.size());
    b.ncol = 1;
    b.x = const_cast<double*>(r.data());
    b.xtype = CHOLMOD_REAL;
    b.dtype = CHOLMOD_DOUBLE;
    if (!cholmod_solve2(CHOLMOD_A, l, &b, nullptr, &x, nullptr, &y, &e, &common))
      ThrowFactorFailed("triangular solve, CHOLMOD status " + std::to_string(common.status));
    *z = Eigen::Map<const Eigen::VectorXd>(static_cast<const double*>(x->x), r.size());
  }
#else
  Eigen::SimplicialLDLT<SparseMatrix> ldlt;
  std::vector<int> perm6;  // (Eigen orders by itself: no ordering to keep)
  void Analyse(const SparseMatrix& a, FactorOrdering, const std::vector<int>* = nullptr) {
    ldlt.analyzePattern(a);
    flops = 0.0;
    nnz = 0.0;
  }
  void Factorise(const SparseMatrix& a) {
    ldlt.factorize(a);
    if (ldlt.info() != Eigen::Success) ThrowFactorFailed("Eigen simplicial LDL^T");
    if (flops == 0.0) {  // sum over columns of nnz(L_j)^2: the flops of a left-looking LDL^T
      const SparseMatrix& lm = ldlt.matrixL().nestedExpression();
      for (Eigen::Index j = 0; j < lm.outerSize(); ++j) {
        const double c = static_cast<double>(lm.outerIndexPtr()[j + 1] - lm.outerIndexPtr()[j]) + 1.0;
        flops += c * c;
      }
      nnz = static_cast<double>(lm.nonZeros() + lm.rows());
    }
  }
  void Solve(const Eigen::VectorXd& r, Eigen::VectorXd* z) { *z = ldlt.solve(r); }
#endif
};
ViscousFactorCache::ViscousFactorCache() = default;
ViscousFactorCache::~ViscousFactorCache() = default;

namespace {

// The factorisation's cost in triangular-solve flops (the cost model's unit). Eigen's simplicial
// factor has no dense supernodes: its flops cost what the solves' do.
double FactorCost(const ViscousFactorCache::Factor& f) {
#ifdef TOMOSINTER_HAVE_CHOLMOD
  return f.flops / FactorSpeedup(f.flops, f.nnz);
#else
  return f.flops;
#endif
}

// Factorises (R + K) into cache->factor, reusing the symbolic analysis when the pattern is unchanged;
// starts a new cost-model cycle. Returns the flops of one CG iteration with this factor.
double Refactorise(const Network& net, const std::vector<double>& reg_m, const std::vector<double>& reg_i,
                   const std::vector<char>& fixed, ViscousFactorCache* cache) {
  LinearSolverStats& st = cache->stats;
  SparseMatrix a;
  {
    Stopwatch w(&st.assemble_s);
    net.AssembleSparse(reg_m, reg_i, fixed, &a);
  }
  auto graph = ParticleGraph(net, fixed);
  if (cache->factor == nullptr || cache->factor->n != a.rows() || cache->factor->graph != graph ||
      cache->factor->fixed != fixed) {
    Stopwatch w(&st.analyse_s);
    cache->factor.reset();  // free the old factor before the new one is built
    cache->factor = std::make_unique<ViscousFactorCache::Factor>();
    cache->factor->graph = std::move(graph);
    cache->factor->fixed = fixed;
    cache->factor->n = a.rows();
    ViscousFactorCache::KeptOrdering& kept = cache->kept;
    bool reuse = false;
#ifdef TOMOSINTER_HAVE_CHOLMOD
    if (kept.perm6.size() == static_cast<std::size_t>(a.rows()) && kept.fixed == fixed) {
      std::size_t differ = 0;  // edges in one graph and not the other (both sorted)
      auto p = kept.graph.begin(), q = cache->factor->graph.begin();
      while (p != kept.graph.end() || q != cache->factor->graph.end()) {
        if (q == cache->factor->graph.end() || (p != kept.graph.end() && *p < *q)) ++differ, ++p;
        else if (p == kept.graph.end() || *q < *p) ++differ, ++q;
        else ++p, ++q;
      }
      reuse = static_cast<double>(differ) <= kOrderingReuseEdgeShare * static_cast<double>(kept.graph.size());
    }
#endif
    if (reuse) {
      cache->factor->Analyse(a, cache->ordering, &kept.perm6);
      reuse = cache->factor->nnz <= kOrderingReuseFill * kept.nnz;  // the fill drifted: order anew
    }
    if (!reuse) {
      cache->factor->Analyse(a, cache->ordering);
      ++st.orderings;
      kept.graph = cache->factor->graph;
      kept.fixed = fixed;
      kept.perm6 = cache->factor->perm6;
      kept.nnz = cache->factor->nnz;
    }
    ++st.analyses;
  }
  {
    Stopwatch w(&st.factorise_s);
    cache->factor->Factorise(a);
  }
  cache->fixed = fixed;
  ++st.factorisations;
  st.factor_nnz = cache->factor->nnz;
  st.factor_flops = cache->factor->flops;
  cache->factor->cost = st.factor_cost = FactorCost(*cache->factor);
  st.matrix_nnz = static_cast<double>(a.nonZeros());
  cache->cycle_flops = cache->factor->cost;
  cache->cycle_solves = 0;
  return 4.0 * cache->factor->nnz + 2.0 * st.matrix_nnz + 12.0 * static_cast<double>(a.rows());
}

// CG preconditioned by the cached (possibly stale) factor; see linear_solver.h for the policy.
int SolveStaleFactorCG(const Network& net, const std::vector<double>& reg_m, const std::vector<double>& reg_i,
                       const std::vector<char>& fixed, const Eigen::VectorXd& rhs0, double tol, int max_it,
                       ViscousFactorCache* cache, Eigen::VectorXd* u, double* residual) {
  Eigen::VectorXd rhs;
  const double b_norm = MaskedProblem(fixed, rhs0, &rhs, u, residual);
  if (b_norm == 0.0) return 0;
  LinearSolverStats& st = cache->stats;
  auto apply = [&](const Eigen::VectorXd& x, Eigen::VectorXd* y) {
    Stopwatch w(&st.apply_s);
    ApplyRegularised(net, reg_m, reg_i, fixed, x, y);
  };
  auto precondition = [&](const Eigen::VectorXd& r, Eigen::VectorXd* z) {
    Stopwatch w(&st.precondition_s);
    cache->factor->Solve(r, z);
  };
  // The marginal solve of the cycle cost at least its average: a new cycle is cheaper on average.
  const bool stale_too_dear = cache->cycle_solves > 0 &&
                              cache->last_solve_flops * static_cast<double>(cache->cycle_solves) >= cache->cycle_flops;
  bool fresh = cache->factor == nullptr || cache->factor->n != rhs.size() || cache->fixed != fixed || stale_too_dear;
  double iteration_flops = 0.0;
  if (fresh) {
    iteration_flops = Refactorise(net, reg_m, reg_i, fixed, cache);
  } else {
    iteration_flops = 4.0 * cache->factor->nnz + 2.0 * st.matrix_nnz + 12.0 * static_cast<double>(rhs.size());
  }
  // Rent or buy: a stale-factor solve may spend at most one factorisation's flops before the factor
  // is rebuilt.
  const int stale_cap = static_cast<int>(std::min<double>(max_it, std::max(1.0, std::ceil(cache->factor->cost / iteration_flops))));
  bool converged = false;
  int it = PreconditionedCG(apply, precondition, rhs, b_norm, tol, fresh ? max_it : stale_cap, u, residual, &converged);
  int last = it;
  if (!converged && !fresh && it < max_it) {  // the stale factor no longer fits: refactorise, go on from *u
    iteration_flops = Refactorise(net, reg_m, reg_i, fixed, cache);
    last = PreconditionedCG(apply, precondition, rhs, b_norm, tol, max_it - it, u, residual, &converged);
    it += last;
  }
  st.iterations += it;
  ++st.solves;
  if (!converged) ThrowNotConverged(max_it, *residual, tol);
  cache->last_solve_flops = iteration_flops * last;
  cache->cycle_flops += cache->last_solve_flops;
  ++cache->cycle_solves;
  return it;
}

}  // namespace

double FactorSpeedup(double factor_flops, double factor_nnz) {
  if (!(factor_flops > 0.0 && factor_nnz > 0.0)) return 1.0;
  return std::clamp(std::sqrt(factor_flops / factor_nnz / 25.0), 1.0, 8.0);
}

int SolveViscousNetwork(const Network& net, const std::vector<double>& reg_m,
                        const std::vector<double>& reg_i, const std::vector<char>& fixed,
                        const Eigen::MatrixXd& rhs0, double tol, int max_it, Eigen::MatrixXd* x,
                        double* residual, ViscousFactorCache* cache) {
  const std::int64_t n = net.num_particles();
  *residual = 0.0;
  if (n <= kDirectSolveMaxParticles) {  // small systems: sparse LDL^T (exact, deterministic)
    Eigen::SimplicialLDLT<SparseMatrix> ldlt;
    SparseMatrix a;
    net.AssembleSparse(reg_m, reg_i, fixed, &a);
    ldlt.compute(a);
    if (ldlt.info() != Eigen::Success) ThrowFactorFailed("Eigen simplicial LDL^T");
    Eigen::MatrixXd rhs = rhs0;
    for (std::int64_t p = 0; p < n; ++p)
      if (fixed[p]) rhs.middleRows<6>(6 * p).setZero();
    *x = ldlt.solve(rhs);
    return 1;
  }
  int iterations = 0;
  for (Eigen::Index c = 0; c < rhs0.cols(); ++c) {
    Eigen::VectorXd col = x->col(c);
    double res = 0.0;
    if (rhs0.col(c).squaredNorm() > 0.0 && cache != nullptr)
      iterations += SolveStaleFactorCG(net, reg_m, reg_i, fixed, rhs0.col(c), tol, max_it, cache, &col, &res);
    else if (rhs0.col(c).squaredNorm() > 0.0)
      iterations += SolveBlockJacobiCG(net, reg_m, reg_i, fixed, rhs0.col(c), tol, max_it, &col, &res);
    else
      col.setZero();
    x->col(c) = col;
    *residual = std::max(*residual, res);
  }
  return iterations;
}

FactorEstimate EstimateFactor(const Network& net, const std::vector<double>& reg_m, const std::vector<double>& reg_i,
                              const std::vector<char>& fixed, FactorOrdering ordering) {
  FactorEstimate e;
#ifdef TOMOSINTER_HAVE_CHOLMOD
  SparseMatrix a;
  net.AssembleSparse(reg_m, reg_i, fixed, &a);
  ViscousFactorCache::Factor f;
  f.graph = ParticleGraph(net, fixed);
  {
    Stopwatch w(&e.analyse_s);
    f.Analyse(a, ordering);
  }
  e.nnz = f.nnz;
  e.flops = f.flops;
#else
  (void)net, (void)reg_m, (void)reg_i, (void)fixed, (void)ordering;
  e.nnz = e.flops = std::numeric_limits<double>::quiet_NaN();
#endif
  return e;
}

int SolveBlockJacobiCG(const Network& net, const std::vector<double>& reg_m,
                       const std::vector<double>& reg_i, const std::vector<char>& fixed,
                       const Eigen::VectorXd& rhs0, double tol, int max_it, Eigen::VectorXd* u,
                       double* residual) {
  const std::int64_t n = net.num_particles();
  std::vector<Mat6> pre;
  net.DiagonalBlocks(&pre);
#pragma omp parallel for schedule(static) if (n > kParallelMin)
  for (std::int64_t p = 0; p < n; ++p) {
    Mat6 a = pre[p];
    a.diagonal().head<3>().array() += reg_m[p];
    a.diagonal().tail<3>().array() += reg_i[p];
    pre[p] = fixed[p] ? Mat6::Zero() : Mat6(a.llt().solve(Mat6::Identity()));
  }
  auto apply = [&](const Eigen::VectorXd& x, Eigen::VectorXd* y) { ApplyRegularised(net, reg_m, reg_i, fixed, x, y); };
  auto precondition = [&](const Eigen::VectorXd& r, Eigen::VectorXd* z) {
    z->resize(r.size());
#pragma omp parallel for schedule(static) if (n > kParallelMin)
    for (std::int64_t p = 0; p < n; ++p) z->segment<6>(6 * p) = pre[p] * r.segment<6>(6 * p);
  };
  Eigen::VectorXd rhs;
  const double b_norm = MaskedProblem(fixed, rhs0, &rhs, u, residual);
  if (b_norm == 0.0) return 0;
  bool converged = false;
  const int it = PreconditionedCG(apply, precondition, rhs, b_norm, tol, max_it, u, residual, &converged);
  if (!converged) ThrowNotConverged(max_it, *residual, tol);
  return it;
}

}  // namespace tomosinter::dem
