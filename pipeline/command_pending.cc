// Subcommands whose stages are not built yet: they say so and exit with code 3.
#include "core/error.h"
#include "pipeline/commands.h"

namespace tomosinter::pipeline {

void AddPendingCommands(CLI::App& app, const GlobalFlags&, Action* action) {
  struct Pending {
    const char* name;
    const char* help;
    const char* why;
  };
  static const Pending pending[] = {
      {"track", "Track particles and marker holes across scans (rotation, rolling, h/d)",
       "the tracking stage is not implemented yet; 'segment' gives per-scan particles and contacts"},
      {"calibrate", "Fit delta_b_D_b0 (and Q_b) so simulated densification matches the measured one",
       "the calibration stage is not implemented yet"},
      {"run", "Run the stages a scene file enables, with caching, and write the report",
       "the pipeline runner is not implemented yet; run 'phantom', 'segment' and 'simulate' one by one"},
      {"report", "Write the report (plots of simulation beside measurement) from an experiment file",
       "the report is not implemented yet; 'info' summarises an experiment file"},
  };
  for (const auto& p : pending) {
    CLI::App* sub = app.add_subcommand(p.name, std::string(p.help) + " [not available yet]");
    sub->allow_extras();
    const std::string why = std::string(p.name) + ": " + p.why;
    sub->callback([action, why] { *action = [why]() -> int { throw NotImplementedError(why); }; });
  }
}

}  // namespace tomosinter::pipeline
