#include "segmentation/overlay.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "segmentation/segment.h"
#include "test_volumes.h"

namespace tomosinter {
namespace {

bool IsPng(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  char sig[8] = {};
  f.read(sig, 8);
  return f.good() && sig[1] == 'P' && sig[2] == 'N' && sig[3] == 'G';
}

TEST(SegmentationOverlay, WritesSliceAndHistogram) {
  const VolumeF32 v = testing::RenderSpheres({40, 40, 40}, {{{14, 20, 20}, 7.0}, {{27.5, 20, 20}, 7.0}}, 1.0, 5.0);
  const auto res = SegmentScan(v, SegmentationOptions{});
  ASSERT_EQ(res.scan.particles.size(), 2);
  const auto dir = std::filesystem::temp_directory_path() / "tomosinter_seg_overlay";
  std::filesystem::create_directories(dir);
  OverlayOptions o;
  o.scale = 3;
  const std::string slice = (dir / "slice.png").string(), hist = (dir / "hist.png").string();
  WriteOverlayPng(AnyVolume(v), res.scan, o, slice);
  WriteHistogramPng(res.summary.histogram, res.summary.grey, hist);
  EXPECT_TRUE(IsPng(slice));
  EXPECT_TRUE(IsPng(hist));
  o.slice = 40;
  EXPECT_THROW(WriteOverlayPng(AnyVolume(v), res.scan, o, slice), OptionError);
  o.slice = -1;
  EXPECT_THROW(WriteOverlayPng(AnyVolume(v), res.scan, o, "/nonexistent_dir/x.png"), FileError);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tomosinter
