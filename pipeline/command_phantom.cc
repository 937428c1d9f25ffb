// tomosinter phantom SCENE.toml -o SERIES.h5: a packing and a synthetic scan series with known truth.
#include <cstdio>
#include <filesystem>

#include "core/error.h"
#include "core/log.h"
#include "io/store.h"
#include "io/volume_io.h"
#include "io/xdmf.h"
#include "pipeline/commands.h"
#include "pipeline/csv.h"
#include "pipeline/option_reader.h"
#include "pipeline/phantom_run.h"

namespace tomosinter::pipeline {

void AddPhantomCommand(CLI::App& app, const GlobalFlags& flags, Action* action) {
  CLI::App* sub = app.add_subcommand(
      "phantom", "Generate a packing and a synthetic scan series with known truth from a scene file");
  auto scene = std::make_shared<std::string>();
  auto output = std::make_shared<std::string>();
  auto tiff_dir = std::make_shared<std::string>();
  auto csv_dir = std::make_shared<std::string>();
  sub->add_option("SCENE", *scene, "Scene file (TOML) with a [phantom] table")->required();
  sub->add_option("-o,--output", *output, "Series file to write (HDF5: volumes and truth)")->required();
  sub->add_option("--tiff", *tiff_dir, "Also write each scan as DIR/scan_NNNN.tif (multi-page)");
  sub->add_option("--csv", *csv_dir, "Also write the truth as DIR/scan_NNNN/{particles,contacts}.csv");
  sub->callback([=, &flags] {
    *action = [=, &flags]() -> int {
      ProgressReporter reporter(flags.quiet);
      PhantomRunOptions run;
      run.scene_path = *scene;
      run.output_path = *output;
      run.tiff_dir = *tiff_dir;
      run.csv_dir = *csv_dir;
      run.threads = flags.threads;
      const std::string report = RunPhantom(run, reporter.Callback());
      reporter.Finish();
      if (!flags.quiet) std::fputs(report.c_str(), stderr);
      return 0;
    };
  });
}

}  // namespace tomosinter::pipeline
