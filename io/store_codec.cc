#include "io/internal/store_codec.h"

#include <cmath>

namespace tomosinter::store_internal {
namespace {

// Rows above this are written chunked + gzip (small tables stay contiguous for quick access).
constexpr std::size_t kCompressRows = 4096;

template <typename T>
void Column(hid_t g, const std::string& name, const std::vector<T>& v, const std::string& units) {
  h5::WriteArray(g, name, v, v.size() >= kCompressRows ? 4 : 0);
  h5::Handle d = h5::OpenDataset(g, name);
  h5::WriteAttribute(d.get(), "units", units);
}

template <typename T>
std::vector<T> ReadColumn(hid_t g, const std::string& name, std::int64_t expected) {
  std::vector<hsize_t> dims;
  auto v = h5::ReadArray<T>(g, name, &dims);
  if (dims.size() != 1 || (expected >= 0 && static_cast<std::int64_t>(v.size()) != expected)) {
    throw FileError(h5::FileName(g), "column '" + name + "' has " + std::to_string(v.size()) +
                                         " rows, expected " + std::to_string(expected));
  }
  return v;
}

std::int64_t NumRows(hid_t g, const std::string& first_column) {
  h5::Handle d = h5::OpenDataset(g, first_column);
  const auto dims = h5::DatasetDims(d.get());
  return dims.size() == 1 ? static_cast<std::int64_t>(dims[0]) : -1;
}

template <typename F>
std::vector<double> Map(std::size_t n, F f) {
  std::vector<double> v(n);
  for (std::size_t k = 0; k < n; ++k) v[k] = f(k);
  return v;
}

double AttrOr(hid_t g, const std::string& name, double fallback) {
  return h5::FindAttributeDouble(g, name).value_or(fallback);
}

}  // namespace

void WriteParticles(hid_t g, const ParticleSet& p) {
  const std::size_t n = p.id.size();
  if (p.position_m.size() != n || p.radius_m.size() != n || p.material.size() != n ||
      p.world_from_particle.size() != n || p.flags.size() != n || (!p.quality.empty() && p.quality.size() != n)) {
    throw InputError(h5::FileName(g) + ": particle arrays differ in length; not written");
  }
  std::vector<std::string> columns = {"id", "x", "y", "z", "r", "material", "qw", "qx", "qy", "qz", "flags"};
  Column(g, "id", p.id, "");
  Column(g, "x", Map(n, [&](std::size_t k) { return p.position_m[k].x(); }), "m");
  Column(g, "y", Map(n, [&](std::size_t k) { return p.position_m[k].y(); }), "m");
  Column(g, "z", Map(n, [&](std::size_t k) { return p.position_m[k].z(); }), "m");
  Column(g, "r", p.radius_m, "m");
  Column(g, "material", p.material, "");
  Column(g, "qw", Map(n, [&](std::size_t k) { return p.world_from_particle[k].w(); }), "");
  Column(g, "qx", Map(n, [&](std::size_t k) { return p.world_from_particle[k].x(); }), "");
  Column(g, "qy", Map(n, [&](std::size_t k) { return p.world_from_particle[k].y(); }), "");
  Column(g, "qz", Map(n, [&](std::size_t k) { return p.world_from_particle[k].z(); }), "");
  Column(g, "flags", p.flags, "");
  if (!p.quality.empty()) {
    Column(g, "fit_residual", Map(n, [&](std::size_t k) { return p.quality[k].fit_residual_m; }), "m");
    Column(g, "centre_sigma", Map(n, [&](std::size_t k) { return p.quality[k].centre_sigma_m; }), "m");
    Column(g, "radius_sigma", Map(n, [&](std::size_t k) { return p.quality[k].radius_sigma_m; }), "m");
    std::vector<std::int32_t> profiles(n);
    for (std::size_t k = 0; k < n; ++k) profiles[k] = p.quality[k].num_profiles;
    Column(g, "num_profiles", profiles, "");
    columns.insert(columns.end(), {"fit_residual", "centre_sigma", "radius_sigma", "num_profiles"});
  }
  h5::WriteAttribute(g, "columns", columns);
  h5::WriteAttribute(g, "count", static_cast<std::int64_t>(n));
}

ParticleSet ReadParticles(hid_t g) {
  ParticleSet p;
  const std::int64_t n = NumRows(g, "id");
  p.id = ReadColumn<std::int64_t>(g, "id", n);
  const auto x = ReadColumn<double>(g, "x", n), y = ReadColumn<double>(g, "y", n), z = ReadColumn<double>(g, "z", n);
  p.radius_m = ReadColumn<double>(g, "r", n);
  p.material = ReadColumn<std::int32_t>(g, "material", n);
  const auto qw = ReadColumn<double>(g, "qw", n), qx = ReadColumn<double>(g, "qx", n),
             qy = ReadColumn<double>(g, "qy", n), qz = ReadColumn<double>(g, "qz", n);
  p.flags = ReadColumn<std::uint32_t>(g, "flags", n);
  const auto un = static_cast<std::size_t>(n);
  p.position_m.resize(un);
  p.world_from_particle.resize(un);
  for (std::size_t k = 0; k < un; ++k) {
    p.position_m[k] = Vec3(x[k], y[k], z[k]);
    p.world_from_particle[k] = Quat(qw[k], qx[k], qy[k], qz[k]);
  }
  if (h5::Exists(g, "fit_residual")) {
    const auto fr = ReadColumn<double>(g, "fit_residual", n), cs = ReadColumn<double>(g, "centre_sigma", n),
               rs = ReadColumn<double>(g, "radius_sigma", n);
    const auto np = ReadColumn<std::int32_t>(g, "num_profiles", n);
    p.quality.resize(un);
    for (std::size_t k = 0; k < un; ++k) p.quality[k] = ParticleQuality{fr[k], cs[k], rs[k], np[k]};
  }
  return p;
}

void WriteContacts(hid_t g, const ContactSet& c) {
  const std::size_t n = c.i.size();
  if (c.j.size() != n || c.overlap_m.size() != n || c.neck_radius_m.size() != n || c.flags.size() != n ||
      (!c.evidence.empty() && c.evidence.size() != n) || (!c.probability.empty() && c.probability.size() != n)) {
    throw InputError(h5::FileName(g) + ": contact arrays differ in length; not written");
  }
  Column(g, "i", c.i, "");
  Column(g, "j", c.j, "");
  Column(g, "overlap", c.overlap_m, "m");
  Column(g, "neck_radius", c.neck_radius_m, "m");
  Column(g, "flags", c.flags, "");
  std::vector<std::string> columns{"i", "j", "overlap", "neck_radius", "flags"};
  if (!c.evidence.empty()) {
    Column(g, "evidence", c.evidence, "");
    columns.push_back("evidence");
  }
  if (!c.probability.empty()) {
    Column(g, "probability", c.probability, "");
    columns.push_back("probability");
  }
  h5::WriteAttribute(g, "columns", columns);
  h5::WriteAttribute(g, "count", static_cast<std::int64_t>(n));
}

ContactSet ReadContacts(hid_t g) {
  ContactSet c;
  const std::int64_t n = NumRows(g, "i");
  c.i = ReadColumn<std::int64_t>(g, "i", n);
  c.j = ReadColumn<std::int64_t>(g, "j", n);
  c.overlap_m = ReadColumn<double>(g, "overlap", n);
  c.neck_radius_m = ReadColumn<double>(g, "neck_radius", n);
  c.flags = ReadColumn<std::uint32_t>(g, "flags", n);
  if (h5::Exists(g, "evidence")) c.evidence = ReadColumn<double>(g, "evidence", n);  // optional (schema 1.x)
  if (h5::Exists(g, "probability")) c.probability = ReadColumn<double>(g, "probability", n);  // optional
  return c;
}

void WriteMarkers(hid_t g, const MarkerSet& m) {
  const std::size_t n = m.particle.size();
  if (m.direction_body.size() != n || m.width_m.size() != n || m.depth_m.size() != n || m.shape.size() != n) {
    throw InputError(h5::FileName(g) + ": marker arrays differ in length; not written");
  }
  std::vector<std::int32_t> shape(n);
  for (std::size_t k = 0; k < n; ++k) shape[k] = static_cast<std::int32_t>(m.shape[k]);
  Column(g, "particle", m.particle, "");
  Column(g, "dx", Map(n, [&](std::size_t k) { return m.direction_body[k].x(); }), "");
  Column(g, "dy", Map(n, [&](std::size_t k) { return m.direction_body[k].y(); }), "");
  Column(g, "dz", Map(n, [&](std::size_t k) { return m.direction_body[k].z(); }), "");
  Column(g, "width", m.width_m, "m");
  Column(g, "depth", m.depth_m, "m");
  Column(g, "shape", shape, "");
  h5::WriteAttribute(g, "columns", std::vector<std::string>{"particle", "dx", "dy", "dz", "width", "depth", "shape"});
  h5::WriteAttribute(g, "shape_names", std::vector<std::string>{"box", "cylinder"});
  h5::WriteAttribute(g, "count", static_cast<std::int64_t>(n));
}

MarkerSet ReadMarkers(hid_t g) {
  MarkerSet m;
  const std::int64_t n = NumRows(g, "particle");
  m.particle = ReadColumn<std::int64_t>(g, "particle", n);
  const auto dx = ReadColumn<double>(g, "dx", n), dy = ReadColumn<double>(g, "dy", n), dz = ReadColumn<double>(g, "dz", n);
  m.width_m = ReadColumn<double>(g, "width", n);
  m.depth_m = ReadColumn<double>(g, "depth", n);
  const auto shape = ReadColumn<std::int32_t>(g, "shape", n);
  for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) {
    m.direction_body.emplace_back(dx[k], dy[k], dz[k]);
    if (shape[k] != 0 && shape[k] != 1) {
      throw FileError(h5::FileName(g), "marker shape " + std::to_string(shape[k]) + " is not 0 (box) or 1 (cylinder)");
    }
    m.shape.push_back(static_cast<MarkerShape>(shape[k]));
  }
  return m;
}

