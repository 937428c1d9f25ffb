#include "io/store.h"

#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <exception>
#include <filesystem>

#include "core/log.h"
#include "io/internal/h5_volume.h"
#include "io/internal/store_codec.h"

#ifndef TOMOSINTER_VERSION
#define TOMOSINTER_VERSION "unknown"
#endif

namespace tomosinter {

namespace fs = std::filesystem;
using store_internal::ReadScanGroup;
using store_internal::WriteScanGroup;

namespace {

std::string Indexed(const char* prefix, std::int64_t index) {
  CheckOption(index >= 0 && index <= 9999, "store index", index, "0 <= index <= 9999");
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%s_%04lld", prefix, static_cast<long long>(index));
  return buf;
}

void CheckName(const std::string& what, const std::string& name) {
  CheckOption(!name.empty() && name.find('/') == std::string::npos && name != "." && name != "..", what, name,
              "a non-empty name without '/'");
}

std::string NowUtc() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string ExpectedSchema() {
  return std::string("expected tomosinter_schema = '") + kStoreSchemaName + "', schema_version = " +
         std::to_string(kStoreSchemaVersion);
}

// Number of consecutive children prefix_0000, prefix_0001, ... of `group`.
std::int64_t CountIndexed(hid_t file, const std::string& group, const char* prefix) {
  if (h5::KindOf(file, group) != h5::ObjectKind::kGroup) return 0;
  std::int64_t n = 0;
  while (n <= 9999 && h5::Exists(file, group + "/" + Indexed(prefix, n))) ++n;
  return n;
}

std::vector<std::string> ChildrenOf(hid_t file, const std::string& group) {
  if (h5::KindOf(file, group) != h5::ObjectKind::kGroup) return {};
  return h5::Children(h5::OpenGroup(file, group).get());
}

// fsync so that the rename publishes complete data even after a power loss.
void SyncFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

struct MaterialField {
  const char* key;
  double Material::*member;
};
constexpr MaterialField kMaterialFields[] = {
    {"density", &Material::density},           {"Omega", &Material::Omega},
    {"gamma_s", &Material::gamma_s},           {"delta_b_D_b0", &Material::delta_b_D_b0},
    {"Q_b", &Material::Q_b},                   {"alpha", &Material::alpha},
    {"beta", &Material::beta},                 {"eta", &Material::eta},
    {"dihedral_angle_deg", &Material::dihedral_angle_deg}, {"melting_K", &Material::melting_K},
    {"youngs_modulus", &Material::youngs_modulus},         {"poisson_ratio", &Material::poisson_ratio},
};

}  // namespace

void Tracks::Validate(const std::string& what) const {
  if (num_scans < 0) throw InputError(what + ": tracks num_scans < 0");
  const auto cells = static_cast<std::size_t>(num_tracks() * num_scans);
  if (particle_id.size() != cells) throw InputError(what + ": tracks particle_id is not num_tracks x num_scans");
  if (!rotation_deg.empty() && rotation_deg.size() != cells) {
    throw InputError(what + ": tracks rotation_deg is not empty or num_tracks x num_scans");
  }
  if (!rolling_deg.empty() && rolling_deg.size() != cells) {
    throw InputError(what + ": tracks rolling_deg is not empty or num_tracks x num_scans");
  }
  for (const auto& [name, v] : extra) {
    if (v.size() != cells) throw InputError(what + ": tracks table '" + name + "' is not num_tracks x num_scans");
  }
}

struct ExperimentStore::Impl {
  std::string path;
  std::string tmp_path;  // non-empty while a temporary copy is open for writing
  bool writable = false;
  bool dirty = false;
  h5::Handle file;

