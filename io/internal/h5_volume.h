// Private: volume datasets inside an open HDF5 file (used by the volume reader/writer and the store).
#pragma once

#include <string>

#include "io/internal/formats.h"
#include "io/internal/h5.h"

namespace tomosinter::io_internal {

// Writes `v` as dataset `name` under `loc` (axes z, y, x; chunked; gzip level 0..9 with shuffle) with
// attributes voxel_size_m and origin_m (x, y, z).
void WriteVolumeDataset(hid_t loc, const std::string& name, const AnyVolume& v, int gzip_level,
                        std::int64_t chunk_edge);
// Probes dataset `name` (shape, dtype, voxel size and origin from its attributes or NeXus axes).
Source ProbeVolumeDataset(hid_t file, const std::string& name);
// Reads slices [z0, z1) of dataset `name` into `out` (already shaped).
void ReadVolumeDataset(hid_t file, const std::string& name, DType dtype, std::int64_t z0, std::int64_t z1,
                       AnyVolume& out);

}  // namespace tomosinter::io_internal
