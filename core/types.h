// Basic geometric types and typed ids.
#pragma once

#include <cstdint>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace tomosinter {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
// Orientation of a particle, body -> world (PHYSICS.md): m_world = world_from_particle * m_body.
using Quat = Eigen::Quaterniond;

// Particle id: stable across scans of one series for tracked particles; the invalid value marks
// "none". Ids are values, not indices: ParticleSet keeps the mapping.
using ParticleId = std::int64_t;
inline constexpr ParticleId kInvalidParticleId = -1;

// Index into a ParticleSet's arrays (0..size-1).
using ParticleIndex = std::int64_t;

// Per-particle flags (bit set).
enum ParticleFlag : std::uint32_t {
  kParticleNone = 0,
  kParticleTouchesBorder = 1u << 0,  // cut by the volume or region-of-interest border
  kParticlePoorFit = 1u << 1,        // sphere fit residual or profile count out of bounds
  kParticleInclusion = 1u << 2,      // non-sintering inclusion (seed 000)
  kParticleFixed = 1u << 3,          // held fixed by the simulation
  kParticleRemoved = 1u << 4,        // removed (coarsening); kept for bookkeeping
};

// Per-contact flags (bit set).
enum ContactFlag : std::uint32_t {
  kContactNone = 0,
  kContactAmbiguous = 1u << 0,  // gap below 0.5 voxel: neither counted as contact nor as gap
  kContactNeck = 1u << 1,       // a sinter neck was measured
  kContactEquilibrium = 1u << 2,  // neck reached the dihedral-angle equilibrium (seed 000)
  kContactWall = 1u << 3,       // particle-wall contact (j is a wall index)
};

}  // namespace tomosinter