  hid_t Read() const { return file.get(); }
  // The handle to write through: opens (copying the committed file) a temporary if needed.
  hid_t Write() {
    if (!writable) throw FileError(path, "store opened read-only");
    if (tmp_path.empty()) {
      tmp_path = path + ".tmp-" + std::to_string(::getpid());
      file.Reset();
      std::error_code ec;
      fs::copy_file(path, tmp_path, fs::copy_options::overwrite_existing, ec);
      if (ec) throw FileError(tmp_path, "cannot copy the store for writing: " + ec.message());
      file = h5::OpenFile(tmp_path, true);
    }
    dirty = true;
    return file.get();
  }
  void ReopenCommitted() { file = h5::OpenFile(path, false); }
};

ExperimentStore::ExperimentStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ExperimentStore::ExperimentStore(ExperimentStore&&) noexcept = default;
ExperimentStore& ExperimentStore::operator=(ExperimentStore&& o) noexcept {
  if (this != &o) {
    try {
      if (impl_) Close();
    } catch (const std::exception& e) {
      LogError(e.what());
    }
    impl_ = std::move(o.impl_);
  }
  return *this;
}

ExperimentStore::~ExperimentStore() {
  if (!impl_) return;
  try {
    if (std::uncaught_exceptions() > 0) Discard();
    else Close();
  } catch (const std::exception& e) {
    LogError(std::string("closing experiment store: ") + e.what());
  }
}

ExperimentStore ExperimentStore::Create(const std::string& path, const ExperimentMetadata& metadata) {
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->writable = true;
  impl->tmp_path = path + ".tmp-" + std::to_string(::getpid());
  impl->file = h5::CreateFile(impl->tmp_path);
  impl->dirty = true;
  h5::WriteAttribute(impl->file.get(), "tomosinter_schema", std::string(kStoreSchemaName));
  h5::WriteAttribute(impl->file.get(), "schema_version", kStoreSchemaVersion);
  ExperimentStore store(std::move(impl));
  ExperimentMetadata m = metadata;
  if (m.created.empty()) m.created = NowUtc();
  if (m.tomosinter_version.empty()) m.tomosinter_version = TOMOSINTER_VERSION;
  store.WriteMetadata(m);
  return store;
}

bool ExperimentStore::IsStore(const std::string& path) {
  if (!h5::IsHdf5File(path)) return false;
  try {
    h5::Handle f = h5::OpenFile(path, false);
    return h5::HasAttribute(f.get(), "tomosinter_schema");
  } catch (const Error&) {
    return false;
  }
}

ExperimentStore ExperimentStore::Open(const std::string& path, Mode mode) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw FileError(path, "no such file (experiment store)");
  if (fs::is_regular_file(path, ec) && fs::file_size(path, ec) == 0) {
    throw FileError(path, "empty file; " + ExpectedSchema());
  }
  if (!h5::IsHdf5File(path)) throw FileError(path, "not an HDF5 file; " + ExpectedSchema());
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->writable = mode == Mode::kWrite;
  impl->file = h5::OpenFile(path, false);
  const hid_t f = impl->file.get();
  const auto schema = h5::FindAttributeString(f, "tomosinter_schema");
  if (!schema) throw FileError(path, "HDF5 file is not a tomosinter experiment store (no tomosinter_schema); " + ExpectedSchema());
  if (*schema != kStoreSchemaName) {
    throw FileError(path, "found tomosinter_schema = '" + *schema + "'; " + ExpectedSchema());
  }
  const auto version = h5::FindAttributeDouble(f, "schema_version");
  if (!version || *version != static_cast<double>(kStoreSchemaVersion)) {
    throw FileError(path, "found schema_version = " + (version ? std::to_string(static_cast<long long>(*version)) : "none") +
                              "; this build reads schema_version = " + std::to_string(kStoreSchemaVersion));
  }
  return ExperimentStore(std::move(impl));
}

const std::string& ExperimentStore::path() const { return impl_->path; }
bool ExperimentStore::writable() const { return impl_->writable; }

void ExperimentStore::Commit() {
  Impl& s = *impl_;
  if (!s.writable || !s.dirty || s.tmp_path.empty()) return;
  if (H5Fflush(s.file.get(), H5F_SCOPE_GLOBAL) < 0) throw FileError(s.tmp_path, "flush failed (disk full?)");
  s.file.Reset();
  SyncFile(s.tmp_path);
  std::error_code ec;
  fs::rename(s.tmp_path, s.path, ec);
  if (ec) throw FileError(s.path, "cannot rename " + s.tmp_path + " into place: " + ec.message());
  s.tmp_path.clear();
  s.dirty = false;
  s.ReopenCommitted();
}

