// The experiment store: one HDF5 file per experiment holding scans, truth, tracks, simulations, curves,
// calibration results and the options of every stage. Schema: docs/hdf5-schema.md (root attributes
// tomosinter_schema = "tomosinter-experiment", schema_version = 1). All quantities SI (m, s, K), world
// frame, voxel centres at integer voxel coordinates; volume datasets have axes (z, y, x), x fastest.
//
// Crash safety: a writable store works on `<file>.tmp-<pid>` and Commit() renames it over `<file>`
// (atomic on POSIX), so a process killed before Commit() leaves the previous file intact. Opening
// for writing copies the committed file first (keep huge volumes outside and reference them through
// ScanInfo::source). Not safe for several writers of one file at once. An ExperimentStore is used
// from one thread at a time, and not while another thread reads HDF5 volumes.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/curve.h"
#include "core/heating.h"
#include "core/material.h"
#include "core/scan.h"
#include "io/volume_io.h"

namespace tomosinter {

inline constexpr const char* kStoreSchemaName = "tomosinter-experiment";
inline constexpr std::int64_t kStoreSchemaVersion = 1;

struct ExperimentMetadata {
  std::string title;
  std::string created;             // ISO 8601 UTC; Create() fills it when empty
  std::string tomosinter_version;  // Create() fills it when empty
  std::map<std::string, std::string> extra;  // free-form key/values
};

// Free-form numeric table: named columns of equal length (truth motion, diagnostics).
struct Table {
  std::vector<std::string> columns;
  std::vector<std::string> units;          // one per column ("" = dimensionless/unknown), or empty
  std::vector<std::vector<double>> values;  // values[column][row]
  std::size_t num_rows() const { return values.empty() ? 0 : values[0].size(); }
};

// Particle tracks over the scans of the series. Row t is track t, column s is scan s; row-major
// arrays of num_tracks * num_scans entries.
struct Tracks {
  std::int64_t num_scans = 0;
  std::vector<std::int64_t> track_id;    // one per track
  std::vector<ParticleId> particle_id;   // particle id in scan s, kInvalidParticleId where not seen
  std::vector<double> rotation_deg;      // rotation angle since the first scan (empty or T*S; NaN unknown)
  std::vector<double> rolling_deg;       // rolling angle since the first scan (empty or T*S; NaN unknown)
  std::map<std::string, std::vector<double>> extra;  // more T*S tables, name carries the unit ("h_over_d")
  std::int64_t num_tracks() const { return static_cast<std::int64_t>(track_id.size()); }
  // Throws InputError if array sizes disagree.
  void Validate(const std::string& what) const;
};

// One simulation output frame.
struct SimulationFrame {
  double time_s = 0.0;
  ParticleSet particles;
  ContactSet contacts;
};

// Result of a calibration run.
struct CalibrationResult {
  std::vector<std::string> parameter_names;  // e.g. "delta_b_D_b0"
  std::vector<double> values;                // SI, one per parameter
  std::vector<double> covariance;            // n*n row-major, or empty if unknown
  std::vector<Curve> curves;                 // e.g. measured and best-fit densification
  std::map<std::string, std::string> attributes;  // free-form (termination, cost, message)
};

class ExperimentStore {
 public:
  enum class Mode { kRead, kWrite };

  // New store at `path` (an existing file there is replaced only at Commit()).
  static ExperimentStore Create(const std::string& path, const ExperimentMetadata& metadata = {});
  // Existing store. Refuses (FileError naming the file and found/expected schema) a missing file, a
  // non-HDF5 file, an HDF5 file that is not a store, or another schema version.
  static ExperimentStore Open(const std::string& path, Mode mode = Mode::kRead);
  // True if `path` is an HDF5 file with the store's schema attribute (any version).
  static bool IsStore(const std::string& path);

  ExperimentStore(ExperimentStore&&) noexcept;
  ExperimentStore& operator=(ExperimentStore&&) noexcept;
  // Closes; a writable store with uncommitted changes is committed unless the destructor runs during
  // exception unwinding (then the changes are discarded and the old file stays).
  ~ExperimentStore();

