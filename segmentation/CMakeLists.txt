# segmentation: spheres, contacts, density and coordination of a scan (ITK and OpenCV private).
tomosinter_add_library(NAME segmentation
  SRCS options.cc edt.cc filters.cc itk_denoise.cc candidates.cc refine.cc face_starts.cc voxel_fit.cc anomaly_mask.cc hole_search.cc neck_model.cc necks.cc segment.cc overlay.cc
  PUBLIC_LINK core
  PRIVATE_LINK OpenMP::OpenMP_CXX tomosinter::itk ${OpenCV_LIBS})
# The voxel fit's per-voxel loops are vectorised (#pragma omp simd); sqrt's errno would keep them
# scalar. Nothing here reads errno.
set_source_files_properties(voxel_fit.cc anomaly_mask.cc PROPERTIES COMPILE_OPTIONS -fno-math-errno)