void ExperimentStore::Close() {
  if (!impl_) return;
  if (impl_->writable) Commit();
  impl_->file.Reset();
  impl_.reset();
}

void ExperimentStore::Discard() {
  if (!impl_) return;
  impl_->file.Reset();
  if (!impl_->tmp_path.empty()) {
    std::error_code ec;
    fs::remove(impl_->tmp_path, ec);
  }
  impl_.reset();
}

ExperimentMetadata ExperimentStore::ReadMetadata() const {
  const hid_t f = impl_->Read();
  ExperimentMetadata m;
  m.title = h5::FindAttributeString(f, "title").value_or("");
  m.created = h5::FindAttributeString(f, "created").value_or("");
  m.tomosinter_version = h5::FindAttributeString(f, "tomosinter_version").value_or("");
  if (h5::KindOf(f, "/metadata") == h5::ObjectKind::kGroup) {
    h5::Handle g = h5::OpenGroup(f, "/metadata");
    const auto keys = h5::ReadAttributeStrings(g.get(), "keys");
    const auto values = h5::ReadAttributeStrings(g.get(), "values");
    for (std::size_t k = 0; k < keys.size() && k < values.size(); ++k) m.extra[keys[k]] = values[k];
  }
  return m;
}

void ExperimentStore::WriteMetadata(const ExperimentMetadata& m) {
  const hid_t f = impl_->Write();
  h5::WriteAttribute(f, "title", m.title);
  h5::WriteAttribute(f, "created", m.created);
  h5::WriteAttribute(f, "tomosinter_version", m.tomosinter_version);
  h5::Handle g = h5::RequireGroup(f, "/metadata");
  std::vector<std::string> keys, values;
  for (const auto& [k, v] : m.extra) {
    keys.push_back(k);
    values.push_back(v);
  }
  h5::WriteAttribute(g.get(), "keys", keys);
  h5::WriteAttribute(g.get(), "values", values);
}

// ---- scans and truth

std::int64_t ExperimentStore::NumScans() const { return CountIndexed(impl_->Read(), "/scans", "scan"); }

void ExperimentStore::WriteScan(std::int64_t index, const Scan& scan) {
  const hid_t f = impl_->Write();
  h5::Handle g = h5::RequireGroup(f, "/scans/" + Indexed("scan", index));
  WriteScanGroup(g.get(), scan);
}

Scan ExperimentStore::ReadScan(std::int64_t index) const {
  const std::string p = "/scans/" + Indexed("scan", index);
  return ReadScanGroup(h5::OpenGroup(impl_->Read(), p).get());
}

ScanSeries ExperimentStore::ReadScans() const {
  ScanSeries s;
  const std::int64_t n = NumScans();
  for (std::int64_t k = 0; k < n; ++k) s.scans.push_back(ReadScan(k));
  return s;
}

void ExperimentStore::WriteScanVolume(std::int64_t index, const AnyVolume& volume, int gzip_level) {
  CheckOption(gzip_level >= 0 && gzip_level <= 9, "gzip level", gzip_level, "0..9");
  const hid_t f = impl_->Write();
  h5::Handle g = h5::RequireGroup(f, "/scans/" + Indexed("scan", index));
  io_internal::WriteVolumeDataset(g.get(), "volume", volume, gzip_level, 64);
}

void ExperimentStore::LinkScanVolume(std::int64_t index, const std::string& spec) {
  const std::string p = "/scans/" + Indexed("scan", index);
  const hid_t f = impl_->Write();
  if (h5::KindOf(f, p) != h5::ObjectKind::kGroup) throw FileError(impl_->path, p + " does not exist; write the scan first");
  h5::Handle g = h5::OpenGroup(f, p);
  h5::WriteAttribute(g.get(), "source", spec);
  h5::DeleteIfExists(g.get(), "volume");
  const auto [file, dataset] = SplitHdf5Spec(spec);
  if (!dataset.empty() && h5::IsHdf5File(file)) {
    std::error_code ec;
    const std::string absolute = fs::absolute(file, ec).string();
    if (H5Lcreate_external(absolute.c_str(), dataset.c_str(), g.get(), "volume", H5P_DEFAULT, H5P_DEFAULT) < 0) {
      throw FileError(impl_->path, "cannot create the external link " + p + "/volume -> " + spec);
    }
  }
}