void WriteScanGroup(hid_t g, const Scan& s) {
  const ScanInfo& i = s.info;
  h5::WriteAttribute(g, "name", i.name);
  h5::WriteAttribute(g, "time_s", i.time_s);
  h5::WriteAttribute(g, "temperature_K", i.temperature_K);
  h5::WriteAttribute(g, "voxel_size_m", i.voxel_size_m);
  h5::WriteAttribute(g, "shape_xyz", std::vector<std::int64_t>{i.shape.nx, i.shape.ny, i.shape.nz});
  h5::WriteAttribute(g, "origin_m", std::vector<double>{i.origin_m.x(), i.origin_m.y(), i.origin_m.z()});
  h5::WriteAttribute(g, "source", i.source);
  h5::WriteAttribute(g, "density_voxels", s.density_voxels);
  h5::WriteAttribute(g, "density_particles", s.density_particles);
  h5::WriteAttribute(g, "coordination_all", s.coordination_all);
  h5::WriteAttribute(g, "coordination_interior", s.coordination_interior);
  h5::WriteAttribute(g, "coordination_all_confirmed", s.coordination_all_confirmed);
  h5::WriteAttribute(g, "coordination_interior_confirmed", s.coordination_interior_confirmed);
  for (const char* sub : {"particles", "contacts", "markers"}) h5::DeleteIfExists(g, sub);
  WriteParticles(h5::RequireGroup(g, "particles").get(), s.particles);
  WriteContacts(h5::RequireGroup(g, "contacts").get(), s.contacts);
  WriteMarkers(h5::RequireGroup(g, "markers").get(), s.markers);
}

