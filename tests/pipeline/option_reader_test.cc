#include "pipeline/option_reader.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace tomosinter::pipeline {
namespace {

TEST(PipelineOptionReader, ReadsTypedValuesAndNestedTables) {
  auto r = OptionReader::FromString(R"(
title = "x"
[segmentation]
min_radius_vox = 3
sigma = 1.5
denoise = true
[segmentation.profiles]
count = 200
times = [0, 60.5]
)",
                                    "scene.toml");
  std::string title;
  r.Get("title", &title);
  auto& seg = r.Table("segmentation");
  double min_r = 0, sigma = 0;
  bool denoise = false;
  seg.Get("min_radius_vox", &min_r);  // integer accepted as a number
  seg.Get("sigma", &sigma);
  seg.Get("denoise", &denoise);
  int count = 0;
  std::vector<double> times;
  seg.Table("profiles").Get("count", &count);
  seg.Table("profiles").Get("times", &times);
  EXPECT_EQ(title, "x");
  EXPECT_DOUBLE_EQ(min_r, 3);
  EXPECT_DOUBLE_EQ(sigma, 1.5);
  EXPECT_TRUE(denoise);
  EXPECT_EQ(count, 200);
  ASSERT_EQ(times.size(), 2u);
  EXPECT_DOUBLE_EQ(times[1], 60.5);
  EXPECT_NO_THROW(r.RejectUnknown());
  EXPECT_EQ(seg.Table("profiles").path(), "segmentation.profiles");
}

TEST(PipelineOptionReader, AbsentKeysLeaveDefaults) {
  auto r = OptionReader::FromString("", "empty.toml");
  double v = 7;
  r.Table("dem").Get("dt", &v);
  EXPECT_DOUBLE_EQ(v, 7);
  EXPECT_NO_THROW(r.RejectUnknown());
}

TEST(PipelineOptionReader, UnknownKeySuggestsNearest) {
  auto r = OptionReader::FromString("[segmentation.profiles]\ncont = 3\n", "scene.toml");
  int count = 0;
  r.Table("segmentation").Table("profiles").Get("count", &count);
  try {
    r.RejectUnknown();
    FAIL() << "expected an error";
  } catch (const OptionError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("scene.toml"), std::string::npos) << m;
    EXPECT_NE(m.find("segmentation.profiles.cont"), std::string::npos) << m;
    EXPECT_NE(m.find("'count'"), std::string::npos) << m;
  }
}

TEST(PipelineOptionReader, UnknownTopLevelTable) {
  auto r = OptionReader::FromString("[segmentaton]\nx = 1\n", "s.toml");
  r.Table("segmentation");
  EXPECT_THROW(r.RejectUnknown(), OptionError);
}

TEST(PipelineOptionReader, TypeMismatchAndSyntaxErrors) {
  auto r = OptionReader::FromString("n = \"three\"\n", "s.toml");
  int n = 0;
  EXPECT_THROW(r.Get("n", &n), OptionError);
  EXPECT_THROW(OptionReader::FromString("a = = 1\n", "bad.toml"), FileError);
  EXPECT_THROW(OptionReader::FromFile("/nonexistent/scene.toml"), FileError);
  auto big = OptionReader::FromString("n = 99999999999\n", "s.toml");
  EXPECT_THROW(big.Get("n", &n), OptionError);
}

}  // namespace
}  // namespace tomosinter::pipeline