bool ExperimentStore::HasScanVolume(std::int64_t index) const {
  const std::string p = "/scans/" + Indexed("scan", index);
  const hid_t f = impl_->Read();
  if (h5::KindOf(f, p + "/volume") == h5::ObjectKind::kDataset) return true;
  if (h5::KindOf(f, p) != h5::ObjectKind::kGroup) return false;
  const std::string src = h5::FindAttributeString(h5::OpenGroup(f, p).get(), "source").value_or("");
  std::error_code ec;
  return !src.empty() && fs::exists(SplitHdf5Spec(src).first, ec);
}

AnyVolume ExperimentStore::ReadScanVolume(std::int64_t index, const ReadOptions& options) const {
  const std::string p = "/scans/" + Indexed("scan", index);
  const hid_t f = impl_->Read();
  if (h5::KindOf(f, p + "/volume") != h5::ObjectKind::kDataset) {
    const std::string src = h5::Exists(f, p) ? h5::FindAttributeString(h5::OpenGroup(f, p).get(), "source").value_or("") : "";
    if (src.empty()) throw FileError(impl_->path, p + " has no volume and no source");
    return ReadVolume(src, options);
  }
  options.Check();
  io_internal::Source src = io_internal::ProbeVolumeDataset(f, p + "/volume");
  // Same voxel-size policy as ReadVolume: the file (dataset, then the scan group's voxel_size_m),
  // else the option, else an error unless unknown sizes are allowed.
  if (!src.info.voxel_size_from_file) {
    src.info.voxel_size_m = options.voxel_size_m.value_or(0.0);
    if (src.info.voxel_size_m <= 0.0 && !options.allow_unknown_voxel_size) {
      throw FileError(impl_->path, p + "/volume carries no voxel size; give one (ReadOptions::voxel_size_m)");
    }
  }
  AnyVolume v = io_internal::MakeVolume(src.info.dtype, src.info.shape);
  io_internal::ReadVolumeDataset(f, p + "/volume", src.info.dtype, 0, src.info.shape.nz, v);
  std::visit(
      [&](auto& vol) {
        if (src.info.voxel_size_m > 0.0) vol.set_voxel_size_m(src.info.voxel_size_m);
        vol.set_origin_m(src.info.origin_m);
      },
      v);
  return v;
}

std::int64_t ExperimentStore::NumTruthScans() const { return CountIndexed(impl_->Read(), "/truth/scans", "scan"); }

void ExperimentStore::WriteTruthScan(std::int64_t index, const Scan& scan) {
  h5::Handle g = h5::RequireGroup(impl_->Write(), "/truth/scans/" + Indexed("scan", index));
  WriteScanGroup(g.get(), scan);
}

Scan ExperimentStore::ReadTruthScan(std::int64_t index) const {
  return ReadScanGroup(h5::OpenGroup(impl_->Read(), "/truth/scans/" + Indexed("scan", index)).get());
}

void ExperimentStore::WriteTruthMotion(const std::string& name, const Table& table) {
  CheckName("truth motion name", name);
  WriteTable("/truth/motion/" + name, table);
}

Table ExperimentStore::ReadTruthMotion(const std::string& name) const { return ReadTable("/truth/motion/" + name); }

std::vector<std::string> ExperimentStore::TruthMotionNames() const { return ChildrenOf(impl_->Read(), "/truth/motion"); }

// ---- tracks

bool ExperimentStore::HasTracks() const { return h5::Exists(impl_->Read(), "/tracks/particle_id"); }

