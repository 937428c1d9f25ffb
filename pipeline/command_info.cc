// tomosinter info FILE...: what a volume or an experiment file contains.
#include <cstdio>

#include "io/describe.h"
#include "pipeline/commands.h"

namespace tomosinter::pipeline {

void AddInfoCommand(CLI::App& app, const GlobalFlags&, Action* action) {
  CLI::App* sub = app.add_subcommand(
      "info", "Describe a volume (shape, dtype, voxel size, grey range) or an experiment file");
  auto files = std::make_shared<std::vector<std::string>>();
  auto raw_shape = std::make_shared<std::string>();
  auto raw_dtype = std::make_shared<std::string>();
  auto voxel = std::make_shared<double>(0.0);
  sub->add_option("FILE", *files, "Volume spec (TIFF, folder, EDF, raw, .vol, file.h5[:/path], NRRD, MHA) "
                                  "or experiment file")->required();
  sub->add_option("--raw-shape", *raw_shape, "Raw volumes: X,Y,Z (x fastest)");
  sub->add_option("--raw-dtype", *raw_dtype, "Raw volumes: uint8, uint16 or float32");
  sub->add_option("--voxel-size", *voxel, "Voxel size in metres where the file has none");
  sub->callback([=] {
    *action = [=]() -> int {
      ReadOptions ro;
      ro.allow_unknown_voxel_size = true;
      if (!raw_shape->empty()) ro.raw_shape = ParseShape(*raw_shape);
      if (!raw_dtype->empty()) ro.raw_dtype = ParseDType(*raw_dtype);
      if (*voxel != 0.0) ro.voxel_size_m = *voxel;
      ro.Check();
      for (const auto& f : *files) {
        const std::string text = DescribeFile(f, ro);
        std::fputs(text.c_str(), stdout);
      }
      return 0;
    };
  });
}

}  // namespace tomosinter::pipeline
