# dem benchmark: final-density error against wall time for both integrators, and cost vs N.
add_executable(dem_bench dem_bench.cc)
target_link_libraries(dem_bench PRIVATE dem)
target_include_directories(dem_bench PRIVATE ${PROJECT_SOURCE_DIR})
tomosinter_warnings(dem_bench)
