# phantom: packings and synthetic scan series with known truth. Depends on core (+ OpenMP).
tomosinter_add_library(NAME phantom
  SRCS imaging.cc inverse_opal.cc packing.cc render.cc series.cc solid.cc
  PUBLIC_LINK core OpenMP::OpenMP_CXX)
