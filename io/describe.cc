#include "io/describe.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "io/store.h"

namespace tomosinter {
namespace {

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (std::size_t k = 0; k < v.size(); ++k) s += (k ? ", " : "") + v[k];
  return s.empty() ? "none" : s;
}

std::string DescribeStore(const std::string& path) {
  const ExperimentStore store = ExperimentStore::Open(path);
  std::ostringstream os;
  os.precision(6);
  const ExperimentMetadata m = store.ReadMetadata();
  os << "experiment store: " << path << " (schema " << kStoreSchemaName << " v" << kStoreSchemaVersion << ")\n";
  os << "  title: " << (m.title.empty() ? "-" : m.title) << "\n  created: " << m.created
     << "\n  tomosinter version: " << m.tomosinter_version << "\n";
  for (const auto& [k, v] : m.extra) os << "  " << k << ": " << v << "\n";
  auto scans = [&](const char* label, std::int64_t n, bool truth) {
    os << "  " << label << ": " << n << "\n";
    for (std::int64_t k = 0; k < n; ++k) {
      const Scan s = truth ? store.ReadTruthScan(k) : store.ReadScan(k);
      os << "    " << (s.info.name.empty() ? "scan " + std::to_string(k) : s.info.name) << ": t = " << s.info.time_s
         << " s, T = " << s.info.temperature_K << " K, particles " << s.particles.size() << ", contacts "
         << s.contacts.size() << ", markers " << s.markers.size();
      if (!std::isnan(s.density_voxels)) os << ", density (grey levels) " << s.density_voxels;
      if (!std::isnan(s.density_particles)) os << ", density (spheres) " << s.density_particles;
      if (!std::isnan(s.coordination_all)) os << ", Z " << s.coordination_all;
      if (!truth) os << (store.HasScanVolume(k) ? ", volume" : ", no volume");
      os << "\n";
    }
  };
  scans("scans", store.NumScans(), false);
  scans("truth scans", store.NumTruthScans(), true);
  os << "  truth motion: " << Join(store.TruthMotionNames()) << "\n";
  if (store.HasTracks()) {
    const Tracks t = store.ReadTracks();
    os << "  tracks: " << t.num_tracks() << " tracks x " << t.num_scans << " scans\n";
  } else {
    os << "  tracks: none\n";
  }
  const auto sims = store.SimulationNames();
  os << "  simulations: " << sims.size() << "\n";
  for (const auto& s : sims) {
    os << "    " << s << ": frames " << store.NumSimulationFrames(s) << ", curves " << Join(store.SimulationCurveNames(s))
       << "\n";
  }
  os << "  curves: " << Join(store.CurveNames()) << "\n";
  const auto cals = store.CalibrationNames();
  os << "  calibration: " << (cals.empty() ? "none" : "") << "\n";
  for (const auto& c : cals) {
    const CalibrationResult r = store.ReadCalibration(c);
    os << "    " << c << ":";
    for (std::size_t k = 0; k < r.parameter_names.size(); ++k) {
      os << " " << r.parameter_names[k] << " = " << r.values[k];
      if (r.covariance.size() == r.values.size() * r.values.size()) {
        os << " +- " << std::sqrt(std::max(0.0, r.covariance[k * r.values.size() + k]));
      }
    }
    os << "\n";
  }
  os << "  stage options: " << Join(store.StageNames()) << "\n";
  return os.str();
}

std::string DescribeVolume(const std::string& spec, ReadOptions options) {
  options.allow_unknown_voxel_size = true;
  const VolumeReader reader(spec, options);
  const VolumeInfo& info = reader.info();
  std::ostringstream os;
  os.precision(6);
  os << "volume: " << spec << "\n  format: " << info.format;
  if (!info.dataset.empty()) os << ", dataset " << info.dataset;
  os << ", " << info.num_files << (info.num_files == 1 ? " file" : " files") << "\n";
  os << "  shape: " << info.shape.ToString() << " (x, y, z), dtype " << DTypeName(info.dtype) << "\n";
  os << "  voxel size: ";
  if (info.voxel_size_m > 0.0) os << info.voxel_size_m << " m" << (info.voxel_size_from_file ? " (from the file)" : " (from the options)");
  else os << "unknown";
  os << "\n";
  // Statistics slab by slab (bounded memory).
  const std::int64_t slab = std::max<std::int64_t>(1, (std::int64_t{64} << 20) / std::max<std::int64_t>(1, info.shape.nx * info.shape.ny * 4));
  double mn = std::numeric_limits<double>::infinity(), mx = -mn, sum = 0.0, sum2 = 0.0;
  std::int64_t finite = 0, nan = 0, inf = 0;
  for (std::int64_t z0 = 0; z0 < info.shape.nz; z0 += slab) {
    const std::int64_t z1 = std::min(info.shape.nz, z0 + slab);
    const VolumeStats s = ComputeStats(reader.Read(z0, z1));
    const std::int64_t n = s.num_voxels - s.num_nan - s.num_inf;
    nan += s.num_nan;
    inf += s.num_inf;
    if (n > 0) {
      mn = std::min(mn, s.min);
      mx = std::max(mx, s.max);
      sum += s.mean * static_cast<double>(n);
      sum2 += (s.stddev * s.stddev + s.mean * s.mean) * static_cast<double>(n);
      finite += n;
    }
  }
  if (finite > 0) {
    const double mean = sum / static_cast<double>(finite);
    os << "  values: min " << mn << ", max " << mx << ", mean " << mean << ", stddev "
       << std::sqrt(std::max(0.0, sum2 / static_cast<double>(finite) - mean * mean));
  } else {
    os << "  values: no finite voxel";
  }
  os << ", NaN " << nan << ", Inf " << inf << "\n";
  return os.str();
}

}  // namespace

std::string DescribeFile(const std::string& path, const ReadOptions& options) {
  if (ExperimentStore::IsStore(path)) return DescribeStore(path);
  return DescribeVolume(path, options);
}

}  // namespace tomosinter
