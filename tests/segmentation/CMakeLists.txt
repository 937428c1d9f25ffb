tomosinter_add_test(NAME segmentation_tests
  SRCS edt_test.cc refine_test.cc segment_test.cc cases_test.cc overlay_test.cc binning_test.cc necks_test.cc necks_model_test.cc hole_model_test.cc hole_search_test.cc border_test.cc polarity_test.cc neighbours_test.cc
  LINK segmentation phantom)

# The whole segment command on a phantom from an independent generator (numpy/scipy; see the script).
add_test(NAME segmentation_independent_phantom
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/independent_phantom_test.py $<TARGET_FILE:tomosinter>
          ${PROJECT_SOURCE_DIR}/scripts)
set_tests_properties(segmentation_independent_phantom PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
