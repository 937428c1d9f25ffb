# pipeline: scene files, CSV tables, stage runners, CLI. The only layer that depends on all others.
tomosinter_add_library(NAME pipeline_base
  SRCS option_reader.cc csv.cc
  PUBLIC_LINK tomosinter::core
  PRIVATE_LINK PkgConfig::TOMLPP)

tomosinter_add_library(NAME pipeline
  SRCS cli.cc command_info.cc command_pending.cc command_phantom.cc command_segment.cc
       command_simulate.cc phantom_run.cc scene_phantom.cc scene_segmentation.cc segment_run.cc
       simulate_run.cc
  PUBLIC_LINK tomosinter::pipeline_base tomosinter::io tomosinter::phantom tomosinter::segmentation
              tomosinter::dem
  PRIVATE_LINK CLI11::CLI11 OpenMP::OpenMP_CXX)
target_compile_definitions(pipeline PRIVATE TOMOSINTER_VERSION="${PROJECT_VERSION}")

add_executable(tomosinter main.cc)
target_link_libraries(tomosinter PRIVATE tomosinter::pipeline)
tomosinter_warnings(tomosinter)
# The executable at the top of the build folder: build/tomosinter.
set_target_properties(tomosinter PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