  const std::string& path() const;
  bool writable() const;
  // Makes the changes so far durable: flushes, closes and renames the temporary file over path().
  // The store stays open; later writes start a new temporary copy.
  void Commit();
  void Close();    // Commit() if writable, then close
  void Discard();  // drops uncommitted changes and closes

  ExperimentMetadata ReadMetadata() const;
  void WriteMetadata(const ExperimentMetadata& metadata);

  // Scans /scans/scan_NNNN (index 0-based, 4 digits). Writing replaces the whole scan group except its
  // volume.
  std::int64_t NumScans() const;
  void WriteScan(std::int64_t index, const Scan& scan);
  Scan ReadScan(std::int64_t index) const;
  ScanSeries ReadScans() const;
  // Volume of a scan: stored inside (chunked gzip dataset `volume`), or referenced by ScanInfo::source.
  void WriteScanVolume(std::int64_t index, const AnyVolume& volume, int gzip_level = 4);
  // References a volume outside the store: sets the scan's `source` attribute to `spec` and, for an
  // HDF5 spec `file.h5:/dataset`, also makes `volume` an HDF5 external link (absolute path) to it, so
  // h5py users read it as if it were inside. The scan group must exist (WriteScan first).
  void LinkScanVolume(std::int64_t index, const std::string& spec);
  bool HasScanVolume(std::int64_t index) const;  // stored inside or a source that exists
  AnyVolume ReadScanVolume(std::int64_t index, const ReadOptions& options = {}) const;

  // Truth of phantoms: /truth/scans/scan_NNNN (same layout) and free-form /truth/motion/<name>.
  std::int64_t NumTruthScans() const;
  void WriteTruthScan(std::int64_t index, const Scan& scan);
  Scan ReadTruthScan(std::int64_t index) const;
  void WriteTruthMotion(const std::string& name, const Table& table);
  Table ReadTruthMotion(const std::string& name) const;
  std::vector<std::string> TruthMotionNames() const;

  bool HasTracks() const;
  void WriteTracks(const Tracks& tracks);
  Tracks ReadTracks() const;

  // Simulations /simulations/<name>/{frames/frame_NNNN, curves/<curve>, options}.
  std::vector<std::string> SimulationNames() const;
  std::int64_t NumSimulationFrames(const std::string& sim) const;
  void WriteSimulationFrame(const std::string& sim, std::int64_t index, const SimulationFrame& frame);
  SimulationFrame ReadSimulationFrame(const std::string& sim, std::int64_t index) const;
  std::vector<std::string> SimulationCurveNames(const std::string& sim) const;
  void WriteSimulationCurve(const std::string& sim, const Curve& curve);
  Curve ReadSimulationCurve(const std::string& sim, const std::string& name) const;
  void WriteSimulationOptions(const std::string& sim, const std::string& toml);
  std::string ReadSimulationOptions(const std::string& sim) const;  // "" if none

  // Measured curves /curves/<name> (densification, coordination... of the scan series).
  std::vector<std::string> CurveNames() const;
  void WriteCurve(const Curve& curve);
  Curve ReadCurve(const std::string& name) const;

  void WriteHeatingSchedule(const HeatingSchedule& schedule);
  std::optional<HeatingSchedule> ReadHeatingSchedule() const;
  void WriteMaterials(const std::vector<Material>& materials);  // /materials/material_NNNN
  std::vector<Material> ReadMaterials() const;

  std::vector<std::string> CalibrationNames() const;
  void WriteCalibration(const std::string& name, const CalibrationResult& result);
  CalibrationResult ReadCalibration(const std::string& name) const;

  // Options of each stage as TOML text: /options/<stage>.
  std::vector<std::string> StageNames() const;
  void WriteStageOptions(const std::string& stage, const std::string& toml);
  std::string ReadStageOptions(const std::string& stage) const;  // "" if none

  // Generic column tables at any group path (for stages without a typed API yet).
  void WriteTable(const std::string& group_path, const Table& table);
  Table ReadTable(const std::string& group_path) const;

  struct Impl;

 private:
  explicit ExperimentStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace tomosinter
