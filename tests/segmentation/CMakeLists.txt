tomosinter_add_test(NAME segmentation_tests
  SRCS edt_test.cc refine_test.cc segment_test.cc cases_test.cc overlay_test.cc binning_test.cc necks_test.cc necks_model_test.cc hole_model_test.cc hole_search_test.cc border_test.cc polarity_test.cc neighbours_test.cc
  LINK segmentation phantom)