void ExperimentStore::WriteTracks(const Tracks& t) {
  t.Validate(impl_->path);
  const hid_t f = impl_->Write();
  h5::DeleteIfExists(f, "/tracks");
  h5::Handle g = h5::RequireGroup(f, "/tracks");
  const std::vector<hsize_t> dims = {static_cast<hsize_t>(t.num_tracks()), static_cast<hsize_t>(t.num_scans)};
  h5::WriteAttribute(g.get(), "num_tracks", t.num_tracks());
  h5::WriteAttribute(g.get(), "num_scans", t.num_scans);
  h5::WriteArray(g.get(), "track_id", t.track_id);
  h5::WriteArray(g.get(), "particle_id", t.particle_id, dims, 4);
  if (!t.rotation_deg.empty()) h5::WriteArray(g.get(), "rotation_deg", t.rotation_deg, dims, 4);
  if (!t.rolling_deg.empty()) h5::WriteArray(g.get(), "rolling_deg", t.rolling_deg, dims, 4);
  if (!t.extra.empty()) {
    h5::Handle x = h5::RequireGroup(g.get(), "extra");
    for (const auto& [name, v] : t.extra) {
      CheckName("tracks table name", name);
      h5::WriteArray(x.get(), name, v, dims, 4);
    }
  }
}

Tracks ExperimentStore::ReadTracks() const {
  const hid_t f = impl_->Read();
  h5::Handle g = h5::OpenGroup(f, "/tracks");
  Tracks t;
  std::vector<hsize_t> dims;
  t.track_id = h5::ReadArray<std::int64_t>(g.get(), "track_id");
  t.particle_id = h5::ReadArray<std::int64_t>(g.get(), "particle_id", &dims);
  if (dims.size() != 2 || dims[0] != t.track_id.size()) throw FileError(impl_->path, "/tracks/particle_id is not num_tracks x num_scans");
  t.num_scans = static_cast<std::int64_t>(dims[1]);
  if (h5::Exists(g.get(), "rotation_deg")) t.rotation_deg = h5::ReadArray<double>(g.get(), "rotation_deg");
  if (h5::Exists(g.get(), "rolling_deg")) t.rolling_deg = h5::ReadArray<double>(g.get(), "rolling_deg");
  if (h5::Exists(g.get(), "extra")) {
    h5::Handle x = h5::OpenGroup(g.get(), "extra");
    for (const auto& name : h5::Children(x.get())) t.extra[name] = h5::ReadArray<double>(x.get(), name);
  }
  t.Validate(impl_->path);
  return t;
}

// ---- simulations

std::vector<std::string> ExperimentStore::SimulationNames() const { return ChildrenOf(impl_->Read(), "/simulations"); }

std::int64_t ExperimentStore::NumSimulationFrames(const std::string& sim) const {
  return CountIndexed(impl_->Read(), "/simulations/" + sim + "/frames", "frame");
}

void ExperimentStore::WriteSimulationFrame(const std::string& sim, std::int64_t index, const SimulationFrame& frame) {
  CheckName("simulation name", sim);
  const hid_t f = impl_->Write();
  const std::string p = "/simulations/" + sim + "/frames/" + Indexed("frame", index);
  h5::DeleteIfExists(f, p);
  h5::Handle g = h5::RequireGroup(f, p);
  h5::WriteAttribute(g.get(), "time_s", frame.time_s);
  store_internal::WriteParticles(h5::RequireGroup(g.get(), "particles").get(), frame.particles);
  store_internal::WriteContacts(h5::RequireGroup(g.get(), "contacts").get(), frame.contacts);
}

SimulationFrame ExperimentStore::ReadSimulationFrame(const std::string& sim, std::int64_t index) const {
  const hid_t f = impl_->Read();
  h5::Handle g = h5::OpenGroup(f, "/simulations/" + sim + "/frames/" + Indexed("frame", index));
  SimulationFrame frame;
  frame.time_s = h5::ReadAttributeDouble(g.get(), "time_s");
  frame.particles = store_internal::ReadParticles(h5::OpenGroup(g.get(), "particles").get());
  frame.contacts = store_internal::ReadContacts(h5::OpenGroup(g.get(), "contacts").get());
  return frame;
}

std::vector<std::string> ExperimentStore::SimulationCurveNames(const std::string& sim) const {
  return ChildrenOf(impl_->Read(), "/simulations/" + sim + "/curves");
}

