#include "pipeline/phantom_run.h"

#include <algorithm>
#include <cstdio>
#include <memory>
#include <filesystem>
#include <sstream>

#include "core/error.h"
#include "io/store.h"
#include "io/volume_io.h"
#include "io/xdmf.h"
#include "dem/simulator.h"
#include "pipeline/csv.h"
#include "pipeline/option_reader.h"
#include "pipeline/scene_options.h"

namespace tomosinter::pipeline {

namespace {
std::string Name(const char* prefix, std::size_t k) {
  char b[48];
  std::snprintf(b, sizeof b, "%s_%04zu", prefix, k);
  return b;
}

Table MotionTable(const phantom::ScanMotion& m) {
  Table t;
  t.columns = {"id", "dx", "dy", "dz", "qw", "qx", "qy", "qz", "rolled_over", "rolling_angle"};
  t.units = {"", "m", "m", "m", "", "", "", "", "", "rad"};
  t.values.assign(t.columns.size(), {});
  for (std::size_t k = 0; k < m.id.size(); ++k) {
    const Vec3& d = m.translation_m[k];
    const Quat& q = m.rotation[k];
    const double row[] = {static_cast<double>(m.id[k]), d.x(), d.y(), d.z(), q.w(), q.x(), q.y(), q.z(),
                          static_cast<double>(m.rolled_over[k]), m.rolling_angle_rad[k]};
    for (std::size_t c = 0; c < t.columns.size(); ++c) t.values[c].push_back(row[c]);
  }
  return t;
}
// One row per scan: the rigid stage motion, sample frame -> scan frame (phantom::SampleFrame).
Table FrameTable(const phantom::SeriesTruth& truth) {
  Table t;
  t.columns = {"scan", "time", "drift_x", "drift_y", "drift_z", "qw", "qx", "qy", "qz",
               "centre_x", "centre_y", "centre_z"};
  t.units = {"", "s", "m", "m", "m", "", "", "", "", "m", "m", "m"};
  t.values.assign(t.columns.size(), {});
  for (std::size_t k = 0; k < truth.frame.size(); ++k) {
    const phantom::SampleFrame& f = truth.frame[k];
    const double row[] = {static_cast<double>(k), truth.series.scans[k].info.time_s,
                          f.drift_m.x(), f.drift_m.y(), f.drift_m.z(),
                          f.rotation.w(), f.rotation.x(), f.rotation.y(), f.rotation.z(),
                          f.centre_m.x(), f.centre_m.y(), f.centre_m.z()};
    for (std::size_t c = 0; c < t.columns.size(); ++c) t.values[c].push_back(row[c]);
  }
  return t;
}

// The sample-frame state of one scan (the DEM or kinematic state before the stage motion).
Table SampleTable(const ParticleSet& p) {
  Table t;
  t.columns = {"id", "x", "y", "z", "qw", "qx", "qy", "qz", "radius"};
  t.units = {"", "m", "m", "m", "", "", "", "", "m"};
  t.values.assign(t.columns.size(), {});
  for (std::int64_t k = 0; k < p.size(); ++k) {
    const Vec3& x = p.position_m[k];
    const Quat& q = p.world_from_particle[k];
    const double row[] = {static_cast<double>(p.id[k]), x.x(), x.y(), x.z(), q.w(), q.x(), q.y(), q.z(),
                          p.radius_m[k]};
    for (std::size_t c = 0; c < t.columns.size(); ++c) t.values[c].push_back(row[c]);
  }
  return t;
}
}  // namespace

std::string RunPhantom(const PhantomRunOptions& run, const ProgressCallback& progress) {
  OptionReader reader = OptionReader::FromFile(run.scene_path);
  PhantomScene scene;
  scene.series.render.apply_imaging = true;  // a scan, not a solid-fraction map, unless said otherwise
  ReadPhantomScene(reader.Table("phantom"), &scene);
  for (const auto& other : {"title", "segmentation", "simulate", "track", "calibrate", "report", "run"})
    reader.Declare(other);
  reader.RejectUnknown();
  if (run.threads > 0) {
    scene.packing.num_threads = run.threads;
    scene.series.render.num_threads = run.threads;
  }
  if (!scene.packing.sizes.csv_path.empty() &&
      std::filesystem::path(scene.packing.sizes.csv_path).is_relative())
    scene.packing.sizes.csv_path =
        (std::filesystem::path(run.scene_path).parent_path() / scene.packing.sizes.csv_path).string();
  scene.Check();

  std::ostringstream report;
  ParticleSet packing;
  if (!scene.packing_csv.empty()) {
    std::string path = scene.packing_csv;
    if (std::filesystem::path(path).is_relative())
      path = (std::filesystem::path(run.scene_path).parent_path() / path).string();
    packing = ReadParticlesCsv(path);
    report << "packing: " << packing.size() << " spheres from " << path << "\n";
  } else {
    phantom::PackingSummary summary;
    packing = phantom::GeneratePacking(scene.packing, &summary, progress);
    report << "packing: " << summary.BriefReport() << "\n";
  }
  if (scene.initial_radius_scale != 1.0) {
    // Pre-sintered start: near neighbours overlap slightly and get necks (series.initial_neck_ratio).
    for (double& r : packing.radius_m) r *= scene.initial_radius_scale;
    report << "radii scaled by " << scene.initial_radius_scale << " (pre-sintered start)\n";
  }

  phantom::MotionCallback motion;
  std::shared_ptr<dem::Simulator> simulator;
  if (scene.motion == "dem") {
    // The DEM moves the particles between scans; one simulator carries its state (necks, velocities)
    // from scan to scan. Its time starts at the series' start time.
    dem::Scene dem_scene;
    dem_scene.particles = packing;
    std::fill(dem_scene.particles.material.begin(), dem_scene.particles.material.end(), 0);
    dem_scene.materials = {scene.dem_material};
    dem_scene.schedule = scene.series.Schedule();
    dem::SimulationOptions o = scene.dem;
    o.end_time_s = scene.series.start_time_s + scene.series.scan_interval_s * (scene.series.num_scans - 1);
    if (o.end_time_s <= 0) o.end_time_s = 1.0;
    o.record_frames = false;
    simulator = std::make_shared<dem::Simulator>(dem_scene, o);
    motion = [simulator, &scene](const ParticleSet& previous, double, double t1) {
      simulator->AdvanceTo(t1 - scene.series.start_time_s);
      ParticleSet next = dem::ToParticleSet(simulator->state());
      // Keep the previous set's order and non-DEM columns; take positions, orientations, radii.
      ParticleSet out = previous;
      for (std::int64_t k = 0; k < out.size(); ++k) {
        const ParticleIndex j = next.IndexOf(out.id[k]);
        if (j < 0) continue;
        out.position_m[k] = next.position_m[j];
        out.world_from_particle[k] = next.world_from_particle[j];
        out.radius_m[k] = next.radius_m[j];
      }
      return out;
    };
    report << "motion: sintering DEM (" << o.integrator << ", " << scene.dem_material.name
           << ", delta_b_D_b0 = " << scene.dem_material.delta_b_D_b0 << " m^3/s)\n";
  }
  const phantom::MotionOptions& stage = scene.series.motion;
  if (stage.drift_per_scan_m.norm() > 0 || stage.sample_rotation_deg_per_scan != 0)
    report << "stage motion per scan: drift (" << stage.drift_per_scan_m.x() << ", "
           << stage.drift_per_scan_m.y() << ", " << stage.drift_per_scan_m.z() << ") m, rotation "
           << stage.sample_rotation_deg_per_scan << " deg\n";
  const phantom::SeriesTruth truth = phantom::GenerateSeriesTruth(packing, scene.series, motion);
  ExperimentMetadata meta;
  meta.title = "tomosinter phantom series from " + std::filesystem::path(run.scene_path).filename().string();
  meta.extra["generator"] = "tomosinter phantom";
  meta.extra["scene"] = run.scene_path;
  EnsureParentFolder(run.output_path);
  ExperimentStore store = ExperimentStore::Create(run.output_path, meta);
  store.WriteStageOptions("phantom", reader.ToToml());
  store.WriteHeatingSchedule(scene.series.Schedule());
  const std::size_t n = truth.series.scans.size();
  for (std::size_t k = 0; k < n; ++k) {
    if (progress) {
      ProgressEvent e{"render", static_cast<double>(k) / static_cast<double>(n),
                      "scan " + std::to_string(k + 1) + "/" + std::to_string(n)};
      progress(e);
    }
    const Scan& t = truth.series.scans[k];
    // Slab by slab: the peak memory is the stored volume plus one float slab.
    const AnyVolume stored = phantom::RenderSeriesScanOutput(truth, k, scene.series, scene.output);
    Scan info_only;
    info_only.info = t.info;
    store.WriteScan(static_cast<std::int64_t>(k), info_only);
    store.WriteScanVolume(static_cast<std::int64_t>(k), stored);
    store.WriteTruthScan(static_cast<std::int64_t>(k), t);
    if (k > 0) store.WriteTruthMotion(Name("scan", k), MotionTable(truth.motion[k]));
    store.WriteTruthMotion(Name("sample", k), SampleTable(truth.sample[k]));
    if (!run.tiff_dir.empty()) {
      std::filesystem::create_directories(run.tiff_dir);
      WriteVolume(stored, run.tiff_dir + "/" + Name("scan", k) + ".tif");
    }
    if (!run.csv_dir.empty()) {
      const std::string d = run.csv_dir + "/" + Name("scan", k);
      WriteFileAtomic(d + "/particles.csv", ParticlesCsv(t.particles, t.info.voxel_size_m, t.info.origin_m));
      WriteFileAtomic(d + "/contacts.csv", ContactsCsv(t.contacts));
    }
    report << Name("scan", k) << ": t = " << t.info.time_s << " s, T = " << t.info.temperature_K
           << " K, " << t.particles.size() << " spheres, " << t.contacts.size() << " contacts, "
           << t.markers.size() << " markers, density " << t.density_voxels << "\n";
  }
  store.WriteTruthMotion("frame", FrameTable(truth));
  if (progress) progress(ProgressEvent{"render", 1.0, "done"});
  store.Commit();
  store.Close();
  WriteXdmf(run.output_path, std::filesystem::path(run.output_path).replace_extension(".xdmf").string());
  return report.str();
}

}  // namespace tomosinter::pipeline