Scan ReadScanGroup(hid_t g) {
  Scan s;
  ScanInfo& i = s.info;
  i.name = h5::FindAttributeString(g, "name").value_or("");
  i.time_s = AttrOr(g, "time_s", 0.0);
  i.temperature_K = AttrOr(g, "temperature_K", 0.0);
  i.voxel_size_m = AttrOr(g, "voxel_size_m", 0.0);
  if (h5::HasAttribute(g, "shape_xyz")) {
    const auto sh = h5::ReadAttributeDoubles(g, "shape_xyz");
    if (sh.size() == 3) {
      i.shape = Shape3{static_cast<std::int64_t>(sh[0]), static_cast<std::int64_t>(sh[1]), static_cast<std::int64_t>(sh[2])};
    }
  }
  if (h5::HasAttribute(g, "origin_m")) {
    const auto o = h5::ReadAttributeDoubles(g, "origin_m");
    if (o.size() == 3) i.origin_m = Vec3(o[0], o[1], o[2]);
  }
  i.source = h5::FindAttributeString(g, "source").value_or("");
  const double nan = std::nan("");
  s.density_voxels = AttrOr(g, "density_voxels", nan);
  s.density_particles = AttrOr(g, "density_particles", nan);
  s.coordination_all = AttrOr(g, "coordination_all", nan);
  s.coordination_interior = AttrOr(g, "coordination_interior", nan);
  s.coordination_all_confirmed = AttrOr(g, "coordination_all_confirmed", nan);  // optional (from 2026-12-22)
  s.coordination_interior_confirmed = AttrOr(g, "coordination_interior_confirmed", nan);
  if (h5::Exists(g, "particles")) s.particles = ReadParticles(h5::OpenGroup(g, "particles").get());
  if (h5::Exists(g, "contacts")) s.contacts = ReadContacts(h5::OpenGroup(g, "contacts").get());
  if (h5::Exists(g, "markers")) s.markers = ReadMarkers(h5::OpenGroup(g, "markers").get());
  return s;
}

