# pipeline: scene files, CSV tables, stage runners, CLI. The only layer that depends on all others.
tomosinter_add_library(NAME pipeline_base
  SRCS option_reader.cc csv.cc
  PUBLIC_LINK tomosinter::core
  PRIVATE_LINK PkgConfig::TOMLPP)
