tomosinter_add_test(NAME phantom_tests
  SRCS packing_test.cc render_test.cc series_test.cc
  LINK tomosinter::phantom)
