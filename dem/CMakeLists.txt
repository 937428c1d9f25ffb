# dem: the sintering DEM (contact laws registered by name, implicit and explicit integrators).
# Depends on core only (+ OpenMP).
tomosinter_add_library(NAME dem
  SRCS coarsening.cc contact_law.cc integrators.cc linear_solver.cc network.cc neighbors.cc options.cc periodic_box.cc reduced_time.cc
       simulator.cc state.cc
  PUBLIC_LINK core
  PRIVATE_LINK OpenMP::OpenMP_CXX $<$<TARGET_EXISTS:tomosinter::cholmod>:tomosinter::cholmod>)
