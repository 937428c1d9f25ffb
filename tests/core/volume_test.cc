#include "core/volume.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

namespace tomosinter {
namespace {

TEST(CoreVolume, IndexIsXFastest) {
  VolumeU16 v(Shape3{4, 3, 2});
  EXPECT_EQ(v.Index(1, 0, 0), 1);
  EXPECT_EQ(v.Index(0, 1, 0), 4);
  EXPECT_EQ(v.Index(0, 0, 1), 12);
  v(3, 2, 1) = 7;
  EXPECT_EQ(v.data()[23], 7);
}

TEST(CoreVolume, VoxelCentreConvention) {
  VolumeF32 v(Shape3{2, 2, 2}, 0.f, 2e-6);
  v.set_origin_m(Vec3(1e-3, 0, 0));
  const Vec3 w = v.VoxelToWorld(Vec3(1, 0, 0));
  EXPECT_DOUBLE_EQ(w.x(), 1e-3 + 2e-6);
  const Vec3 back = v.WorldToVoxel(w);
  EXPECT_NEAR(back.x(), 1.0, 1e-9);
}

TEST(CoreVolume, RejectsNonsenseVoxelSize) {
  VolumeF32 v(Shape3{1, 1, 1});
  EXPECT_THROW(v.set_voxel_size_m(-1e-6), OptionError);
  EXPECT_THROW(v.set_voxel_size_m(0.0), OptionError);
  EXPECT_THROW(v.set_voxel_size_m(std::numeric_limits<double>::quiet_NaN()), OptionError);
  EXPECT_THROW(VolumeF32(Shape3{-1, 2, 2}), OptionError);
}

TEST(CoreVolume, StatsCountNaNAndCheckFiniteNamesVoxel) {
  VolumeF32 v(Shape3{3, 1, 1}, 1.f);
  v(1, 0, 0) = std::numeric_limits<float>::quiet_NaN();
  v(2, 0, 0) = 3.f;
  const VolumeStats s = ComputeStats(AnyVolume(v));
  EXPECT_EQ(s.num_nan, 1);
  EXPECT_DOUBLE_EQ(s.min, 1.0);
  EXPECT_DOUBLE_EQ(s.max, 3.0);
  EXPECT_DOUBLE_EQ(s.mean, 2.0);
  try {
    CheckFinite(v, "scan.tif");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("(1,0,0)"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("scan.tif"), std::string::npos);
  }
}

TEST(CoreVolume, AnyVolumeConversion) {
  VolumeU8 v(Shape3{2, 1, 1}, 200, 1e-6);
  const AnyVolume a = v;
  EXPECT_EQ(DTypeOfAny(a), DType::kUInt8);
  EXPECT_EQ(ShapeOfAny(a).nx, 2);
  const VolumeF32 f = ToFloat(a);
  EXPECT_FLOAT_EQ(f(1, 0, 0), 200.f);
  EXPECT_DOUBLE_EQ(f.voxel_size_m(), 1e-6);
  EXPECT_EQ(ParseDType("uint16"), DType::kUInt16);
  EXPECT_THROW(ParseDType("int32"), OptionError);
}

}  // namespace
}  // namespace tomosinter
