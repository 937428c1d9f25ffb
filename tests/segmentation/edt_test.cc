#include "segmentation/edt.h"

#include <random>

#include <gtest/gtest.h>

namespace tomosinter {
namespace {

Volume<std::uint8_t> RandomMask(Shape3 shape, double p_background, unsigned seed) {
  std::mt19937 rng(seed);
  std::bernoulli_distribution bg(p_background);
  Volume<std::uint8_t> m(shape, 1);
  for (auto& v : m.span()) v = bg(rng) ? 0 : 1;
  return m;
}

TEST(SegmentationEdt, MatchesBruteForceOnRandomMasks) {
  const std::vector<Shape3> shapes{{1, 1, 1}, {7, 1, 1}, {1, 9, 3}, {13, 11, 9}, {20, 5, 17}};
  const std::vector<double> densities{0.002, 0.02, 0.3};
  const std::vector<EdtBorder> borders{kEdtBorderNone, kEdtBorderAll, {true, false, false, true, true, false}};
  unsigned seed = 1;
  for (const auto& shape : shapes)
    for (double p : densities)
      for (const auto& border : borders) {
        const auto mask = RandomMask(shape, p, seed++);
        Volume<std::uint32_t> fast;
        SquaredEdt(mask, border, fast);
        const auto ref = SquaredEdtBruteForce(mask, border);
        ASSERT_EQ(fast.shape(), ref.shape());
        for (std::int64_t i = 0; i < ref.size(); ++i)
          ASSERT_EQ(fast.data()[i], ref.data()[i]) << "shape " << shape.ToString() << " p " << p << " voxel " << i;
      }
}

TEST(SegmentationEdt, AllForegroundWithoutBorderIsInfinite) {
  Volume<std::uint8_t> m({4, 5, 6}, 1);
  Volume<std::uint32_t> d;
  SquaredEdt(m, kEdtBorderNone, d);
  for (auto v : d.span()) EXPECT_EQ(v, kEdtInfinity);
  SquaredEdt(m, kEdtBorderAll, d);
  EXPECT_EQ(d(0, 0, 0), 1u);
  EXPECT_EQ(d(1, 2, 2), 4u);  // nearest face plane x = -1
}

TEST(SegmentationEdt, SphereCentreDistance) {
  // Background everywhere except a digital ball of squared radius 100.
  Volume<std::uint8_t> m({31, 31, 31}, 0);
  for (std::int64_t z = 0; z < 31; ++z)
    for (std::int64_t y = 0; y < 31; ++y)
      for (std::int64_t x = 0; x < 31; ++x)
        if ((x - 15) * (x - 15) + (y - 15) * (y - 15) + (z - 15) * (z - 15) <= 100) m(x, y, z) = 1;
  Volume<std::uint32_t> d;
  SquaredEdt(m, kEdtBorderAll, d);
  EXPECT_EQ(d(15, 15, 15), 101u);  // nearest lattice point outside |p|^2 <= 100: (9,4,2)
  EXPECT_EQ(d(0, 0, 0), 0u);
}

}  // namespace
}  // namespace tomosinter
