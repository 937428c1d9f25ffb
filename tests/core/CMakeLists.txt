tomosinter_add_test(NAME core_test
  SRCS volume_test.cc particles_test.cc heating_test.cc material_test.cc measure_test.cc curve_test.cc
  LINK tomosinter::core)
