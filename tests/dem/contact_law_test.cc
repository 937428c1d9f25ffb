// Contact kinematics and laws: signs, rigid-motion null modes, finite-difference check of the
// Jacobian (K = -d g/d u) and elastic stiffness the implicit solver assembles, Gershgorin bound.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <utility>

#include <Eigen/Eigenvalues>

#include "core/error.h"
#include "core/units.h"
#include "dem/contact_law.h"
#include "dem/integrators.h"
#include "dem/network.h"
#include "tests/dem/test_util.h"

namespace tomosinter::dem {
namespace {

constexpr double kRoundOff = 1e-12;  // relative: the operators are linear, FD is exact up to rounding

Material Copper() { return MaterialPreset("copper"); }

TEST(DemContactLaw, SignsOfKinematicsAndForces) {
  const double r = 10e-6, h = 0.1 * r;
  const ContactGeometry g = SphereSphereGeometry(Vec3::Zero(), r, Vec3(2 * r - h, 0, 0), r);
  EXPECT_NEAR(g.overlap_m, h, 1e-18);
  EXPECT_TRUE(g.normal.isApprox(Vec3::UnitX()));
  // Both arms name the same point: x_i + c_i == x_j + c_j.
  EXPECT_LT((g.arm_i_m - (Vec3(2 * r - h, 0, 0) + g.arm_j_m)).norm(), 1e-18);
  // i moving towards j: V_n > 0.
  const Vec3 v_rel = RelativeVelocity(g, Vec3(1e-9, 0, 0), Vec3::Zero(), Vec3::Zero(), Vec3::Zero());
  EXPECT_GT(NormalApproachRate(g, v_rel), 0.0);
  const Material m = Copper();
  ContactInput in;
  in.geometry = g;
  in.radius_i_m = in.radius_j_m = r;
  in.material_i = in.material_j = &m;
  in.delta_b = m.DeltaB(1273.0);
  in.equivalent_radius_m = r;
  in.neck_radius_m = std::sqrt(2 * r * h);
  const ContactLaw law = ContactLaw::Make("sintering");
  ContactResponse resp;
  law.Evaluate(in, &resp);
  // seed 001 Eq. (1): the sintering term is attractive (F_n < 0) of size (alpha/beta) pi R gamma_s.
  EXPECT_NEAR(resp.static_normal_N, -(m.alpha / m.beta) * kPi * r * m.gamma_s, 1e-15);
  const double a = in.neck_radius_m;
  EXPECT_NEAR(resp.c_n, kPi * a * a * a * a / (2 * m.beta * in.delta_b), 1e-9 * resp.c_n);
  EXPECT_NEAR(resp.c_t, m.eta * kPi * a * a * r * r / (2 * m.beta * in.delta_b), 1e-9 * resp.c_t);
  // At rest the force on i points towards j (attraction); approaching adds a repulsive viscous part.
  EXPECT_GT(ForceOnI(g, resp, Vec3::Zero()).x(), 0.0);
  const double v_free = -resp.static_normal_N / resp.c_n;  // F_n = 0
  EXPECT_NEAR(ForceOnI(g, resp, Vec3(v_free, 0, 0)).norm(), 0.0, 1e-12 * std::abs(resp.static_normal_N));
  EXPECT_LT(ForceOnI(g, resp, Vec3(2 * v_free, 0, 0)).x(), 0.0);
  // Tangential slip of i along +y: force on i along -y.
  const Vec3 v_t = RelativeVelocity(g, Vec3(0, 1e-9, 0), Vec3::Zero(), Vec3::Zero(), Vec3::Zero());
  EXPECT_LT(ForceOnI(g, ContactResponse{0.0, 0.0, resp.c_t, 0.0, false}, v_t).y(), 0.0);
  // Spinning i about +z moves its contact point along +y: the same slip.
  const Vec3 v_w = RelativeVelocity(g, Vec3::Zero(), Vec3(0, 0, 1.0), Vec3::Zero(), Vec3::Zero());
  EXPECT_GT(v_w.y(), 0.0);
}

TEST(DemContactLaw, RigidMotionsAreNullModes) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n01;
  for (int trial = 0; trial < 100; ++trial) {
    const double ri = 1e-6 * (1 + std::abs(n01(rng))), rj = 1e-6 * (1 + std::abs(n01(rng)));
    const Vec3 xi(n01(rng) * 1e-7, n01(rng) * 1e-7, 0), dir = Vec3(n01(rng), n01(rng), n01(rng)).normalized();
    const Vec3 xj = xi + (ri + rj) * 0.9 * dir;
    const ContactGeometry g = SphereSphereGeometry(xi, ri, xj, rj);
    const Vec3 v(n01(rng), n01(rng), n01(rng)), w(n01(rng), n01(rng), n01(rng));
    // Rigid motion about the origin: v_p = v + w x x_p, same w.
    const Vec3 rel = RelativeVelocity(g, v + w.cross(xi), w, v + w.cross(xj), w);
    EXPECT_LT(rel.norm(), 1e-12 * (v.norm() + w.norm() * 1e-6));
  }
}

TEST(DemContactLaw, RegistryAndPresets) {
  EXPECT_NO_THROW(ContactLaw::Make("sintering"));
  EXPECT_NO_THROW(ContactLaw::Make("radius=pair,normal=seed002_surface,tangential=none,cutoff=none"));
  EXPECT_THROW(ContactLaw::Make("sinterin"), OptionError);
  EXPECT_THROW(ContactLaw::Make("radius=pair,normal=hurtz"), OptionError);
  EXPECT_THROW(ContactLaw::Make("colour=red"), OptionError);
  // seed 002 presets override alpha: F0 = -(alpha/beta) pi R gamma_s.
  const Material m = Copper();
  ContactInput in;
  in.geometry = SphereSphereGeometry(Vec3::Zero(), 1e-6, Vec3(1.9e-6, 0, 0), 1e-6);
  in.radius_i_m = in.radius_j_m = 1e-6;
  in.material_i = in.material_j = &m;
  in.delta_b = 1.0;
  in.equivalent_radius_m = 1e-6;
  in.neck_radius_m = 1e-7;
  ContactResponse gb, sd;
  ContactLaw::Make("seed002_grain_boundary").Evaluate(in, &gb);
  ContactLaw::Make("seed002_surface").Evaluate(in, &sd);
  EXPECT_NEAR(gb.static_normal_N / sd.static_normal_N, 4.5 / 2.5, 1e-12);
  EXPECT_DOUBLE_EQ(ContactLaw::Make("sintering_on_plane").EquivalentRadius(1e-6, 3e-6, true, false), 2e-6);
  EXPECT_DOUBLE_EQ(ContactLaw::Make("sintering").EquivalentRadius(1e-6, 3e-6, true, true), 1.5e-6);
}

TEST(DemContactLaw, DihedralEquilibriumNeck) {
  double psi = DegreesToRadians(120.0);
  const double r = 2e-6;
  EXPECT_NEAR(DihedralEquilibriumNeckRadius(r, r, psi), r * std::sin(psi / 2), 1e-18);
  psi = DegreesToRadians(60.0);  // both triangle angles at the centres acute
  // Large partner tends to the plane limit.
  EXPECT_NEAR(DihedralEquilibriumNeckRadius(r, 1e6 * r, DegreesToRadians(60.0)),
              r * std::sin(DegreesToRadians(60.0)), 1e-5 * r);
  // Triangle check for an unequal pair: the angle at the neck edge between the radii is pi - psi.
  const double r2 = 5e-6, a = DihedralEquilibriumNeckRadius(r, r2, psi);
  const double d = std::sqrt(r * r + r2 * r2 + 2 * r * r2 * std::cos(psi));
  const double x1 = std::sqrt(r * r - a * a), x2 = std::sqrt(r2 * r2 - a * a);
  EXPECT_NEAR(x1 + x2, d, 1e-12 * d);
  EXPECT_TRUE(std::isinf(DihedralEquilibriumNeckRadius(r, r, 0.0)));
}

TEST(DemContactLaw, CobleNeckFloorAndCap) {
  const double R = 1e-6;
  EXPECT_NEAR(CobleNeckRadius(0.0, 0.0, 0.01 * R, R, R), std::sqrt(0.02) * R, 1e-18);
  EXPECT_DOUBLE_EQ(CobleNeckRadius(0.0, 0.0, 0.0, R, R), kNeckFloorFraction * R);
  EXPECT_DOUBLE_EQ(CobleNeckRadius(0.0, 0.0, 10 * R, R, 0.8 * R), 0.8 * R);
  double a2 = 0;
  CobleNeckRadius(0.1 * R, 0.0, -0.01 * R, R, R, &a2);
  EXPECT_NEAR(a2, 0.01 * R * R - 0.02 * R * R, 1e-24);
}

TEST(DemContactLaw, LensVolumeMatchesCaps) {
  const double r1 = 1.0, r2 = 1.5, d = 2.0;
  // Cap heights from the intersection plane.
  const double x = (d * d + r1 * r1 - r2 * r2) / (2 * d);
  const double c1 = r1 - x, c2 = r2 - (d - x);
  auto cap = [](double r, double hh) { return kPi * hh * hh * (3 * r - hh) / 3.0; };
  EXPECT_NEAR(LensVolume(r1, r2, d), cap(r1, c1) + cap(r2, c2), 1e-12);
  EXPECT_EQ(LensVolume(1, 1, 2.5), 0.0);
}

// A small random network of sintering and elastic contacts.
struct Net {
  std::vector<Material> mats;
  SimulationOptions opt;
  DemState s;
  std::unique_ptr<Network> net;
};
std::unique_ptr<Net> RandomNetwork(unsigned seed) {
  auto n = std::make_unique<Net>();
  n->mats = {Copper(), MaterialPreset("ceramic-inclusion")};
  const Scene sc = testing::CubicBlock(3, 2, 2, 5e-6, 0.1, 0.1, 0.02, seed, n->mats[0]);
  n->s.id = sc.particles.id;
  n->s.position_m = sc.particles.position_m;
  n->s.radius_m = sc.particles.radius_m;
  n->s.material.assign(sc.particles.size(), 0);
  n->s.material[1] = n->s.material[4] = n->s.material[5] = 1;  // inclusions: Hertz and on-plane
  n->s.flags.assign(sc.particles.size(), 0);
  n->s.world_from_particle.assign(sc.particles.size(), Quat::Identity());
  n->s.orientation_vector.assign(sc.particles.size(), Vec3::UnitZ());
  n->s.velocity_m_per_s.assign(sc.particles.size(), Vec3::Zero());
  n->s.angular_velocity.assign(sc.particles.size(), Vec3::Zero());
  n->net = std::make_unique<Network>(n->mats, n->opt);
  n->net->SeedContacts(&n->s);
  n->net->Evaluate(&n->s, {n->mats[0].DeltaB(1273.0), 0.0}, 0.0, {});
  return n;
}

// Generalised force g(u) written out contact by contact from contact_law.h (independent of Network).
Eigen::VectorXd GeneralisedForce(const Net& n, const Eigen::VectorXd& u) {
  Eigen::VectorXd g = Eigen::VectorXd::Zero(u.size());
  for (const ContactTerm& t : n.net->terms()) {
    ContactGeometry geo = SphereSphereGeometry(n.s.position_m[t.i], n.s.radius_m[t.i], n.s.position_m[t.j],
                                               n.s.radius_m[t.j]);
    const Vec3 v_rel = RelativeVelocity(geo, u.segment<3>(6 * t.i), u.segment<3>(6 * t.i + 3),
                                        u.segment<3>(6 * t.j), u.segment<3>(6 * t.j + 3));
    const ContactResponse resp{t.f0, t.c_n, t.c_t, t.k_n, false};
    const Vec3 f = ForceOnI(geo, resp, v_rel);
    g.segment<3>(6 * t.i) += f;
    g.segment<3>(6 * t.i + 3) += geo.arm_i_m.cross(f);
    g.segment<3>(6 * t.j) -= f;
    g.segment<3>(6 * t.j + 3) -= geo.arm_j_m.cross(f);
  }
  return g;
}

TEST(DemContactLaw, JacobianMatchesFiniteDifferences) {
  auto n = RandomNetwork(11);
  const std::int64_t dof = 6 * n->s.size();
  ASSERT_GT(n->net->terms().size(), 10u);
  bool has_elastic = false;
  for (const ContactTerm& t : n->net->terms()) has_elastic = has_elastic || t.k_n > 0.0;
  ASSERT_TRUE(has_elastic);
  std::mt19937 rng(5);
  std::normal_distribution<double> n01;
  Eigen::VectorXd u0(dof);
  for (int k = 0; k < dof; ++k) u0[k] = n01(rng) * (k % 6 < 3 ? 1e-9 : 1e-4);
  // K column by column from central differences of -g.
  Eigen::MatrixXd k_fd(dof, dof), k_op(dof, dof);
  for (int c = 0; c < dof; ++c) {
    const double eps = c % 6 < 3 ? 1e-10 : 1e-5;
    Eigen::VectorXd up = u0, um = u0;
    up[c] += eps;
    um[c] -= eps;
    k_fd.col(c) = -(GeneralisedForce(*n, up) - GeneralisedForce(*n, um)) / (2 * eps);
    Eigen::VectorXd e = Eigen::VectorXd::Zero(dof), y;
    e[c] = 1.0;
    n->net->Multiply(e, &y);
    k_op.col(c) = y;
  }
  const double scale = k_op.cwiseAbs().maxCoeff();
  EXPECT_LT((k_fd - k_op).cwiseAbs().maxCoeff(), 1e-7 * scale);
  EXPECT_LT((k_op - k_op.transpose()).cwiseAbs().maxCoeff(), kRoundOff * scale);  // symmetric
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(k_op);
  EXPECT_GT(es.eigenvalues().minCoeff(), -1e-10 * scale);  // positive semi-definite
  // Static force = g(0).
  Eigen::VectorXd b;
  n->net->StaticForce(&b);
  EXPECT_LT((b - GeneralisedForce(*n, Eigen::VectorXd::Zero(dof))).norm(), kRoundOff * b.norm());
  // Diagonal blocks.
  std::vector<Mat6> blocks;
  n->net->DiagonalBlocks(&blocks);
  for (std::int64_t p = 0; p < n->s.size(); ++p)
    EXPECT_LT((blocks[p] - k_op.block<6, 6>(6 * p, 6 * p)).cwiseAbs().maxCoeff(), kRoundOff * scale);
  // Gershgorin bound >= largest eigenvalue of M^-1 K.
  std::vector<double> mass, inertia, bound;
  ParticleMasses(n->s, n->mats, &mass, &inertia);
  n->net->GershgorinBounds(mass, inertia, &bound);
  Eigen::VectorXd m_inv_sqrt(dof);
  for (std::int64_t p = 0; p < n->s.size(); ++p)
    for (int r = 0; r < 6; ++r) m_inv_sqrt[6 * p + r] = 1.0 / std::sqrt(r < 3 ? mass[p] : inertia[p]);
  const Eigen::MatrixXd scaled = m_inv_sqrt.asDiagonal() * k_op * m_inv_sqrt.asDiagonal();
  const double lambda_max = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(scaled).eigenvalues().maxCoeff();
  EXPECT_GE(*std::max_element(bound.begin(), bound.end()), lambda_max * (1 - 1e-12));
}

TEST(DemContactLaw, HertzStiffnessMatchesFiniteDifference) {
  const Material inc = MaterialPreset("ceramic-inclusion");
  const ContactLaw law = ContactLaw::Make("hertz");
  auto force = [&](double h) {
    ContactInput in;
    in.geometry = SphereSphereGeometry(Vec3::Zero(), 3e-6, Vec3(5e-6 - h, 0, 0), 2e-6);
    in.radius_i_m = 3e-6;
    in.radius_j_m = 2e-6;
    in.material_i = in.material_j = &inc;
    ContactResponse r;
    law.Evaluate(in, &r);
    return r;
  };
  const double h = 2e-8, dh = 1e-12;
  const ContactResponse r = force(h);
  const double e_star = 1.0 / (2 * (1 - 0.04) / 200e9), r_star = 1.2e-6;
  EXPECT_NEAR(r.static_normal_N, 4.0 / 3.0 * e_star * std::sqrt(r_star) * std::pow(h, 1.5), 1e-12 * r.static_normal_N);
  EXPECT_NEAR(r.k_n, (force(h + dh).static_normal_N - force(h - dh).static_normal_N) / (2 * dh), 1e-6 * r.k_n);
}

// The travel average of the implicit step (Network::TravelAverage): mean of clamp(s)^p over a linear
// change of s = a^2. Unclamped it is A^2 + A X + X^2/3 (p = 2) and A + X/2 (p = 1); across the floor
// or the cap it must equal a fine midpoint quadrature of the clamped power, for either sign of X.
TEST(DemContactLaw, ClampedPowerMeanIsTheExactTravelAverage) {
  const double A = 2.0, X = 3.0;
  EXPECT_NEAR(ClampedPowerMean(A, X, 0.1, 100.0, 2), A * A + A * X + X * X / 3.0, 1e-14 * A * A);
  EXPECT_NEAR(ClampedPowerMean(A, X, 0.1, 100.0, 1), A + 0.5 * X, 1e-15 * A);
  EXPECT_DOUBLE_EQ(ClampedPowerMean(A, 0.0, 0.1, 100.0, 2), A * A);
  EXPECT_DOUBLE_EQ(ClampedPowerMean(0.01, 0.0, 0.1, 100.0, 1), 0.1);  // below the floor at rest
  // A tiny step: no cancellation (the mean of the closed form to round-off, not a difference of cubes).
  const double x_tiny = 1e-12 * A;
  EXPECT_NEAR(ClampedPowerMean(A, x_tiny, 0.1, 100.0, 2), A * A + A * x_tiny, 2e-16 * A * A);
  for (int p : {1, 2})
    for (const auto& [s0, x] : {std::pair{0.5, 4.0}, std::pair{4.0, -3.95}, std::pair{-1.0, 7.0}, std::pair{2.9, 0.2}}) {
      const double lo = 0.3, hi = 3.0;
      const int n = 200000;
      double q = 0.0;
      for (int k = 0; k < n; ++k) {
        const double v = std::min(std::max(s0 + x * (k + 0.5) / n, lo), hi);
        q += (p == 1 ? v : v * v) / n;
      }
      EXPECT_NEAR(ClampedPowerMean(s0, x, lo, hi, p), q, 1e-8 * q) << "p " << p << " s0 " << s0 << " x " << x;
    }
}

}  // namespace
}  // namespace tomosinter::dem
