// Multi-particle clusters with rotations: the production integrators against a small dense
// quasi-static reference written here directly from PHYSICS.md (K u = f assembled per contact,
// minimum-norm solution in the mass metric = the inertial limit for zero-cost modes), and against each
// other. Compared on frame-independent quantities only.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <Eigen/Dense>

#include "core/measure.h"
#include "core/units.h"
#include "dem/simulator.h"
#include "tests/dem/test_util.h"

namespace tomosinter::dem {
namespace {

constexpr double kOverlapTol = 5e-3;    // relative (issue: 0.5 %)
constexpr double kDistanceTol = 1e-3;   // in units of the mean radius (issue: 1e-3 R)
constexpr double kAngleAbsDeg = 0.01;   // rotation tolerance: max(0.01 deg, 2 %) (issue)
constexpr double kAngleRel = 0.02;
constexpr double kExplicitClusterTolerance = 1e-4;

Mat3 Skew(const Vec3& c) {
  Mat3 m;
  m << 0, -c.z(), c.y(), c.z(), 0, -c.x(), -c.y(), c.x(), 0;
  return m;
}

// Dense reference in reduced time (Delta_b = 1), PHYSICS.md formulas only.
struct Reference {
  std::vector<Vec3> x;
  std::vector<double> r;
  std::vector<Quat> q;
  struct C { int i, j; double a0, h0; };
  std::vector<C> contacts;
  Material m;