void ExperimentStore::WriteSimulationCurve(const std::string& sim, const Curve& curve) {
  CheckName("simulation name", sim);
  CheckName("curve name", curve.name);
  const std::string p = "/simulations/" + sim + "/curves/" + curve.name;
  const hid_t f = impl_->Write();
  h5::DeleteIfExists(f, p);
  store_internal::WriteCurveGroup(h5::RequireGroup(f, p).get(), curve);
}

Curve ExperimentStore::ReadSimulationCurve(const std::string& sim, const std::string& name) const {
  return store_internal::ReadCurveGroup(h5::OpenGroup(impl_->Read(), "/simulations/" + sim + "/curves/" + name).get(), name);
}

void ExperimentStore::WriteSimulationOptions(const std::string& sim, const std::string& toml) {
  CheckName("simulation name", sim);
  const hid_t f = impl_->Write();
  h5::RequireGroup(f, "/simulations/" + sim);
  h5::WriteStringDataset(f, "/simulations/" + sim + "/options", toml);
}

std::string ExperimentStore::ReadSimulationOptions(const std::string& sim) const {
  const std::string p = "/simulations/" + sim + "/options";
  return h5::Exists(impl_->Read(), p) ? h5::ReadStringDataset(impl_->Read(), p) : "";
}

// ---- curves, heating, materials

std::vector<std::string> ExperimentStore::CurveNames() const { return ChildrenOf(impl_->Read(), "/curves"); }

void ExperimentStore::WriteCurve(const Curve& curve) {
  CheckName("curve name", curve.name);
  const hid_t f = impl_->Write();
  h5::DeleteIfExists(f, "/curves/" + curve.name);
  store_internal::WriteCurveGroup(h5::RequireGroup(f, "/curves/" + curve.name).get(), curve);
}

Curve ExperimentStore::ReadCurve(const std::string& name) const {
  return store_internal::ReadCurveGroup(h5::OpenGroup(impl_->Read(), "/curves/" + name).get(), name);
}

void ExperimentStore::WriteHeatingSchedule(const HeatingSchedule& schedule) {
  const hid_t f = impl_->Write();
  h5::DeleteIfExists(f, "/heating");
  Table t{{"time", "temperature"}, {"s", "K"}, {schedule.times_s(), schedule.temperatures_K()}};
  store_internal::WriteTableGroup(h5::RequireGroup(f, "/heating").get(), t);
}

std::optional<HeatingSchedule> ExperimentStore::ReadHeatingSchedule() const {
  const hid_t f = impl_->Read();
  if (!h5::Exists(f, "/heating")) return std::nullopt;
  h5::Handle g = h5::OpenGroup(f, "/heating");
  auto t = h5::ReadArray<double>(g.get(), "time");
  auto temp = h5::ReadArray<double>(g.get(), "temperature");
  if (t.empty()) return HeatingSchedule();
  return HeatingSchedule(std::move(t), std::move(temp));
}

void ExperimentStore::WriteMaterials(const std::vector<Material>& materials) {
  const hid_t f = impl_->Write();
  h5::DeleteIfExists(f, "/materials");
  h5::RequireGroup(f, "/materials");
  for (std::size_t k = 0; k < materials.size(); ++k) {
    h5::Handle g = h5::RequireGroup(f, "/materials/" + Indexed("material", static_cast<std::int64_t>(k)));
    h5::WriteAttribute(g.get(), "name", materials[k].name);
    for (const auto& field : kMaterialFields) h5::WriteAttribute(g.get(), field.key, materials[k].*field.member);
    h5::WriteAttribute(g.get(), "sintering", static_cast<std::int64_t>(materials[k].sintering ? 1 : 0));
  }
}

std::vector<Material> ExperimentStore::ReadMaterials() const {
  const hid_t f = impl_->Read();
  std::vector<Material> out;
  const std::int64_t n = CountIndexed(f, "/materials", "material");
  for (std::int64_t k = 0; k < n; ++k) {
    h5::Handle g = h5::OpenGroup(f, "/materials/" + Indexed("material", k));
    Material m;
    m.name = h5::FindAttributeString(g.get(), "name").value_or("");
    for (const auto& field : kMaterialFields) {
      if (auto v = h5::FindAttributeDouble(g.get(), field.key)) m.*field.member = *v;
    }
    m.sintering = h5::FindAttributeDouble(g.get(), "sintering").value_or(1.0) != 0.0;
    out.push_back(m);
  }
  return out;
}

