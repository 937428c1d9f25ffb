#include "core/particles.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "core/contacts.h"
#include "core/error.h"
#include "core/units.h"

namespace tomosinter {
namespace {

TEST(CoreParticles, AddLookupFilter) {
  ParticleSet p;
  p.Add(10, Vec3(0, 0, 0), 1e-6);
  p.Add(20, Vec3(1, 0, 0), 2e-6);
  p.Add(30, Vec3(2, 0, 0), 3e-6);
  EXPECT_EQ(p.IndexOf(20), 1);
  EXPECT_EQ(p.IndexOf(99), -1);
  p.Filter({true, false, true});
  EXPECT_EQ(p.size(), 2);
  EXPECT_EQ(p.IndexOf(30), 1);
  EXPECT_EQ(p.IndexOf(20), -1);
  EXPECT_NEAR(p.SolidVolume(), 4.0 / 3.0 * kPi * (1e-18 + 27e-18), 1e-30);
  EXPECT_NO_THROW(p.Validate("test"));
}

TEST(CoreParticles, ValidateRejectsBadInput) {
  ParticleSet p;
  p.Add(1, Vec3(0, 0, 0), 1e-6);
  p.Add(1, Vec3(1, 0, 0), 1e-6);
  EXPECT_THROW(p.Validate("dup"), InputError);
  ParticleSet q;
  q.Add(1, Vec3(0, 0, 0), -1e-6);
  EXPECT_THROW(q.Validate("neg"), InputError);
  ParticleSet r;
  r.Add(1, Vec3(std::numeric_limits<double>::quiet_NaN(), 0, 0), 1e-6);
  EXPECT_THROW(r.Validate("nan"), InputError);
  ParticleSet s;
  s.Add(1, Vec3(0, 0, 0), 1e-6);
  s.world_from_particle[0] = Quat(2, 0, 0, 0);
  EXPECT_THROW(s.Validate("quat"), InputError);
}

TEST(CoreContacts, OrdersIds) {
  ContactSet c;
  c.Add(5, 3, 1e-7, 2e-7);
  EXPECT_EQ(c.i[0], 3);
  EXPECT_EQ(c.j[0], 5);
}

}  // namespace
}  // namespace tomosinter
