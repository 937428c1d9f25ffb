# Benchmarks (Release build): each prints its figures. One folder per library.
foreach(stage io phantom segmentation dem)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${stage}/CMakeLists.txt)
    add_subdirectory(${stage})
  endif()
endforeach()
