// Reading and writing 3-D volumes in the formats ESRF tools (tomoscan, volio, PyHST, nabu) and common
// viewers produce. See docs/volume-formats.md for every format, option and header key read.
//
// Every volume read has x fastest in memory, then y, then z (slice index); voxel centres at integer
// coordinates (core/volume.h). A "spec" names a volume:
//   path/to/stack.tif          multi-page TIFF
//   path/to/folder/            folder of single-slice TIFFs (or EDFs), natural numeric order
//   path/to/slice_0000.edf     single EDF (one slice, or Dim_3 slices)
//   path/to/vol.raw            raw: shape and dtype from ReadOptions or a `vol.raw.json` sidecar
//   path/to/vol.vol            ESRF PyHST volume with `vol.vol.info` (float32)
//   path/to/file.h5:/entry/data  HDF5 dataset (axes z, y, x); a bare `file.h5` means the NeXus
//                              default plot signal or the only 3-D dataset in the file
//   path/to/vol.nrrd, vol.nhdr, vol.mha, vol.mhd
// Thread safety: the functions may be called from several threads (HDF5 access is serialised
// internally); VolumeReader::Read is const and may be called concurrently on one reader.
// All errors are FileError naming the path (missing, empty, truncated, inconsistent, unsupported) or
// OptionError (bad options).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/volume.h"

namespace tomosinter {

struct ReadOptions {
  // Voxel edge length (m) used where the file carries none; when set must be 0 < v < 1 m. A voxel
  // size stored in the file wins (a differing option is logged as a warning).
  std::optional<double> voxel_size_m;
  // If false, reading a file without voxel size while `voxel_size_m` is unset is an error; if true
  // the volume keeps voxel size 1.0 and ProbeVolume reports 0 (unknown).
  bool allow_unknown_voxel_size = false;
  // Raw files: extent X,Y,Z (x fastest) and sample type; byte order "little" or "big"; bytes to
  // skip before the data. Unset shape/dtype are taken from a `<file>.json` sidecar if present.
  std::optional<Shape3> raw_shape;
  std::optional<DType> raw_dtype;
  std::string raw_byte_order = "little";
  std::int64_t raw_header_bytes = 0;
  // Format name to force ("tiff", "tiff-folder", "edf", "edf-folder", "raw", "vol", "hdf5", "nrrd",
  // "mha"); empty = detect from the extension / folder content.
  std::string format;

  // Throws OptionError naming the value and constraint.
  void Check() const;
};

// What ProbeVolume finds without reading the voxel data.
struct VolumeInfo {
  std::string path;     // file or folder
  std::string format;   // "tiff", "tiff-folder", "edf", "edf-folder", "raw", "vol", "hdf5", "nrrd", "mha"
  std::string dataset;  // HDF5 dataset path ("" for other formats)
  Shape3 shape;
  DType dtype = DType::kUInt8;
  double voxel_size_m = 0.0;     // from the file, else ReadOptions::voxel_size_m, else 0 (unknown)
  bool voxel_size_from_file = false;
  Vec3 origin_m = Vec3::Zero();  // from the file where it has one (MHA Offset, NRRD space origin)
  std::int64_t num_files = 1;    // slices of a folder, else 1 (+ sidecars not counted)
  std::vector<std::string> files;  // the slice files in reading order (folders), else {path}
};

// Splits "file.h5:/path/in/file" into file and dataset ("" when the spec has no ":/" part naming an
// existing file).
std::pair<std::string, std::string> SplitHdf5Spec(const std::string& spec);

// Parses "X,Y,Z" (or XxYxZ) into a shape; throws OptionError.
Shape3 ParseShape(const std::string& text);

VolumeInfo ProbeVolume(const std::string& spec, const ReadOptions& options = {});
AnyVolume ReadVolume(const std::string& spec, const ReadOptions& options = {});
// Slices z0 <= z < z1 only (0 <= z0 < z1 <= nz), without loading the rest of the file where the
// format allows (HDF5, raw/.vol, TIFF folder, multi-page TIFF, EDF, uncompressed NRRD/MHA). The slab's
// origin_m is shifted by z0 voxels along z, so world positions agree with the whole volume. Halos are
// the caller's business.
AnyVolume ReadVolumeRegion(const std::string& spec, std::int64_t z0, std::int64_t z1,
                           const ReadOptions& options = {});

// Reads slabs of one volume repeatedly without probing the file again each time (for slab-wise
// processing of large volumes).
class VolumeReader {
 public:
  explicit VolumeReader(const std::string& spec, const ReadOptions& options = {});
  ~VolumeReader();
  VolumeReader(VolumeReader&&) noexcept;
  VolumeReader& operator=(VolumeReader&&) noexcept;
  const VolumeInfo& info() const;
  // Slices z0 <= z < z1 (as ReadVolumeRegion).
  AnyVolume Read(std::int64_t z0, std::int64_t z1) const;
  AnyVolume ReadAll() const { return Read(0, info().shape.nz); }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct WriteOptions {
  // "tiff" (multi-page), "raw" (+ `<file>.json` sidecar), "vol" (float32 + `.vol.info`), "hdf5";
  // empty = from the extension (.tif/.tiff, .raw, .vol, .h5/.hdf5/.nxs).
  std::string format;
  // HDF5 dataset path when the spec names none.
  std::string dataset = "/volume";
  // HDF5 gzip level 0..9 (0 = uncompressed, still chunked) and chunk edge (voxels, >= 1).
  int gzip_level = 4;
  std::int64_t chunk_edge = 64;
  // HDF5: add the dataset to an existing file instead of replacing the file.
  bool append = false;

  void Check() const;
};

// Writes a volume with its voxel size (and origin where the format can carry it). For HDF5 the spec
// may be "file.h5:/path". Throws FileError on I/O failure.
void WriteVolume(const AnyVolume& volume, const std::string& spec, const WriteOptions& options = {});

}  // namespace tomosinter
