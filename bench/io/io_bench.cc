// Prints write, full-read and slab-read throughput (MiB/s of voxel data) for a synthetic uint16
// volume in each writable format. Usage: io_bench [edge=256] [folder=temp dir]
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>

#include "io/store.h"
#include "io/volume_io.h"

namespace {

double Seconds(const std::chrono::steady_clock::time_point& t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  using namespace tomosinter;
  const std::int64_t edge = argc > 1 ? std::stoll(argv[1]) : 256;
  const std::filesystem::path dir = argc > 2 ? std::filesystem::path(argv[2])
                                             : std::filesystem::temp_directory_path() /
                                                   ("tomosinter-io-bench-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  // Smooth field plus noise: compresses like a reconstructed tomogram more than random bytes do.
  VolumeU16 v(Shape3{edge, edge, edge}, 0, 1e-6);
  std::mt19937 rng(1);
  std::normal_distribution<float> noise(0.0f, 300.0f);
  for (std::int64_t z = 0; z < edge; ++z) {
    for (std::int64_t y = 0; y < edge; ++y) {
      for (std::int64_t x = 0; x < edge; ++x) {
        const double s = std::sin(0.1 * x) * std::cos(0.13 * y) * std::sin(0.07 * z);
        v(x, y, z) = static_cast<std::uint16_t>(std::clamp(30000.0 + 20000.0 * s + noise(rng), 0.0, 65535.0));
      }
    }
  }
  const double mib = static_cast<double>(v.size()) * 2.0 / (1024.0 * 1024.0);
  std::printf("volume %s uint16 = %.1f MiB, folder %s\n", v.shape().ToString().c_str(), mib, dir.c_str());
  std::printf("%-14s %10s %10s %10s %14s %10s\n", "format", "write", "read", "slab32", "file MiB", "ratio");
  struct Case {
    const char* name;
    std::string spec;
    WriteOptions options;
  };
  WriteOptions gz0, gz1, gz4;
  gz0.gzip_level = 0;
  gz1.gzip_level = 1;
  gz4.gzip_level = 4;
  const Case cases[] = {{"raw", (dir / "v.raw").string(), {}},
                        {"tiff", (dir / "v.tif").string(), {}},
                        {"hdf5 gzip 0", (dir / "v0.h5").string(), gz0},
                        {"hdf5 gzip 1", (dir / "v1.h5").string(), gz1},
                        {"hdf5 gzip 4", (dir / "v4.h5").string(), gz4}};
  for (const Case& c : cases) {
    auto t0 = std::chrono::steady_clock::now();
    WriteVolume(v, c.spec, c.options);
    const double tw = Seconds(t0);
    t0 = std::chrono::steady_clock::now();
    const AnyVolume back = ReadVolume(c.spec);
    const double tr = Seconds(t0);
    const std::int64_t z0 = edge / 2, z1 = std::min(edge, z0 + 32);
    t0 = std::chrono::steady_clock::now();
    const AnyVolume slab = ReadVolumeRegion(c.spec, z0, z1);
    const double ts = Seconds(t0);
    const double slab_mib = mib * static_cast<double>(z1 - z0) / static_cast<double>(edge);
    const double file_mib = static_cast<double>(std::filesystem::file_size(c.spec)) / (1024.0 * 1024.0);
    std::printf("%-14s %8.0f/s %8.0f/s %8.0f/s %14.1f %10.2f\n", c.name, mib / tw, mib / tr, slab_mib / ts, file_mib,
                mib / file_mib);
    if (!(std::get<VolumeU16>(back).storage() == v.storage())) std::printf("  MISMATCH in %s\n", c.name);
  }
  std::filesystem::remove_all(dir);
  return 0;
}
