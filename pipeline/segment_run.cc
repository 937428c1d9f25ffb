#include "pipeline/segment_run.h"

#include <filesystem>

#include "core/error.h"
#include "io/store.h"
#include "io/volume_io.h"
#include "pipeline/option_reader.h"
#include "pipeline/scene_options.h"

namespace tomosinter::pipeline {

std::vector<SegmentedScan> RunSegmentation(
    const SegmentInputs& in, const ProgressCallback& progress,
    const std::function<void(std::size_t, const SegmentedScan&, const AnyVolume&)>& on_scan, std::string* options_toml) {
  if (in.volumes.empty()) throw OptionError("segment: no volume given");
  SegmentationOptions options;
  if (!in.scene_path.empty()) {
    OptionReader reader = OptionReader::FromFile(in.scene_path);
    ReadSegmentationOptions(reader.Table("segmentation"), &options);
    // A scene for the whole pipeline may hold other stages' tables: only [segmentation] is read here.
    for (const auto& other : {"title", "phantom", "simulate", "track", "calibrate", "report", "run"})
      reader.Declare(other);
    reader.RejectUnknown();
  }
  if (in.threads > 0) options.threads = in.threads;
  options.Check();
  if (options_toml) *options_toml = SegmentationOptionsToml(options);

  ReadOptions ro;
  if (in.voxel_size_m != 0.0) ro.voxel_size_m = in.voxel_size_m;
  if (!in.raw_shape.empty()) ro.raw_shape = ParseShape(in.raw_shape);
  if (!in.raw_dtype.empty()) ro.raw_dtype = ParseDType(in.raw_dtype);
  ro.Check();

  // The scans to segment: (volume loader, info).
  struct Job {
    std::function<AnyVolume()> load;
    ScanInfo info;
  };
  std::vector<Job> jobs;
  const bool from_store = in.volumes.size() == 1 && std::filesystem::is_regular_file(in.volumes[0]) &&
                          ExperimentStore::IsStore(in.volumes[0]);
  if (from_store) {
    const std::string path = in.volumes[0];
    const ExperimentStore store = ExperimentStore::Open(path);
    const std::int64_t n = store.NumScans();
    if (n == 0) throw FileError(path, "experiment file has no scans to segment");
    for (std::int64_t k = 0; k < n; ++k) {
      if (!store.HasScanVolume(k))
        throw FileError(path, "scan " + std::to_string(k) + " has no volume (stored or linked)");
      Job j;
      j.info = store.ReadScan(k).info;
      j.load = [path, k, ro] { return ExperimentStore::Open(path).ReadScanVolume(k, ro); };
      jobs.push_back(std::move(j));
    }
    if (!in.times_s.empty())
      throw OptionError("segment: --times given, but " + path + " carries the scan times already");
  } else {
    if (!in.times_s.empty() && in.times_s.size() != in.volumes.size())
      throw OptionError("segment: " + std::to_string(in.times_s.size()) + " times for " +
                        std::to_string(in.volumes.size()) + " volumes (need one time per volume)");
    if (in.times_s.empty() && in.volumes.size() > 1)
      LogWarn("segment: no --times given; scans get times 0, 1, 2, ... s");
    for (std::size_t k = 0; k < in.volumes.size(); ++k) {
      Job j;
      j.info.name = "scan_" + std::to_string(k);
      j.info.time_s = in.times_s.empty() ? static_cast<double>(k) : in.times_s[k];
      j.info.source = in.volumes[k];
      const std::string spec = in.volumes[k];
      j.load = [spec, ro] { return ReadVolume(spec, ro); };
      jobs.push_back(std::move(j));
    }
    for (std::size_t k = 1; k < jobs.size(); ++k)
      if (!(jobs[k].info.time_s > jobs[k - 1].info.time_s))
        throw OptionError("segment: --times must increase (" + std::to_string(jobs[k].info.time_s) +
                          " after " + std::to_string(jobs[k - 1].info.time_s) + ")");
  }

  std::vector<SegmentedScan> out;
  for (std::size_t k = 0; k < jobs.size(); ++k) {
    const AnyVolume volume = jobs[k].load();
    ProgressCallback scan_progress;
    if (progress) {
      scan_progress = [&, k](const ProgressEvent& e) {
        ProgressEvent ev = e;
        ev.stage = "scan " + std::to_string(k + 1) + "/" + std::to_string(jobs.size());
        ev.message = e.stage + (e.message.empty() ? "" : ": " + e.message);
        return progress(ev);
      };
    }
    SegmentationResult r = SegmentScan(volume, options, scan_progress);
    SegmentedScan s;
    s.scan = std::move(r.scan);
    s.scan.info = jobs[k].info;
    s.scan.info.shape = ShapeOfAny(volume);
    s.scan.info.voxel_size_m = VoxelSizeOfAny(volume);
    s.scan.info.origin_m = std::visit([](const auto& v) { return v.origin_m(); }, volume);
    s.summary = std::move(r.summary);
    if (on_scan) on_scan(k, s, volume);
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace tomosinter::pipeline
