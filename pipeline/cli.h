// The `tomosinter` command line: one function per subcommand that parses options and calls a typed
// library function (COLMAP's exe/colmap.cc pattern). Only this layer catches errors and prints them.
#pragma once

namespace tomosinter::pipeline {

// Runs the CLI; returns the process exit code (0 success, 1 error, 2 usage error).
int RunCli(int argc, char** argv);

}  // namespace tomosinter::pipeline
