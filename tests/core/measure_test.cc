#include "core/measure.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter {
namespace {

TEST(CoreMeasure, RotationAngleSmallAndLarge) {
  for (double deg : {1e-7, 0.01, 1.0, 90.0, 179.0}) {
    const Quat q(Eigen::AngleAxisd(DegreesToRadians(deg), Vec3(1, 2, 3).normalized()));
    EXPECT_NEAR(RadiansToDegrees(RotationAngle(q)), deg, 1e-9 * std::max(1.0, deg)) << deg;
    // -q is the same rotation.
    const Quat mq(-q.w(), -q.x(), -q.y(), -q.z());
    EXPECT_NEAR(RotationAngle(mq), RotationAngle(q), 1e-14);
  }
}

TEST(CoreMeasure, KabschRecoversRigidTransformOverSeeds) {
  for (int seed = 0; seed < 200; ++seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> g;
    const Quat q = Quat(g(rng), g(rng), g(rng), g(rng)).normalized();
    const Vec3 t(g(rng), g(rng), g(rng));
    std::vector<Vec3> a, b;
    for (int k = 0; k < 10; ++k) {
      a.emplace_back(g(rng), g(rng), g(rng));
      b.push_back(q * a.back() + t);
    }
    const RigidTransform f = KabschFit(a, b);
    EXPECT_LT((f.rotation - q.toRotationMatrix()).norm(), 1e-10) << seed;
    EXPECT_LT((f.translation - t).norm(), 1e-10) << seed;
  }
}

TEST(CoreMeasure, KabschDegenerateInputFailsCleanly) {
  EXPECT_THROW(KabschFit({Vec3(0, 0, 0), Vec3(1, 0, 0)}, {Vec3(0, 0, 0), Vec3(1, 0, 0)}), InputError);
  EXPECT_THROW(KabschFit({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(2, 0, 0)},
                         {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(2, 0, 0)}),
               NumericalError);
}

TEST(CoreMeasure, IntersectionCircle) {
  EXPECT_DOUBLE_EQ(IntersectionCircleRadius(1, 1, 2), 0.0);
  EXPECT_NEAR(IntersectionCircleRadius(1, 1, std::sqrt(2.0)), std::sqrt(0.5), 1e-15);
  EXPECT_DOUBLE_EQ(IntersectionCircleRadius(2, 0.5, 1), 0.0);  // contained
}

TEST(CoreMeasure, GeometricContactsAndCoordination) {
  // Simple cubic lattice of touching spheres (small overlap): 3x3x3, each interior one has Z = 6.
  ParticleSet p;
  const double r = 1e-6, d = 2 * r * 0.99;
  ParticleId id = 0;
  for (int z = 0; z < 3; ++z)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 3; ++x) p.Add(id++, Vec3(x * d, y * d, z * d), r);
  const ContactSet c = FindGeometricContacts(p, 0.0);
  EXPECT_EQ(c.size(), 3 * 3 * 2 * 3);  // 54 lattice bonds
  for (std::int64_t k = 0; k < c.size(); ++k) {
    EXPECT_NEAR(c.overlap_m[k], 2 * r - d, 1e-15);
    EXPECT_NEAR(c.neck_radius_m[k], IntersectionCircleRadius(r, r, d), 1e-15);
  }
  const Coordination z = ComputeCoordination(p, c, 0.5 * d);
  EXPECT_NEAR(z.all, 2.0 * 54 / 27, 1e-12);
  EXPECT_EQ(z.num_interior, 1);
  EXPECT_DOUBLE_EQ(z.interior, 6.0);
}

// An ambiguous pair counts with its contact probability; without one (or NaN) it counts 0. The
// confirmed figures leave every ambiguous pair out; wall contacts never count.
TEST(CoreMeasure, CoordinationWeighsAmbiguousPairsByTheirProbability) {
  ParticleSet p;
  for (int k = 0; k < 4; ++k) p.Add(k, Vec3(2.0 * k, 0, 0), 1.0);  // a chain 0-1-2-3
  p.Add(4, Vec3(3, -5, -5), 1.0);  // two loose particles span the centres' box
  p.Add(5, Vec3(3, 5, 5), 1.0);
  ContactSet c;
  c.Add(0, 1, 0.1, 0.3, kContactNeck);
  c.Add(1, 2, 0.01, 0.0, kContactAmbiguous);
  c.Add(2, 3, -0.01, 0.0, kContactAmbiguous);
  c.Add(3, 3, 0.0, 0.0, kContactWall);
  Coordination z = ComputeCoordination(p, c, 0.0);
  EXPECT_DOUBLE_EQ(z.all, 2.0 / 6.0);  // no probabilities: the ambiguous pairs weigh 0
  EXPECT_DOUBLE_EQ(z.all_confirmed, 2.0 / 6.0);
  c.probability = {1.0, 0.75, std::nan(""), 1.0};
  z = ComputeCoordination(p, c, 0.0);
  EXPECT_DOUBLE_EQ(z.all, (2.0 + 2.0 * 0.75) / 6.0);
  EXPECT_DOUBLE_EQ(z.all_confirmed, 2.0 / 6.0);
  c.probability[2] = 0.25;
  z = ComputeCoordination(p, c, 1.0);  // interior: particles 1 and 2 (1 m inside the centres' box)
  EXPECT_EQ(z.num_interior, 2);
  EXPECT_DOUBLE_EQ(z.interior, (1.0 + 0.75 + 0.75 + 0.25) / 2.0);
  EXPECT_DOUBLE_EQ(z.interior_confirmed, 1.0 / 2.0);
  // A weight outside [0, 1] is clamped.
  c.probability[1] = 3.0;
  EXPECT_DOUBLE_EQ(ComputeCoordination(p, c, 0.0).all, (2.0 + 2.0 + 2.0 * 0.25) / 6.0);
}

TEST(CoreMeasure, SolidFractionOfOneSphereConverges) {
  ParticleSet p;
  p.Add(0, Vec3(0, 0, 0), 1.0);
  Box3 b{Vec3(-1, -1, -1), Vec3(1, 1, 1)};
  const double exact = kPi / 6.0;
  const double coarse = std::abs(SolidFractionInBox(p, b, 0.1) - exact);
  const double fine = std::abs(SolidFractionInBox(p, b, 0.025) - exact);
  EXPECT_LT(fine, 2e-3);
  EXPECT_LT(fine, coarse);
  // Overlapping spheres are counted once.
  ParticleSet two = p;
  two.Add(1, Vec3(0, 0, 0), 1.0);
  EXPECT_DOUBLE_EQ(SolidFractionInBox(two, b, 0.05), SolidFractionInBox(p, b, 0.05));
}

}  // namespace
}  // namespace tomosinter
