// tomosinter segment VOLUME... -o EXPERIMENT.h5 [--csv DIR] [--overlays DIR]
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <utility>

#include "core/error.h"
#include "io/store.h"
#include "io/xdmf.h"
#include "pipeline/commands.h"
#include "pipeline/csv.h"
#include "pipeline/segment_run.h"
#include "segmentation/overlay.h"

namespace tomosinter::pipeline {

namespace {
std::string Fmt(double v) { return FormatNumber(v); }
std::string ScanDir(std::size_t k) {
  char b[32];
  std::snprintf(b, sizeof b, "scan_%04zu", k);
  return b;
}
}  // namespace

void AddSegmentCommand(CLI::App& app, const GlobalFlags& flags, Action* action) {
  CLI::App* sub = app.add_subcommand(
      "segment", "Find every sphere and neck of each scan: centres, radii, contacts, density, Z");
  auto in = std::make_shared<SegmentInputs>();
  auto output = std::make_shared<std::string>();
  auto csv_dir = std::make_shared<std::string>();
  auto overlay_dir = std::make_shared<std::string>();
  sub->add_option("VOLUME", in->volumes,
                  "Volume specs, one per scan (TIFF, folder, EDF, raw, .vol, file.h5[:/path], NRRD, "
                  "MHA), or one experiment/phantom file with scan volumes")->required();
  sub->add_option("--times", in->times_s, "Scan times (s), comma separated, one per volume")->delimiter(',');
  sub->add_option("--voxel-size", in->voxel_size_m, "Voxel size (m) where the files carry none");
  sub->add_option("--raw-shape", in->raw_shape, "Raw volumes: X,Y,Z (x fastest)");
  sub->add_option("--raw-dtype", in->raw_dtype, "Raw volumes: uint8, uint16 or float32");
  sub->add_option("--scene", in->scene_path, "Scene file (TOML) with a [segmentation] table");
  sub->add_option("-o,--output", *output, "Experiment file to write (HDF5)")->required();
  sub->add_option("--csv", *csv_dir, "Also write DIR/scans.csv and DIR/scan_NNNN/{particles,contacts}.csv");
  sub->add_option("--overlays", *overlay_dir, "Write PNG overlays of three slices per scan and a histogram");
  sub->callback([=, &flags] {
    *action = [=, &flags]() -> int {
      in->threads = flags.threads;
      ProgressReporter reporter(flags.quiet);
      EnsureParentFolder(*output);
      ExperimentStore store = ExperimentStore::Create(*output);
      std::string options_toml;
      std::ostringstream scans_csv;
      scans_csv << "scan,time,density,density_particles,coordination,coordination_interior,n_particles,"
                   "n_contacts,coordination_confirmed,coordination_interior_confirmed,n_ambiguous\n";
      Curve density{"relative_density", "1", {}, {}, {}};
      Curve density_p{"relative_density_particles", "1", {}, {}, {}};
      Curve coord{"coordination", "1", {}, {}, {}};
      auto on_scan = [&](std::size_t k, const SegmentedScan& s, const AnyVolume& volume) {
        if (!overlay_dir->empty()) {
          std::filesystem::create_directories(*overlay_dir);
          const std::string base = *overlay_dir + "/" + ScanDir(k);
          for (int axis : {2, 1, 0}) {
            OverlayOptions o;
            o.axis = axis;
            o.grey_lo = s.summary.grey.pore;
            o.grey_hi = s.summary.grey.solid;
            if (o.grey_lo > o.grey_hi) std::swap(o.grey_lo, o.grey_hi);
            o.scale = ShapeOfAny(volume).nx < 400 ? 3 : 1;
            WriteOverlayPng(volume, s.scan, o, base + "_" + "xyz"[axis] + ".png");
          }
          WriteHistogramPng(s.summary.histogram, s.summary.grey, base + "_histogram.png");
        }
        store.WriteScan(static_cast<std::int64_t>(k), s.scan);
        const double vox = s.scan.info.voxel_size_m;
        const auto& sc = s.scan;
        scans_csv << k << ',' << Fmt(sc.info.time_s) << ',' << Fmt(sc.density_voxels) << ','
                  << Fmt(sc.density_particles) << ',' << Fmt(sc.coordination_all) << ','
                  << Fmt(sc.coordination_interior) << ',' << sc.particles.size() << ','
                  << sc.contacts.size() << ',' << Fmt(sc.coordination_all_confirmed) << ','
                  << Fmt(sc.coordination_interior_confirmed) << ',' << s.summary.num_ambiguous << '\n';
        density.Add(sc.info.time_s, sc.density_voxels);
        density_p.Add(sc.info.time_s, sc.density_particles);
        coord.Add(sc.info.time_s, sc.coordination_all);
        if (!csv_dir->empty()) {
          const std::string d = *csv_dir + "/" + ScanDir(k);
          WriteFileAtomic(d + "/particles.csv", ParticlesCsv(sc.particles, vox, sc.info.origin_m));
          WriteFileAtomic(d + "/contacts.csv", ContactsCsv(sc.contacts));
          WriteFileAtomic(d + "/markers.csv", MarkersCsv(sc.markers));
          WriteFileAtomic(d + "/summary.txt", s.summary.BriefReport());
        }
        if (!flags.quiet) {
          reporter.Finish();
          // Ambiguous pairs (a gap or neck the data cannot decide) are in contacts.csv; Z counts each
          // with its contact probability, Z_confirmed leaves them out.
          const auto ambiguous = static_cast<long long>(s.summary.num_ambiguous);
          std::fprintf(stderr,
                       "scan %zu: %lld particles, %lld contacts (+%lld ambiguous), density %.4f, Z %.2f "
                       "(%.2f without the ambiguous pairs)\n",
                       k, static_cast<long long>(sc.particles.size()),
                       static_cast<long long>(sc.contacts.size()) - ambiguous, ambiguous, sc.density_voxels,
                       sc.coordination_all, sc.coordination_all_confirmed);
        }
        // Warnings (clipped data, too few pore voxels, no two-phase contrast, ...) also when quiet:
        // they say where the numbers above are not to be trusted.
        for (const std::string& w : s.summary.warnings) std::fprintf(stderr, "scan %zu: warning: %s\n", k, w.c_str());
      };
      RunSegmentation(*in, reporter.Callback(), on_scan, &options_toml);
      reporter.Finish();
      store.WriteStageOptions("segmentation", options_toml);
      for (const Curve* c : {&density, &density_p, &coord}) store.WriteCurve(*c);
      store.Commit();
      store.Close();
      WriteXdmf(*output, std::filesystem::path(*output).replace_extension(".xdmf").string());
      if (!csv_dir->empty()) {
        WriteFileAtomic(*csv_dir + "/scans.csv", scans_csv.str());
        WriteFileAtomic(*csv_dir + "/segmentation-options.toml", options_toml);
      }
      return 0;
    };
  });
}

}  // namespace tomosinter::pipeline
