#include "pipeline/cli.h"

#include <omp.h>

#include <cstdio>
#include <exception>
#include <string>

#include "core/error.h"
#include "core/log.h"
#include "pipeline/commands.h"

#ifndef TOMOSINTER_VERSION
#define TOMOSINTER_VERSION "unknown"
#endif

namespace tomosinter::pipeline {

int RunCli(int argc, char** argv) {
  CLI::App app{"tomosinter: from X-ray tomography series of sintering powders to sintering physics.\n"
               "Run 'tomosinter COMMAND --help' for the options of a command.",
               "tomosinter"};
  app.set_version_flag("--version", std::string("tomosinter ") + TOMOSINTER_VERSION);
  app.require_subcommand(1);
  GlobalFlags flags;
  app.add_option("--threads", flags.threads, "Number of threads (0 = all cores)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--log-level", flags.log_level, "trace, debug, info, warn, error or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
  app.add_flag("-q,--quiet", flags.quiet, "No progress output");

  Action action;
  AddInfoCommand(app, flags, &action);
  AddPhantomCommand(app, flags, &action);
  AddSegmentCommand(app, flags, &action);
  AddSimulateCommand(app, flags, &action);
  AddPendingCommands(app, flags, &action);
  // Global flags may also follow the subcommand.
  for (CLI::App* sub : app.get_subcommands({})) sub->fallthrough();

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "tomosinter: error: %s (see 'tomosinter --help')\n", e.what());
    return 2;
  }

  try {
    SetLogLevel(ParseLogLevel(flags.log_level));
    if (flags.threads > 0) omp_set_num_threads(flags.threads);
    return action ? action() : 2;
  } catch (const NotImplementedError& e) {
    std::fprintf(stderr, "tomosinter: not available yet: %s\n", e.what());
    return 3;
  } catch (const Error& e) {
    std::fprintf(stderr, "tomosinter: error: %s\n", e.what());
    return 1;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "tomosinter: error: out of memory (try --threads 1, a region, or slab mode)\n");
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tomosinter: internal error: %s\n", e.what());
    return 1;
  }
}

}  // namespace tomosinter::pipeline
