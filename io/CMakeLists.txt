# io: volume formats (TIFF, EDF, raw/.vol, HDF5, NRRD, MetaImage), the HDF5 experiment store, XDMF and
# `info` summaries. HDF5, libtiff and zlib are private: no io public header includes them.
tomosinter_add_library(NAME io
  SRCS volume_io.cc tiff_volume.cc edf_volume.cc raw_volume.cc header_volume.cc hdf5_volume.cc
       store.cc store_codec.cc xdmf.cc describe.cc internal/h5.cc
  PUBLIC_LINK core
  PRIVATE_LINK tomosinter::hdf5 TIFF::TIFF ZLIB::ZLIB)
target_compile_definitions(io PRIVATE TOMOSINTER_VERSION="${PROJECT_VERSION}")