void WriteCurveGroup(hid_t g, const Curve& c) {
  if (c.value.size() != c.time_s.size() || (!c.sigma.empty() && c.sigma.size() != c.time_s.size())) {
    throw InputError(h5::FileName(g) + ": curve '" + c.name + "' arrays differ in length; not written");
  }
  Column(g, "time", c.time_s, "s");
  Column(g, "value", c.value, c.unit);
  std::vector<std::string> columns = {"time", "value"};
  if (!c.sigma.empty()) {
    Column(g, "sigma", c.sigma, c.unit);
    columns.push_back("sigma");
  } else {
    h5::DeleteIfExists(g, "sigma");
  }
  h5::WriteAttribute(g, "name", c.name);
  h5::WriteAttribute(g, "unit", c.unit);
  h5::WriteAttribute(g, "columns", columns);
}

Curve ReadCurveGroup(hid_t g, const std::string& name) {
  Curve c;
  c.name = h5::FindAttributeString(g, "name").value_or(name);
  c.unit = h5::FindAttributeString(g, "unit").value_or("");
  const std::int64_t n = NumRows(g, "time");
  c.time_s = ReadColumn<double>(g, "time", n);
  c.value = ReadColumn<double>(g, "value", n);
  if (h5::Exists(g, "sigma")) c.sigma = ReadColumn<double>(g, "sigma", n);
  return c;
}

void WriteTableGroup(hid_t g, const Table& t) {
  if (t.values.size() != t.columns.size() || (!t.units.empty() && t.units.size() != t.columns.size())) {
    throw InputError(h5::FileName(g) + ": table columns, units and values differ in count; not written");
  }
  for (std::size_t c = 0; c < t.columns.size(); ++c) {
    if (t.values[c].size() != t.num_rows()) {
      throw InputError(h5::FileName(g) + ": table column '" + t.columns[c] + "' has a different length");
    }
    Column(g, t.columns[c], t.values[c], t.units.empty() ? "" : t.units[c]);
  }
  h5::WriteAttribute(g, "columns", t.columns);
}

Table ReadTableGroup(hid_t g) {
  Table t;
  t.columns = h5::HasAttribute(g, "columns") ? h5::ReadAttributeStrings(g, "columns") : h5::Children(g);
  for (const auto& c : t.columns) {
    t.values.push_back(ReadColumn<double>(g, c, -1));
    h5::Handle d = h5::OpenDataset(g, c);
    t.units.push_back(h5::FindAttributeString(d.get(), "units").value_or(""));
  }
  return t;
}

}  // namespace tomosinter::store_internal
