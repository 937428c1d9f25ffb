// DemState: the full state of a sintering DEM run (particles, contacts with history, clocks), SI
// units, world frame. Conversion from/to core ParticleSet/ContactSet and binary checkpoints that
// resume bit-identically.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/contacts.h"
#include "core/particles.h"
#include "core/types.h"

namespace tomosinter::dem {

// Index of the rigid cylindrical wall in DemContact::j (a wall contact has j == kWallIndex).
inline constexpr std::int64_t kWallIndex = -1;

// A contact with its history (PHYSICS.md "Contact kinematics").
struct DemContact {
  std::int64_t i = 0;      // particle index (i < j for particle pairs)
  std::int64_t j = 0;      // particle index, or kWallIndex
  double a0_m = 0.0;       // neck radius when the contact was first seen (measured or sqrt(2 R h0))
  double h0_m = 0.0;       // overlap when the contact was first seen
  double neck_radius_m = 0.0;   // current neck radius a (floored at 1e-3 R, capped at min radius)
  double overlap_m = 0.0;       // current overlap h
  double lens_volume_m3 = 0.0;  // lens volume at the last coarsening update (coarsening only)
  std::uint32_t flags = kContactNone;  // kContactNeck (measured), kContactEquilibrium, kContactWall
};

struct DemState {
  // Clocks.
  double time_s = 0.0;           // physical time
  double reduced_time = 0.0;     // theta = integral Delta_b,ref dt, m^6/J (PHYSICS.md time scaling)
  std::int64_t step = 0;
  double next_step = 0.0;        // integrator's proposed next step (s or theta units; 0 = unknown)
  double mass_scaling = 1.0;     // explicit: current mass-scaling factor

  // Particles (index-aligned arrays).
  std::vector<ParticleId> id;
  std::vector<Vec3> position_m;
  std::vector<Vec3> velocity_m_per_s;     // explicit: physical; implicit: per unit reduced time
  std::vector<Vec3> angular_velocity;     // world frame, same time unit as velocity
  std::vector<Quat> world_from_particle;  // body -> world
  std::vector<Vec3> orientation_vector;   // seed 003 phi, propagated by d(phi)/dt = omega x phi
  std::vector<double> radius_m;
  std::vector<std::int32_t> material;
  std::vector<std::uint32_t> flags;

  std::vector<DemContact> contacts;  // sorted by (i, j), wall contacts (j = -1) first for each i

  // Periodic box (seed 000): edge lengths Lx, Ly, Lz of the orthorhombic cell [0, L)^3; all zero for
  // free and cylinder boundaries. Positions are wrapped into the cell after every step, and every
  // branch vector is taken by the minimum-image convention (Branch). `box_rate` is the cell's
  // homogeneous strain rate dL/L per unit of the velocities' time, solved with zero macroscopic stress
  // (dem/periodic_box.h).
  Vec3 box_m = Vec3::Zero();
  Vec3 box_rate = Vec3::Zero();

  std::int64_t size() const { return static_cast<std::int64_t>(id.size()); }
  bool periodic() const { return box_m.x() > 0.0; }
  // x_j - x_i, by the minimum-image convention in a periodic box.
  Vec3 Branch(std::int64_t i, std::int64_t j) const;
  // Moves every centre into [0, L) (no-op without a box).
  void WrapPositions();
  double BoxVolume() const { return box_m.x() * box_m.y() * box_m.z(); }
  // Removes the particles with remove[k] (contacts touching them dropped, indices remapped).
  void RemoveParticles(const std::vector<bool>& remove);
  double SolidVolume() const;  // sum 4/3 pi r^3
};

// Minimum image of the separation d in a periodic box of edges `box` (box = 0: d unchanged). Exact
// for |d_k| <= 1.5 L_k, which holds for two wrapped centres.
inline Vec3 MinimumImage(Vec3 d, const Vec3& box) {
  for (int k = 0; k < 3; ++k) {
    if (!(box[k] > 0.0)) continue;
    if (d[k] > 0.5 * box[k]) d[k] -= box[k];
    else if (d[k] < -0.5 * box[k]) d[k] += box[k];
  }
  return d;
}

// Writes frames in core types: positions, orientations, radii, materials, flags; contacts with ids,
// overlaps and neck radii (kContactNeck set where a neck exists, kContactEquilibrium, kContactWall).
ParticleSet ToParticleSet(const DemState& s);
// The particle arrays of a state at rest from core particles (ids, positions, radii, materials, flags,
// orientations; orientation vectors = orientation * z); no contacts.
DemState FromParticleSet(const ParticleSet& p);
ContactSet ToContactSet(const DemState& s);

// Binary checkpoint (little-endian doubles, versioned header). Throws FileError.
void WriteCheckpoint(const std::string& path, const DemState& s, const std::string& options_digest);
DemState ReadCheckpoint(const std::string& path, std::string* options_digest);

}  // namespace tomosinter::dem
