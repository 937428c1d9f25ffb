// The typed function behind `tomosinter simulate` (the CLI only parses into SimulateInputs).
#pragma once

#include <string>
#include <vector>

#include "core/log.h"
#include "dem/simulator.h"

namespace tomosinter::pipeline {

// Where the packing, materials and schedule come from, and command-line overrides. Command-line
// values win over the scene file's.
struct SimulateInputs {
  std::string scene_path;            // optional TOML scene with a [simulate] table
  std::string particles_csv;         // id,x,y,z,r (m)
  std::string contacts_csv;          // i,j[,overlap],neck_radius (m); measured necks seed a0
  std::string experiment;            // or: a segmented scan of this experiment file
  int scan_index = 0;                //     ... this scan
  std::string material = "copper";   // preset name
  std::vector<std::string> sets;     // KEY=VALUE material or simulation options
  double temperature_K = 0.0;        // isothermal temperature (0 = from the scene / options)
  std::string schedule_csv;          // time,temperature (s, K)
  double until_time_s = 0.0;         // end time (0 = from the scene / options)
  double until_density = 0.0;        // stop at this relative density (0 = off)
  std::string integrator;            // "" = from the scene / options
  int frames = 0;                    // 0 = from the scene / options
  bool log_frames = false;
  int threads = 0;
};

struct SimulateOutputs {
  dem::SimulationResult result;
  std::string options_toml;  // the options actually used, as a scene file fragment
};

// Builds the scene and options (validated) and runs the simulation. Throws InputError/OptionError
// naming the file, the key and the constraint.
SimulateOutputs RunSimulation(const SimulateInputs& inputs, const ProgressCallback& progress = {});

// Scene and options without running (for tests and `run`).
void BuildSimulation(const SimulateInputs& inputs, dem::Scene* scene, dem::SimulationOptions* options,
                     std::string* options_toml);

}  // namespace tomosinter::pipeline
