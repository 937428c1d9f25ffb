// Private interface between volume_io.cc (spec parsing, dispatch) and the per-format readers and
// writers. Not part of io's public API.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "io/volume_io.h"

namespace tomosinter::io_internal {

enum class Compression { kNone, kZlib };  // kZlib: zlib or gzip stream (auto-detected)

// A probed volume: the public info plus what the slab reader needs.
struct Source {
  VolumeInfo info;
  std::string data_file;          // file holding the samples (raw, vol, nrrd, mha)
  std::int64_t data_offset = 0;   // bytes before the first sample
  bool big_endian = false;
  Compression compression = Compression::kNone;
  std::vector<std::int64_t> file_offsets;  // EDF folder: data offset of each slice file
  std::vector<bool> file_big_endian;       // EDF folder: byte order of each slice file
};

// ---- helpers (volume_io.cc)
AnyVolume MakeVolume(DType dtype, const Shape3& shape);
unsigned char* VolumeBytes(AnyVolume& v);
const unsigned char* VolumeBytes(const AnyVolume& v);
void SwapBytes(unsigned char* data, std::size_t count, std::size_t elem_size);
bool HostIsBigEndian();
std::string Lower(std::string s);
std::string Trim(const std::string& s);
std::string Extension(const std::string& path);  // lower-case, with the dot; ".nrrd"
// Files of `folder` whose extension is one of `extensions`, in natural order (slice_2 < slice_10).
std::vector<std::string> NaturalSortedFiles(const std::string& folder,
                                            const std::vector<std::string>& extensions);
bool NaturalLess(const std::string& a, const std::string& b);
std::int64_t FileSize(const std::string& path);  // throws FileError if missing
// Reads slices [z0, z1) of `shape`d samples stored contiguously at `offset` in `file`.
void ReadContiguousSlab(const std::string& file, std::int64_t offset, bool big_endian,
                        Compression compression, DType dtype, const Shape3& shape, std::int64_t z0,
                        std::int64_t z1, AnyVolume& out);

// ---- TIFF (tiff_volume.cc)
Source ProbeTiff(const std::string& path);
Source ProbeTiffFolder(const std::string& folder, const std::vector<std::string>& files);
void ReadTiffSlab(const Source& src, std::int64_t z0, std::int64_t z1, AnyVolume& out);
void WriteTiff(const AnyVolume& v, const std::string& path);

// ---- EDF (edf_volume.cc)
Source ProbeEdf(const std::string& path);
Source ProbeEdfFolder(const std::string& folder, const std::vector<std::string>& files);
void ReadEdfSlab(const Source& src, std::int64_t z0, std::int64_t z1, AnyVolume& out);

// ---- raw, .vol, NRRD, MetaImage (raw_volume.cc, header_volume.cc)
Source ProbeRaw(const std::string& path, const ReadOptions& options);
Source ProbeVol(const std::string& path, const ReadOptions& options);
Source ProbeNrrd(const std::string& path);
Source ProbeMeta(const std::string& path);
void WriteRaw(const AnyVolume& v, const std::string& path);
void WriteVol(const AnyVolume& v, const std::string& path);

// ---- HDF5 (hdf5_volume.cc)
Source ProbeHdf5(const std::string& file, const std::string& dataset);
void ReadHdf5Slab(const Source& src, std::int64_t z0, std::int64_t z1, AnyVolume& out);
void WriteHdf5(const AnyVolume& v, const std::string& file, const std::string& dataset,
               const WriteOptions& options);

}  // namespace tomosinter::io_internal
