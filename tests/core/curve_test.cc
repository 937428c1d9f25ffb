#include "core/curve.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace tomosinter {
namespace {

TEST(CoreCurve, InterpolatesAndValidates) {
  Curve c;
  c.Add(0, 1);
  c.Add(2, 3);
  EXPECT_DOUBLE_EQ(c.Evaluate(1), 2);
  EXPECT_DOUBLE_EQ(c.Evaluate(-1), 1);
  EXPECT_DOUBLE_EQ(c.Evaluate(5), 3);
  EXPECT_NO_THROW(c.Validate("c"));
  c.Add(2, 4);
  EXPECT_THROW(c.Validate("c"), InputError);
  Curve empty;
  EXPECT_THROW(empty.Evaluate(0), Error);
}

}  // namespace
}  // namespace tomosinter
