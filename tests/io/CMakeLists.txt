# io tests (fixtures are written to a temporary folder by io's own writers and small test writers).
tomosinter_add_test(NAME io_volume_test SRCS volume_io_test.cc volume_errors_test.cc
  LINK io tomosinter::hdf5 TIFF::TIFF ZLIB::ZLIB)
tomosinter_add_test(NAME io_store_test SRCS store_test.cc LINK io tomosinter::hdf5)
tomosinter_add_test(NAME io_xdmf_test SRCS xdmf_h5py_test.cc LINK io tomosinter::hdf5)
