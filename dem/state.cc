#include "dem/state.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <type_traits>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter::dem {

void DemState::RemoveParticles(const std::vector<bool>& remove) {
  std::vector<std::int64_t> remap(id.size(), -1);
  std::int64_t n = 0;
  for (std::size_t k = 0; k < id.size(); ++k) {
    if (remove[k]) continue;
    remap[k] = n;
    id[n] = id[k];
    position_m[n] = position_m[k];
    velocity_m_per_s[n] = velocity_m_per_s[k];
    angular_velocity[n] = angular_velocity[k];
    world_from_particle[n] = world_from_particle[k];
    orientation_vector[n] = orientation_vector[k];
    radius_m[n] = radius_m[k];
    material[n] = material[k];
    flags[n] = flags[k];
    ++n;
  }
  id.resize(n);
  position_m.resize(n);
  velocity_m_per_s.resize(n);
  angular_velocity.resize(n);
  world_from_particle.resize(n);
  orientation_vector.resize(n);
  radius_m.resize(n);
  material.resize(n);
  flags.resize(n);
  std::vector<DemContact> kept;
  kept.reserve(contacts.size());
  for (DemContact c : contacts) {
    if (remap[c.i] < 0 || (c.j >= 0 && remap[c.j] < 0)) continue;
    c.i = remap[c.i];
    if (c.j >= 0) c.j = remap[c.j];
    kept.push_back(c);
  }
  contacts = std::move(kept);  // remapping is monotone: order (i, j) preserved
}

Vec3 DemState::Branch(std::int64_t i, std::int64_t j) const {
  const Vec3 d = position_m[j] - position_m[i];
  return periodic() ? MinimumImage(d, box_m) : d;
}

void DemState::WrapPositions() {
  if (!periodic()) return;
  for (Vec3& x : position_m)
    for (int k = 0; k < 3; ++k) {
      x[k] -= box_m[k] * std::floor(x[k] / box_m[k]);
      if (x[k] >= box_m[k]) x[k] = 0.0;  // round-off of -tiny + L
    }
}

double DemState::SolidVolume() const {
  double v = 0.0;
  for (double r : radius_m) v += 4.0 / 3.0 * kPi * r * r * r;
  return v;
}

DemState FromParticleSet(const ParticleSet& p) {
  DemState s;
  s.id = p.id;
  s.position_m = p.position_m;
  s.radius_m = p.radius_m;
  s.material = p.material;
  s.flags = p.flags;
  s.world_from_particle = p.world_from_particle;
  s.velocity_m_per_s.assign(p.size(), Vec3::Zero());
  s.angular_velocity.assign(p.size(), Vec3::Zero());
  s.orientation_vector.reserve(p.size());
  for (const Quat& q : p.world_from_particle) s.orientation_vector.push_back(q * Vec3::UnitZ());
  return s;
}

ParticleSet ToParticleSet(const DemState& s) {
  ParticleSet p;
  p.reserve(s.size());
  for (std::int64_t k = 0; k < s.size(); ++k) {
    p.Add(s.id[k], s.position_m[k], s.radius_m[k], s.material[k]);
    p.world_from_particle.back() = s.world_from_particle[k];
    p.flags.back() = s.flags[k];
  }
  return p;
}

ContactSet ToContactSet(const DemState& s) {
  ContactSet c;
  c.reserve(static_cast<std::int64_t>(s.contacts.size()));
  for (const DemContact& k : s.contacts) {
    const ParticleId pj = k.j >= 0 ? s.id[k.j] : kInvalidParticleId;
    std::uint32_t f = k.flags | kContactNeck;
    if (k.j < 0) {
      // Wall contacts keep i = particle id and j = -1 (kContactWall); ContactSet::Add would swap.
      c.i.push_back(s.id[k.i]);
      c.j.push_back(pj);
      c.overlap_m.push_back(k.overlap_m);
      c.neck_radius_m.push_back(k.neck_radius_m);
      c.flags.push_back(f | kContactWall);
    } else {
      c.Add(s.id[k.i], pj, k.overlap_m, k.neck_radius_m, f);
    }
  }
  return c;
}

namespace {
constexpr char kMagic[8] = {'T', 'S', 'D', 'E', 'M', 'C', 'K', '2'};  // 2: periodic box

class Writer {
 public:
  explicit Writer(const std::string& path) : path_(path), out_(path, std::ios::binary) {
    if (!out_) throw FileError(path, "cannot open checkpoint for writing");
  }
  template <typename T>
  void Pod(const T& v) {
    if constexpr (std::is_same_v<T, Vec3>) {
      for (int k = 0; k < 3; ++k) Pod(v[k]);
    } else {
      static_assert(std::is_trivially_copyable_v<T>);
      out_.write(reinterpret_cast<const char*>(&v), sizeof(T));
    }
  }
  template <typename T>
  void Vector(const std::vector<T>& v) {
    Pod(static_cast<std::uint64_t>(v.size()));
    for (const T& x : v) Pod(x);
  }
  void Finish() {
    out_.flush();
    if (!out_) throw FileError(path_, "write failed");
  }

