#include "pipeline/cli.h"

int main(int argc, char** argv) { return tomosinter::pipeline::RunCli(argc, argv); }
