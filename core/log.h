// Logging facade and progress reporting. Libraries never print: they log through these functions
// (spdlog underneath, configured once by the CLI) and report progress through a callback.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <string>

namespace tomosinter {

enum class LogLevel { kTrace, kDebug, kInfo, kWarn, kError, kOff };
LogLevel ParseLogLevel(const std::string& name);  // trace|debug|info|warn|error|off
void SetLogLevel(LogLevel level);
void LogDebug(const std::string& msg);
void LogInfo(const std::string& msg);
void LogWarn(const std::string& msg);
void LogError(const std::string& msg);

// What a long-running stage reports. `fraction` in [0, 1] (or < 0 when unknown); `message` is a short
// status ("t = 12.3 s, density 0.634").
struct ProgressEvent {
  std::string stage;
  double fraction = -1.0;
  std::string message;
};

// Called with each event; return false to ask the stage to stop early (it then returns its partial
// summary with a "stopped" termination).
using ProgressCallback = std::function<bool(const ProgressEvent&)>;

// A progress sink for the CLI: draws a bar with ETA on a terminal (stderr is a tty), plain lines at
// most every `min_interval_s` otherwise, nothing when quiet.
class ProgressReporter {
 public:
  explicit ProgressReporter(bool quiet = false, double min_interval_s = 2.0);
  ~ProgressReporter();
  ProgressCallback Callback();
  void Finish();  // ends the bar line

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace tomosinter
