#include "core/log.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <mutex>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "core/error.h"

namespace tomosinter {
namespace {
std::shared_ptr<spdlog::logger> Logger() {
  static std::shared_ptr<spdlog::logger> logger = [] {
    auto l = spdlog::stderr_color_mt("tomosinter");
    l->set_pattern("[%H:%M:%S %^%l%$] %v");
    l->set_level(spdlog::level::warn);
    return l;
  }();
  return logger;
}
}  // namespace

LogLevel ParseLogLevel(const std::string& n) {
  if (n == "trace") return LogLevel::kTrace;
  if (n == "debug") return LogLevel::kDebug;
  if (n == "info") return LogLevel::kInfo;
  if (n == "warn" || n == "warning") return LogLevel::kWarn;
  if (n == "error") return LogLevel::kError;
  if (n == "off") return LogLevel::kOff;
  throw OptionError("log level = " + n + ". Violated constraint: one of trace, debug, info, warn, error, off");
}

void SetLogLevel(LogLevel level) {
  static const spdlog::level::level_enum map[] = {spdlog::level::trace, spdlog::level::debug,
                                                   spdlog::level::info,  spdlog::level::warn,
                                                   spdlog::level::err,   spdlog::level::off};
  Logger()->set_level(map[static_cast<int>(level)]);
}
void LogDebug(const std::string& m) { Logger()->debug(m); }
void LogInfo(const std::string& m) { Logger()->info(m); }
void LogWarn(const std::string& m) { Logger()->warn(m); }
void LogError(const std::string& m) { Logger()->error(m); }

struct ProgressReporter::Impl {
  bool quiet = false;
  bool tty = false;
  double min_interval_s = 2.0;
  bool drew = false;
  std::mutex mu;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last{};
  std::string last_stage;
};

ProgressReporter::ProgressReporter(bool quiet, double min_interval_s) : impl_(std::make_shared<Impl>()) {
  impl_->quiet = quiet;
  impl_->tty = isatty(fileno(stderr)) != 0;
  impl_->min_interval_s = min_interval_s;
}

ProgressReporter::~ProgressReporter() { Finish(); }

ProgressCallback ProgressReporter::Callback() {
  std::shared_ptr<Impl> impl = impl_;
  return [impl](const ProgressEvent& e) {
    if (impl->quiet) return true;
    std::lock_guard<std::mutex> lock(impl->mu);
    const auto now = std::chrono::steady_clock::now();
    if (e.stage != impl->last_stage) {
      impl->start = now;
      impl->last = {};
      if (impl->drew && impl->tty) std::fputc('\n', stderr);
      impl->drew = false;
      impl->last_stage = e.stage;
    }
    const double since_last = std::chrono::duration<double>(now - impl->last).count();
    const bool done = e.fraction >= 1.0;
    const double interval = impl->tty ? 0.1 : impl->min_interval_s;
    if (!done && impl->last != std::chrono::steady_clock::time_point{} && since_last < interval)
      return true;
    impl->last = now;
    const double elapsed = std::chrono::duration<double>(now - impl->start).count();
    std::string eta;
    if (e.fraction > 0.0 && e.fraction < 1.0) {
      const double rem = elapsed * (1.0 - e.fraction) / e.fraction;
      char buf[32];
      std::snprintf(buf, sizeof buf, " ETA %.0fs", rem);
      eta = buf;
    }
    if (impl->tty) {
      const int width = 30;
      const int filled = e.fraction < 0 ? 0 : static_cast<int>(std::round(std::min(1.0, e.fraction) * width));
      std::string bar(filled, '#');
      bar.resize(width, '.');
      std::fprintf(stderr, "\r%-10s [%s] %5.1f%%%s %s\033[K", e.stage.c_str(), bar.c_str(),
                   e.fraction < 0 ? 0.0 : 100.0 * e.fraction, eta.c_str(), e.message.c_str());
      impl->drew = true;
    } else {
      std::fprintf(stderr, "%s: %5.1f%%%s %s\n", e.stage.c_str(),
                   e.fraction < 0 ? 0.0 : 100.0 * e.fraction, eta.c_str(), e.message.c_str());
    }
    std::fflush(stderr);
    return true;
  };
}

void ProgressReporter::Finish() {
  if (!impl_) return;
  std::lock_guard<std::mutex> lock(impl_->mu);
  if (impl_->drew && impl_->tty) std::fputc('\n', stderr);
  impl_->drew = false;
}

}  // namespace tomosinter
