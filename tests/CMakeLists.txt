# One folder of tests per library; each folder's CMakeLists.txt is owned with its library.
foreach(stage core io phantom segmentation tracking dem calibration pipeline)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${stage}/CMakeLists.txt)
    add_subdirectory(${stage})
  endif()
endforeach()