// ---- calibration and options

std::vector<std::string> ExperimentStore::CalibrationNames() const { return ChildrenOf(impl_->Read(), "/calibration"); }

void ExperimentStore::WriteCalibration(const std::string& name, const CalibrationResult& r) {
  CheckName("calibration name", name);
  const std::size_t n = r.parameter_names.size();
  if (r.values.size() != n || (!r.covariance.empty() && r.covariance.size() != n * n)) {
    throw InputError(impl_->path + ": calibration '" + name + "': values/covariance do not match the parameters");
  }
  const hid_t f = impl_->Write();
  const std::string p = "/calibration/" + name;
  h5::DeleteIfExists(f, p);
  h5::Handle g = h5::RequireGroup(f, p);
  h5::WriteStringArray(g.get(), "parameter_names", r.parameter_names);
  h5::WriteArray(g.get(), "values", r.values);
  if (!r.covariance.empty()) h5::WriteArray(g.get(), "covariance", r.covariance, {n, n});
  for (const auto& [k, v] : r.attributes) h5::WriteAttribute(g.get(), k, v);
  h5::Handle curves = h5::RequireGroup(g.get(), "curves");
  for (const auto& c : r.curves) {
    CheckName("curve name", c.name);
    store_internal::WriteCurveGroup(h5::RequireGroup(curves.get(), c.name).get(), c);
  }
}

CalibrationResult ExperimentStore::ReadCalibration(const std::string& name) const {
  const hid_t f = impl_->Read();
  h5::Handle g = h5::OpenGroup(f, "/calibration/" + name);
  CalibrationResult r;
  r.parameter_names = h5::ReadStringArray(g.get(), "parameter_names");
  r.values = h5::ReadArray<double>(g.get(), "values");
  if (h5::Exists(g.get(), "covariance")) r.covariance = h5::ReadArray<double>(g.get(), "covariance");
  const hsize_t num_attrs = [&] {
    H5O_info_t info;
    H5Oget_info(g.get(), &info);
    return info.num_attrs;
  }();
  for (hsize_t k = 0; k < num_attrs; ++k) {
    char buf[256] = {};
    H5Aget_name_by_idx(g.get(), ".", H5_INDEX_NAME, H5_ITER_INC, k, buf, sizeof(buf), H5P_DEFAULT);
    if (auto v = h5::FindAttributeString(g.get(), buf)) r.attributes[buf] = *v;
  }
  if (h5::Exists(g.get(), "curves")) {
    h5::Handle curves = h5::OpenGroup(g.get(), "curves");
    for (const auto& c : h5::Children(curves.get())) {
      r.curves.push_back(store_internal::ReadCurveGroup(h5::OpenGroup(curves.get(), c).get(), c));
    }
  }
  return r;
}

std::vector<std::string> ExperimentStore::StageNames() const { return ChildrenOf(impl_->Read(), "/options"); }

void ExperimentStore::WriteStageOptions(const std::string& stage, const std::string& toml) {
  CheckName("stage name", stage);
  h5::WriteStringDataset(impl_->Write(), "/options/" + stage, toml);
}

std::string ExperimentStore::ReadStageOptions(const std::string& stage) const {
  const std::string p = "/options/" + stage;
  return h5::Exists(impl_->Read(), p) ? h5::ReadStringDataset(impl_->Read(), p) : "";
}

void ExperimentStore::WriteTable(const std::string& group_path, const Table& table) {
  CheckOption(!group_path.empty() && group_path[0] == '/', "table path", group_path, "an absolute path");
  const hid_t f = impl_->Write();
  h5::DeleteIfExists(f, group_path);
  store_internal::WriteTableGroup(h5::RequireGroup(f, group_path).get(), table);
}

Table ExperimentStore::ReadTable(const std::string& group_path) const {
  return store_internal::ReadTableGroup(h5::OpenGroup(impl_->Read(), group_path).get());
}

}  // namespace tomosinter
