// Shared fixtures of the io tests: a unique temporary folder and seeded synthetic volumes.
#pragma once

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "core/volume.h"

namespace tomosinter::testing {

// A fresh folder under the system temp dir, removed at destruction.
class TempDir {
 public:
  TempDir() {
    static std::atomic<int> counter{0};
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = "tomosinter-io-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
    if (info != nullptr) name += std::string("-") + info->name();
    path_ = std::filesystem::temp_directory_path() / name;
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string operator/(const std::string& name) const { return (path_ / name).string(); }
  std::string str() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

// Seeded random volume; every voxel a different value where the type allows, so order errors show.
template <typename T>
Volume<T> RandomVolume(const Shape3& shape, unsigned seed, double voxel_size_m = 2.5e-6) {
  Volume<T> v(shape, T{}, voxel_size_m);
  std::mt19937 rng(seed);
  if constexpr (std::is_floating_point_v<T>) {
    std::normal_distribution<float> d(100.0f, 30.0f);
    for (auto& x : v.storage()) x = d(rng);
  } else {
    std::uniform_int_distribution<int> d(0, std::numeric_limits<T>::max());
    for (auto& x : v.storage()) x = static_cast<T>(d(rng));
  }
  return v;
}

// Bitwise comparison of two volumes of the same type (NaN equal to NaN).
template <typename T>
::testing::AssertionResult SameVoxels(const Volume<T>& a, const Volume<T>& b) {
  if (!(a.shape() == b.shape())) {
    return ::testing::AssertionFailure() << "shape " << a.shape().ToString() << " vs " << b.shape().ToString();
  }
  for (std::int64_t k = 0; k < a.size(); ++k) {
    const T x = a.data()[k], y = b.data()[k];
    const bool both_nan = [&] {
      if constexpr (std::is_floating_point_v<T>) return std::isnan(x) && std::isnan(y);
      return false;
    }();
    if (!(x == y) && !both_nan) {
      return ::testing::AssertionFailure() << "voxel " << k << ": " << +x << " vs " << +y;
    }
  }
  return ::testing::AssertionSuccess();
}

// Slices [z0, z1) of a volume.
template <typename T>
Volume<T> Slab(const Volume<T>& v, std::int64_t z0, std::int64_t z1) {
  Volume<T> out(Shape3{v.nx(), v.ny(), z1 - z0}, T{}, v.voxel_size_m());
  const std::int64_t slice = v.nx() * v.ny();
  std::copy(v.data() + z0 * slice, v.data() + z1 * slice, out.data());
  return out;
}

inline void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

inline std::string Bytes(const void* data, std::size_t n) {
  return std::string(static_cast<const char*>(data), n);
}

// Expects `f` to throw E with a message containing every fragment.
template <typename E, typename F>
void ExpectThrowWith(F&& f, const std::vector<std::string>& fragments) {
  try {
    f();
    ADD_FAILURE() << "no exception thrown";
  } catch (const E& e) {
    const std::string msg = e.what();
    for (const auto& frag : fragments) EXPECT_NE(msg.find(frag), std::string::npos) << "message: " << msg << "\nmissing: " << frag;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type: " << e.what();
  }
}

}  // namespace tomosinter::testing