  double Step(double max_dtheta, double tol) {
    const int n = static_cast<int>(x.size());
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(6 * n, 6 * n);
    Eigen::VectorXd f = Eigen::VectorXd::Zero(6 * n);
    std::vector<double> a_of(contacts.size()), R_of(contacts.size());
    for (std::size_t k = 0; k < contacts.size(); ++k) {
      const C& c = contacts[k];
      const Vec3 d = x[c.j] - x[c.i];
      const Vec3 nrm = d.normalized();
      const double h = r[c.i] + r[c.j] - d.norm();
      const double R = 2 * r[c.i] * r[c.j] / (r[c.i] + r[c.j]);
      const double a = std::min(std::max(std::sqrt(std::max(c.a0 * c.a0 + 2 * R * (h - c.h0), 0.0)), 1e-3 * R),
                                std::min(r[c.i], r[c.j]));
      a_of[k] = a;
      R_of[k] = R;
      const double cn = kPi * std::pow(a, 4) / (2 * m.beta), ct = m.eta * kPi * a * a * R * R / (2 * m.beta);
      const double f0 = -(m.alpha / m.beta) * kPi * R * m.gamma_s;
      const Vec3 ci = (r[c.i] - h / 2) * nrm, cj = -(r[c.j] - h / 2) * nrm;
      Eigen::Matrix<double, 3, 12> B;
      B << Mat3::Identity(), -Skew(ci), -Mat3::Identity(), Skew(cj);  // v_rel = B [v_i w_i v_j w_j]
      const Mat3 D = cn * nrm * nrm.transpose() + ct * (Mat3::Identity() - nrm * nrm.transpose());
      const Eigen::Matrix<double, 12, 12> k12 = B.transpose() * D * B;
      const Eigen::Matrix<double, 12, 1> f12 = B.transpose() * (-f0 * nrm);
      const int idx[2] = {c.i, c.j};
      for (int a1 = 0; a1 < 2; ++a1) {
        f.segment<6>(6 * idx[a1]) += f12.segment<6>(6 * a1);
        for (int a2 = 0; a2 < 2; ++a2) K.block<6, 6>(6 * idx[a1], 6 * idx[a2]) += k12.block<6, 6>(6 * a1, 6 * a2);
      }
    }
    Eigen::VectorXd w(6 * n);  // M^-1/2
    for (int p = 0; p < n; ++p) {
      const double mass = m.density * 4.0 / 3.0 * kPi * std::pow(r[p], 3);
      w.segment<3>(6 * p).setConstant(1 / std::sqrt(mass));
      w.segment<3>(6 * p + 3).setConstant(1 / std::sqrt(0.4 * mass * r[p] * r[p]));
    }
    const Eigen::MatrixXd Ks = w.asDiagonal() * K * w.asDiagonal();
    Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod;
    cod.setThreshold(1e-10);
    cod.compute(Ks);
    const Eigen::VectorXd u = w.asDiagonal() * cod.solve(Eigen::VectorXd(w.asDiagonal() * f));
    // Step from the largest relative neck change (same criterion as the production solver).
    double rate = 0;
    for (std::size_t k = 0; k < contacts.size(); ++k) {
      const C& c = contacts[k];
      const Vec3 nrm = (x[c.j] - x[c.i]).normalized();
      const double h = r[c.i] + r[c.j] - (x[c.j] - x[c.i]).norm();
      const Vec3 ci = (r[c.i] - h / 2) * nrm, cj = -(r[c.j] - h / 2) * nrm;
      const Vec3 vr = (u.segment<3>(6 * c.i) + u.segment<3>(6 * c.i + 3).cross(ci)) -
                      (u.segment<3>(6 * c.j) + u.segment<3>(6 * c.j + 3).cross(cj));
      const double vn = vr.dot(nrm);
      rate = std::max({rate, R_of[k] * std::abs(vn) / (a_of[k] * a_of[k]), (vr - vn * nrm).norm() / a_of[k]});
    }
    const double dth = std::min(max_dtheta, tol / rate);
    for (int p = 0; p < n; ++p) {
      x[p] += u.segment<3>(6 * p) * dth;
      const Vec3 om = u.segment<3>(6 * p + 3);
      if (om.norm() > 0) q[p] = (Quat(Eigen::AngleAxisd(om.norm() * dth, om.normalized())) * q[p]).normalized();
    }
    return dth;
  }
};

struct Final {
  std::vector<Vec3> x;
  std::vector<Quat> q;
};

Final RunReference(const Scene& scene, double theta_end) {
  Reference ref;
  ref.m = scene.materials[0];
  ref.x = scene.particles.position_m;
  ref.r = scene.particles.radius_m;
  ref.q.assign(ref.x.size(), Quat::Identity());
  for (int i = 0; i < static_cast<int>(ref.x.size()); ++i)
    for (int j = i + 1; j < static_cast<int>(ref.x.size()); ++j) {
      const double h = ref.r[i] + ref.r[j] - (ref.x[j] - ref.x[i]).norm();
      if (h > 0) ref.contacts.push_back({i, j, std::sqrt(2 * 2 * ref.r[i] * ref.r[j] / (ref.r[i] + ref.r[j]) * h), h});
    }
  double th = 0;
  while (th < theta_end * (1 - 1e-14)) th += ref.Step(theta_end - th, 1e-4);
  return {ref.x, ref.q};
}

Final RunProduction(const Scene& scene, double theta_end, const std::string& integrator) {
  SimulationOptions o;
  o.integrator = integrator;
  o.temperature_K = 1273;
  o.end_time_s = theta_end / scene.materials[0].DeltaB(1273);
  o.num_frames = 2;
  // The explicit scheme's uniform mass scaling lets soft collective modes lag (their relaxation time
  // is set by the stiffest mode's mass scaling); it needs a finer tolerance than its two-sphere
  // default to match the quasi-static reference (docs/performance.md quantifies the cost).
  o.explicit_tolerance = kExplicitClusterTolerance;
  Simulator sim(scene, o);
  sim.AdvanceTo(o.end_time_s);
  return {sim.state().position_m, sim.state().world_from_particle};
}

// Frame-independent comparison: overlaps and distances of initial contact pairs, partner-relative
// rotation angles, and rotations relative to the Kabsch fit of the centres.
void Compare(const Scene& scene, const Final& ref, const Final& got, const std::string& what) {
  const auto& r = scene.particles.radius_m;
  const auto& x0 = scene.particles.position_m;
  double mean_r = 0;
  for (double v : r) mean_r += v / r.size();
  double max_angle = 0;
  for (std::size_t i = 0; i < r.size(); ++i)
    for (std::size_t j = i + 1; j < r.size(); ++j) {
      if (r[i] + r[j] - (x0[j] - x0[i]).norm() <= 0) continue;
      const double d_ref = (ref.x[j] - ref.x[i]).norm(), d_got = (got.x[j] - got.x[i]).norm();
      EXPECT_NEAR(d_got, d_ref, kDistanceTol * mean_r) << what << " pair " << i << "," << j;
      const double h_ref = r[i] + r[j] - d_ref, h_got = r[i] + r[j] - d_got;
      EXPECT_NEAR(h_got / h_ref, 1.0, kOverlapTol) << what << " pair " << i << "," << j;
      const double ang_ref = RadiansToDegrees(RotationAngle(ref.q[i].inverse() * ref.q[j]));
      const double ang_got = RadiansToDegrees(RotationAngle(got.q[i].inverse() * got.q[j]));
      max_angle = std::max(max_angle, ang_ref);
      EXPECT_NEAR(ang_got, ang_ref, std::max(kAngleAbsDeg, kAngleRel * ang_ref)) << what << " pair " << i << "," << j;
    }
  if (r.size() >= 3) {
    const RigidTransform t_ref = KabschFit(x0, ref.x), t_got = KabschFit(x0, got.x);
    for (std::size_t p = 0; p < r.size(); ++p) {
      const double a_ref = RadiansToDegrees(RotationAngle(Quat(t_ref.rotation).inverse() * ref.q[p]));
      const double a_got = RadiansToDegrees(RotationAngle(Quat(t_got.rotation).inverse() * got.q[p]));
      EXPECT_NEAR(a_got, a_ref, std::max(kAngleAbsDeg, kAngleRel * a_ref)) << what << " particle " << p;
    }
  }
  ::testing::Test::RecordProperty(what + "_max_partner_angle_deg", std::to_string(max_angle));
  std::printf("%s: largest partner-relative rotation %.4g deg\n", what.c_str(), max_angle);
}

Material Copper() {
  Material m = MaterialPreset("copper");
  m.eta = 0.01;
  return m;
}

Scene Tetrahedron() {
  Scene s;
  s.materials = {Copper()};
  const double r[4] = {10e-6, 10.6e-6, 11.1e-6, 9.7e-6};
  const Vec3 v[4] = {Vec3(1, 1, 1), Vec3(1, -1, -1), Vec3(-1, 1, -1), Vec3(-1, -1, 1)};
  const double d = 0.97 * (r[0] + r[3]) / (2 * std::sqrt(2.0));
  for (int k = 0; k < 4; ++k) s.particles.Add(k, d * v[k] + Vec3(0.05e-6 * k, -0.03e-6 * k * k, 0), r[k]);
  return s;
}

Scene Chain() {  // a bent, non-planar chain of five unequal spheres
  Scene s;
  s.materials = {Copper()};
  const double r[5] = {10e-6, 12e-6, 9e-6, 11e-6, 10.5e-6};
  const Vec3 dir[4] = {Vec3(1, 0, 0), Vec3(0.5, 0.8, 0.1), Vec3(0.2, 0.3, 0.9), Vec3(-0.6, 0.5, 0.4)};
  Vec3 p = Vec3::Zero();
  s.particles.Add(0, p, r[0]);
  for (int k = 1; k < 5; ++k) {
    p += 0.96 * (r[k - 1] + r[k]) * dir[k - 1].normalized();
    s.particles.Add(k, p, r[k]);
  }
  return s;
}

Scene FccCluster() {  // 14 spheres, 36 contacts: 3 x 36 > 6 x 14 - 6 (hyperstatic), unequal radii
  Scene s;
  s.materials = {Copper()};
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  const double r0 = 10e-6, a = 2 * r0 * 0.95 * std::sqrt(2.0);
  std::vector<Vec3> pts;
  for (int x = 0; x < 2; ++x)
    for (int y = 0; y < 2; ++y)
      for (int z = 0; z < 2; ++z) pts.emplace_back(x, y, z);
  for (int ax = 0; ax < 3; ++ax)
    for (int side = 0; side < 2; ++side) {
      Vec3 c = Vec3::Constant(0.5);
      c[ax] = side;
      pts.push_back(c);
    }
  for (std::size_t k = 0; k < pts.size(); ++k)
    s.particles.Add(static_cast<ParticleId>(k), a * pts[k] + 0.01 * r0 * Vec3(u(rng), u(rng), u(rng)),
                    r0 * (1 + 0.03 * u(rng)));
  return s;
}

double ThetaEnd(const Scene& s) {
  // Long enough for the overlaps to grow ~1.5x (h^3 ~ 3.4 h0^3 of a 4 % pair).
  const Material& m = s.materials[0];
  const double r = s.particles.radius_m[0], h0 = 0.04 * r;
  return 2.4 * std::pow(h0, 3) * 2 * r / (3 * m.alpha * m.gamma_s);
}

TEST(DemCluster, TetrahedronImplicitAndExplicitMatchDenseReference) {
  const Scene s = Tetrahedron();
  const Final ref = RunReference(s, ThetaEnd(s));
  Compare(s, ref, RunProduction(s, ThetaEnd(s), "implicit"), "implicit");
  Compare(s, ref, RunProduction(s, ThetaEnd(s), "explicit"), "explicit");
}

TEST(DemCluster, ChainImplicitAndExplicitMatchDenseReference) {
  const Scene s = Chain();
  const Final ref = RunReference(s, ThetaEnd(s));
  Compare(s, ref, RunProduction(s, ThetaEnd(s), "implicit"), "implicit");
  Compare(s, ref, RunProduction(s, ThetaEnd(s), "explicit"), "explicit");
}

TEST(DemCluster, HyperstaticFccImplicitAndExplicitMatchDenseReference) {
  const Scene s = FccCluster();
  const Final ref = RunReference(s, ThetaEnd(s));
  const Final imp = RunProduction(s, ThetaEnd(s), "implicit");
  Compare(s, ref, imp, "implicit");
  Compare(s, ref, RunProduction(s, ThetaEnd(s), "explicit"), "explicit");
}

}  // namespace
}  // namespace tomosinter::dem