 private:
  std::string path_;
  std::ofstream out_;
};

class Reader {
 public:
  explicit Reader(const std::string& path) : path_(path), in_(path, std::ios::binary) {
    if (!in_) throw FileError(path, "cannot open checkpoint for reading");
  }
  template <typename T>
  T Pod() {
    if constexpr (std::is_same_v<T, Vec3>) {
      Vec3 v;
      for (int k = 0; k < 3; ++k) v[k] = Pod<double>();
      return v;
    } else {
      T v;
      in_.read(reinterpret_cast<char*>(&v), sizeof(T));
      if (!in_) throw FileError(path_, "truncated checkpoint");
      return v;
    }
  }
  template <typename T>
  std::vector<T> Vector() {
    const auto n = Pod<std::uint64_t>();
    if (n > (1ull << 34)) throw FileError(path_, "corrupt checkpoint (array length " + std::to_string(n) + ")");
    std::vector<T> v(n);
    for (auto& x : v) x = Pod<T>();
    return v;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::ifstream in_;
};
}  // namespace

void WriteCheckpoint(const std::string& path, const DemState& s, const std::string& digest) {
  Writer w(path);
  for (char c : kMagic) w.Pod(c);
  w.Vector(std::vector<char>(digest.begin(), digest.end()));
  w.Pod(s.time_s);
  w.Pod(s.reduced_time);
  w.Pod(s.step);
  w.Pod(s.next_step);
  w.Pod(s.mass_scaling);
  w.Pod(s.box_m);
  w.Pod(s.box_rate);
  w.Vector(s.id);
  w.Vector(s.position_m);
  w.Vector(s.velocity_m_per_s);
  w.Vector(s.angular_velocity);
  std::vector<double> q;
  for (const Quat& x : s.world_from_particle) {
    q.push_back(x.w()); q.push_back(x.x()); q.push_back(x.y()); q.push_back(x.z());
  }
  w.Vector(q);
  w.Vector(s.orientation_vector);
  w.Vector(s.radius_m);
  w.Vector(s.material);
  w.Vector(s.flags);
  w.Vector(s.contacts);
  w.Finish();
}

DemState ReadCheckpoint(const std::string& path, std::string* digest) {
  Reader r(path);
  char magic[8];
  for (char& c : magic) c = r.Pod<char>();
  if (!std::equal(magic, magic + 7, kMagic)) throw FileError(path, "not a tomosinter DEM checkpoint (bad magic)");
  if (magic[7] != kMagic[7])
    throw FileError(path, std::string("DEM checkpoint format version ") + magic[7] + ", this build reads version " +
                              kMagic[7] + " only (rerun the simulation from its scene)");
  const auto d = r.Vector<char>();
  if (digest) digest->assign(d.begin(), d.end());
  DemState s;
  s.time_s = r.Pod<double>();
  s.reduced_time = r.Pod<double>();
  s.step = r.Pod<std::int64_t>();
  s.next_step = r.Pod<double>();
  s.mass_scaling = r.Pod<double>();
  s.box_m = r.Pod<Vec3>();
  s.box_rate = r.Pod<Vec3>();
  s.id = r.Vector<ParticleId>();
  s.position_m = r.Vector<Vec3>();
  s.velocity_m_per_s = r.Vector<Vec3>();
  s.angular_velocity = r.Vector<Vec3>();
  const auto q = r.Vector<double>();
  for (std::size_t k = 0; k + 3 < q.size(); k += 4) s.world_from_particle.emplace_back(q[k], q[k + 1], q[k + 2], q[k + 3]);
  s.orientation_vector = r.Vector<Vec3>();
  s.radius_m = r.Vector<double>();
  s.material = r.Vector<std::int32_t>();
  s.flags = r.Vector<std::uint32_t>();
  s.contacts = r.Vector<DemContact>();
  const std::size_t n = s.id.size();
  if (s.position_m.size() != n || s.velocity_m_per_s.size() != n || s.angular_velocity.size() != n ||
      s.world_from_particle.size() != n || s.orientation_vector.size() != n || s.radius_m.size() != n ||
      s.material.size() != n || s.flags.size() != n)
    throw FileError(path, "corrupt checkpoint (array lengths differ)");
  for (const auto& c : s.contacts)
    if (c.i < 0 || c.i >= static_cast<std::int64_t>(n) || c.j >= static_cast<std::int64_t>(n))
      throw FileError(path, "corrupt checkpoint (contact index out of range)");
  return s;
}

}  // namespace tomosinter::dem
