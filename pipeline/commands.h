// Internal to pipeline/: each subcommand registers itself on the CLI11 app. Not a public header.
#pragma once

#include <functional>
#include <string>

#include <CLI/CLI.hpp>

namespace tomosinter::pipeline {

// Global flags shared by all subcommands.
struct GlobalFlags {
  int threads = 0;          // 0 = all cores
  std::string log_level = "warn";
  bool quiet = false;       // no progress output
};

// Each Add*Command registers a subcommand; its callback stores the action in *action.
using Action = std::function<int()>;
void AddInfoCommand(CLI::App& app, const GlobalFlags& flags, Action* action);
void AddPhantomCommand(CLI::App& app, const GlobalFlags& flags, Action* action);
void AddSegmentCommand(CLI::App& app, const GlobalFlags& flags, Action* action);
void AddSimulateCommand(CLI::App& app, const GlobalFlags& flags, Action* action);
void AddPendingCommands(CLI::App& app, const GlobalFlags& flags, Action* action);

}  // namespace tomosinter::pipeline
