# io throughput: write/read/region-read of a synthetic volume in each writable format.
add_executable(io_bench io_bench.cc)
target_link_libraries(io_bench PRIVATE io)
tomosinter_warnings(io_bench)
