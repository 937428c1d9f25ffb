# core: types, units, volume, particle and contact sets, scans, curves, heating, materials,
# measurements, errors, logging, progress. Depends on Eigen (and spdlog privately) only.
tomosinter_add_library(NAME core
  SRCS contacts.cc curve.cc heating.cc log.cc markers.cc material.cc measure.cc particles.cc scan.cc
       volume.cc
  PUBLIC_LINK Eigen3::Eigen
  PRIVATE_LINK spdlog::spdlog fmt::fmt)
