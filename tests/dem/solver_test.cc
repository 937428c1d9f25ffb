// The implicit step's stale-factor preconditioned CG (dem/linear_solver.h ViscousFactorCache) on a
// free jittered block above the direct-solve range: residuals checked independently against the
// assembled sparse (R + K), solutions against an independent direct solve for every ordering, reuse
// of a stale factor after K changed, the cost-model refactorisation triggers, reuse of the symbolic
// analysis, and bit-identical repeat solves.
#include <gtest/gtest.h>

#include <Eigen/SparseCholesky>

#include <cmath>
#include <memory>
#include <random>

#include "core/units.h"
#include "dem/integrators.h"
#include "tests/dem/test_util.h"

namespace tomosinter::dem {
namespace {

constexpr double kCgTolerance = 1e-10;  // SimulationOptions default
constexpr int kMaxIterations = 5000;

struct System {
  std::vector<Material> mats{MaterialPreset("copper")};
  SimulationOptions opt;
  DemState s;
  std::unique_ptr<Network> net;
  std::vector<double> reg_m, reg_i;
  std::vector<char> fixed;
  Eigen::MatrixXd rhs;

  // 7 x 6 x 6 = 252 particles (> kDirectSolveMaxParticles), no particle held: the rigid and rolling
  // modes are fixed only by the pseudo-inertia eps = 1e-6 (SimulationOptions default).
  explicit System(double jitter, unsigned seed) {
    const Scene sc = testing::CubicBlock(7, 6, 6, 5e-6, 0.1, 0.1, jitter, seed, mats[0]);
    s = FromParticleSet(sc.particles);
    net = std::make_unique<Network>(mats, opt);
    net->SeedContacts(&s);
    Regularise(1e-6);
  }
  void Regularise(double eps) {
    net->Evaluate(&s, {1.0}, 0.0, {});
    std::vector<double> mass, inertia;
    ParticleMasses(s, mats, &mass, &inertia);
    std::vector<Mat6> blocks;
    net->DiagonalBlocks(&blocks);
    double tr_k = 0.0, tr_m = 0.0;
    for (std::int64_t p = 0; p < s.size(); ++p) {
      tr_k += blocks[p].trace();
      tr_m += 3.0 * (mass[p] + inertia[p]);
    }
    reg_m.resize(s.size());
    reg_i.resize(s.size());
    for (std::int64_t p = 0; p < s.size(); ++p) {
      reg_m[p] = eps * tr_k / tr_m * mass[p];
      reg_i[p] = eps * tr_k / tr_m * inertia[p];
    }
    fixed.assign(s.size(), 0);
    Eigen::VectorXd b;
    net->StaticForce(&b);
    rhs = b;
  }
  // ||A x - b|| / ||b|| with A assembled independently of the matrix-free product.
  double Residual(const Eigen::MatrixXd& x) const {
    Eigen::SparseMatrix<double> a;
    net->AssembleSparse(reg_m, reg_i, fixed, &a);
    Eigen::VectorXd b = rhs.col(0);
    for (std::int64_t p = 0; p < s.size(); ++p)
      if (fixed[p]) b.segment<6>(6 * p).setZero();
    return (a * x.col(0) - b).norm() / b.norm();
  }
  // The direct solution of the assembled system (Eigen's simplicial LDL^T, independent of the cache).
  Eigen::VectorXd Direct() const {
    Eigen::SparseMatrix<double> a;
    net->AssembleSparse(reg_m, reg_i, fixed, &a);
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(a);
    Eigen::VectorXd b = rhs.col(0);
    for (std::int64_t p = 0; p < s.size(); ++p)
      if (fixed[p]) b.segment<6>(6 * p).setZero();
    return ldlt.solve(b);
  }
  int Solve(ViscousFactorCache* cache, Eigen::MatrixXd* x) const {
    double res = 0.0;
    const int it = SolveViscousNetwork(*net, reg_m, reg_i, fixed, rhs, kCgTolerance, kMaxIterations, x, &res, cache);
    EXPECT_LE(res, kCgTolerance);
    return it;
  }
};

TEST(DemSolver, StaleFactorIsReusedAfterTheNetworkChanged) {
  System sys(0.02, 3);
  ASSERT_GT(sys.s.size(), kDirectSolveMaxParticles);
  ViscousFactorCache cache;
  Eigen::MatrixXd x = Eigen::MatrixXd::Zero(sys.rhs.rows(), 1);
  const int it0 = sys.Solve(&cache, &x);
  EXPECT_EQ(cache.stats.factorisations, 1);
  EXPECT_LE(it0, 3);  // a fresh factor: CG only polishes round-off
  EXPECT_LT(sys.Residual(x), 10 * kCgTolerance);
  // Move every particle by up to 1e-3 R (overlaps 0.1 R change by ~2 %, about what one step's force
  // change bound allows; K, b and the regulariser change): the old factor still serves.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (Vec3& p : sys.s.position_m) p += 1e-3 * 5e-6 * Vec3(u(rng), u(rng), u(rng));
  sys.Regularise(1e-6);
  const int it1 = sys.Solve(&cache, &x);
  EXPECT_EQ(cache.stats.factorisations, 1);  // the stale solve cost less than a factorisation
  EXPECT_GT(it1, 0);
  EXPECT_LT(sys.Residual(x), 10 * kCgTolerance);
  // Block-Jacobi CG on the same system (no cache) needs far more iterations: the point of the factor.
  Eigen::MatrixXd y = Eigen::MatrixXd::Zero(sys.rhs.rows(), 1);
  EXPECT_GT(sys.Solve(nullptr, &y), 10 * it1);
  EXPECT_LT(sys.Residual(y), 10 * kCgTolerance);
}

TEST(DemSolver, RefactorisesByCostModelOrNewFixedSet) {
  System sys(0.02, 5);
  ViscousFactorCache cache;
  Eigen::MatrixXd x = Eigen::MatrixXd::Zero(sys.rhs.rows(), 1);
  sys.Solve(&cache, &x);
  sys.Solve(&cache, &x);  // a cheap stale solve: no new factor
  EXPECT_EQ(cache.stats.factorisations, 1);
  EXPECT_GT(cache.stats.factor_flops, 0.0);
  EXPECT_GT(cache.stats.factor_nnz, 0.0);
  // As after a solve that cost as much as the cycle's average so far: refactorise. The pattern is
  // unchanged, so the symbolic analysis is kept.
  cache.last_solve_flops = cache.cycle_flops / static_cast<double>(cache.cycle_solves);
  sys.Solve(&cache, &x);
  EXPECT_EQ(cache.stats.factorisations, 2);
  EXPECT_EQ(cache.stats.analyses, 1);
  sys.fixed[7] = 1;  // a newly held particle: new pattern, new analysis
  x.setZero();
  sys.Solve(&cache, &x);
  EXPECT_EQ(cache.stats.factorisations, 3);
  EXPECT_EQ(cache.stats.analyses, 2);
  EXPECT_EQ(x.col(0).segment<6>(6 * 7).norm(), 0.0);
  EXPECT_LT(sys.Residual(x), 10 * kCgTolerance);
  // A regulariser 1e4 times larger: the stale factor is far off. Rent or buy: the stale iterations
  // may cost at most one factorisation, then the solve goes on with a fresh factor.
  sys.fixed[7] = 0;
  sys.Regularise(1e-2);
  x.setZero();
  sys.Solve(&cache, &x);  // fixed set changed back: fresh factor of the eps = 1e-2 system
  const std::int64_t before = cache.stats.iterations;
  ViscousFactorCache fresh;
  Eigen::MatrixXd y = Eigen::MatrixXd::Zero(sys.rhs.rows(), 1);
  const int fresh_iterations = sys.Solve(&fresh, &y);
  sys.Regularise(1e-6);
  x.setZero();
  const std::int64_t factorisations = cache.stats.factorisations;
  const int it = sys.Solve(&cache, &x);
  EXPECT_EQ(cache.stats.factorisations, factorisations + 1);  // the stale factor was given up mid-solve
  EXPECT_EQ(it, cache.stats.iterations - before);
  const double iteration_flops = 4.0 * cache.stats.factor_nnz + 2.0 * cache.stats.matrix_nnz + 12.0 * x.rows();
  EXPECT_GT(cache.stats.factor_cost, 0.0);
  EXPECT_LE(cache.stats.factor_cost, cache.stats.factor_flops);
  EXPECT_LE(it, std::ceil(cache.stats.factor_cost / iteration_flops) + fresh_iterations + 2);
  EXPECT_LT(sys.Residual(x), 10 * kCgTolerance);
}

// A new analysis after the contact graph changed keeps the fill-reducing ordering while the graph
// differs from the one it was computed for in <= kOrderingReuseEdgeShare of its edges (a step's
// contact changes), and orders anew beyond; the solution is the direct one either way.
TEST(DemSolver, OrderingIsKeptAcrossSmallGraphChanges) {
  System sys(0.02, 7);
  ViscousFactorCache cache;
  Eigen::MatrixXd x = Eigen::MatrixXd::Zero(sys.rhs.rows(), 1);
  sys.Solve(&cache, &x);
  ASSERT_EQ(cache.stats.analyses, 1);
  ASSERT_EQ(cache.stats.orderings, 1);
  const double edges = static_cast<double>(cache.kept.graph.size());
  // Move particles out of the block one by one (their contacts break) and re-seed the network.
  auto move_out = [&](int count, int first) {
    for (int k = 0; k < count; ++k) sys.s.position_m[first + k] += Vec3(0.0, 0.0, 1e-3);
    std::erase_if(sys.s.contacts, [&](const DemContact& c) {
      return (c.i >= first && c.i < first + count) || (c.j >= first && c.j < first + count);
    });
    sys.net = std::make_unique<Network>(sys.mats, sys.opt);
    sys.net->SeedContacts(&sys.s);
    sys.Regularise(1e-6);
    x.setZero();
    // As after a solve that cost as much as the cycle's average: the next solve refactorises.
    cache.last_solve_flops = cache.cycle_flops / static_cast<double>(std::max<std::int64_t>(1, cache.cycle_solves));
  };
  move_out(1, 100);  // a particle of the block's interior: ~6 of ~700 edges
  sys.Solve(&cache, &x);
  EXPECT_EQ(cache.stats.analyses, 2);
  EXPECT_EQ(cache.stats.orderings, 1);  // kept
  EXPECT_LT((x.col(0) - sys.Direct()).norm() / sys.Direct().norm(), 1e6 * kCgTolerance);
  EXPECT_LT(sys.Residual(x), 10 * kCgTolerance);
  move_out(static_cast<int>(std::ceil(kOrderingReuseEdgeShare * edges)), 150);  // > 2 % of the edges
  sys.Solve(&cache, &x);
  EXPECT_EQ(cache.stats.analyses, 3);
  EXPECT_EQ(cache.stats.orderings, 2);  // ordered anew
  EXPECT_LT((x.col(0) - sys.Direct()).norm() / sys.Direct().norm(), 1e6 * kCgTolerance);
}

// The cost model's factorisation speed-up: the two measured scenes it was fitted to (flops per stored
// entry 1,015 and 146: 6.4x and 2.4x), monotone in between, clamped to [1, 8], and 1 where the
// analysis gave no figures.
TEST(DemSolver, FactorSpeedupFollowsTheSupernodeWidth) {
  EXPECT_NEAR(FactorSpeedup(1015.0 * 2.58e7, 2.58e7), 6.4, 0.05);
  EXPECT_NEAR(FactorSpeedup(146.0 * 2.8e6, 2.8e6), 2.4, 0.05);
  double prev = 0.0;
  for (double w : {1.0, 10.0, 25.0, 100.0, 400.0, 1000.0, 1600.0, 1e4, 1e6}) {
    const double r = FactorSpeedup(w * 1e6, 1e6);
    EXPECT_GE(r, 1.0);
    EXPECT_LE(r, 8.0);
    EXPECT_GE(r, prev) << w;
    prev = r;
  }
  EXPECT_EQ(FactorSpeedup(1e6, 1e6), 1.0);
  EXPECT_EQ(FactorSpeedup(1e12, 1e6), 8.0);
  EXPECT_EQ(FactorSpeedup(0.0, 1e6), 1.0);
  EXPECT_EQ(FactorSpeedup(1e9, 0.0), 1.0);
  EXPECT_EQ(FactorSpeedup(std::nan(""), 1e6), 1.0);
}

// Every ordering gives the direct solution to what the CG tolerance allows: |dx|/|x| <= cond(A) tol
// with cond(A) <= 1/eps (eps = 1e-6, the pseudo-inertia that bounds the smallest eigenvalue).
TEST(DemSolver, EveryOrderingMatchesTheDirectSolve) {
  System sys(0.02, 13);
  const Eigen::VectorXd direct = sys.Direct();
  for (FactorOrdering o : {FactorOrdering::kAuto, FactorOrdering::kAmd, FactorOrdering::kMetis, FactorOrdering::kNesdis}) {
    ViscousFactorCache cache;
    cache.ordering = o;
    Eigen::MatrixXd x = Eigen::MatrixXd::Zero(sys.rhs.rows(), 1);
    sys.Solve(&cache, &x);
    EXPECT_LT((x.col(0) - direct).norm() / direct.norm(), 1e6 * kCgTolerance) << static_cast<int>(o);
    EXPECT_LT(sys.Residual(x), 10 * kCgTolerance);
  }
}

TEST(DemSolver, RepeatSolvesAreBitIdentical) {
  System a(0.03, 9), b(0.03, 9);
  ViscousFactorCache ca, cb;
  Eigen::MatrixXd xa = Eigen::MatrixXd::Zero(a.rhs.rows(), 1), xb = xa;
  for (int k = 0; k < 2; ++k) {
    a.Solve(&ca, &xa);
    b.Solve(&cb, &xb);
    a.rhs *= 1.1;
    b.rhs *= 1.1;
  }
  EXPECT_EQ((xa - xb).cwiseAbs().maxCoeff(), 0.0);
}

}  // namespace
}  // namespace tomosinter::dem
