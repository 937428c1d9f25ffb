add_executable(bench_phantom bench_phantom.cc)
target_link_libraries(bench_phantom PRIVATE tomosinter::phantom)
tomosinter_warnings(bench_phantom)
