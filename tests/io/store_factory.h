// Seeded core objects for the store tests.
#pragma once

#include <cmath>
#include <limits>
#include <random>

#include "core/scan.h"
#include "io/store.h"

namespace tomosinter::testing {

inline ParticleSet RandomParticles(int n, unsigned seed, bool with_quality) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1e-3, 1e-3), r(5e-6, 40e-6);
  std::normal_distribution<double> g(0.0, 1.0);
  ParticleSet p;
  for (int k = 0; k < n; ++k) {
    const ParticleIndex i = p.Add(1000 + 7 * k, Vec3(u(rng), u(rng), u(rng)), r(rng), k % 3);
    p.world_from_particle[i] = Quat(g(rng), g(rng), g(rng), g(rng)).normalized();
    p.flags[i] = static_cast<std::uint32_t>(k % 5 == 0 ? kParticleTouchesBorder : kParticleNone) |
                 (k % 7 == 0 ? kParticlePoorFit : 0u);
  }
  if (with_quality) {
    for (int k = 0; k < n; ++k) p.quality.push_back({r(rng) * 0.01, r(rng) * 0.02, r(rng) * 0.03, 10 + k});
  }
  return p;
}

inline ContactSet RandomContacts(const ParticleSet& p, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> h(-1e-6, 3e-6), a(0.0, 1e-5);
  ContactSet c;
  for (std::int64_t k = 0; k + 1 < p.size(); k += 2) {
    c.Add(p.id[static_cast<std::size_t>(k)], p.id[static_cast<std::size_t>(k + 1)], h(rng), a(rng),
          k % 4 == 0 ? kContactNeck : kContactAmbiguous);
  }
  return c;
}

inline MarkerSet RandomMarkers(const ParticleSet& p, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  MarkerSet m;
  for (std::int64_t k = 0; k < p.size(); k += 3) {
    m.Add(p.id[static_cast<std::size_t>(k)], Vec3(g(rng), g(rng), g(rng)).normalized(), 5e-6 + 1e-7 * k, 8e-6,
          k % 2 == 0 ? MarkerShape::kBox : MarkerShape::kCylinder);
  }
  return m;
}

inline Scan RandomScan(int index, int n, unsigned seed, bool with_quality = true) {
  Scan s;
  s.info.name = "scan_" + std::to_string(index);
  s.info.time_s = 600.0 * index + 0.25;
  s.info.temperature_K = 1273.15 + index;
  s.info.voxel_size_m = 1.6e-6;
  s.info.shape = Shape3{100 + index, 120, 80};
  s.info.origin_m = Vec3(1e-5, -2e-5, 3e-5 * index);
  s.info.source = "/data/series/scan_" + std::to_string(index) + ".h5:/entry/data";
  s.particles = RandomParticles(n, seed, with_quality);
  s.contacts = RandomContacts(s.particles, seed + 1);
  if (with_quality) {  // a measured scan's contacts carry the neck evidence (NaN: link not measured)
    for (std::int64_t k = 0; k < s.contacts.size(); ++k) {
      s.contacts.evidence.push_back(k % 5 == 4 ? std::numeric_limits<double>::quiet_NaN() : -3.0 + 2.5 * k);
      s.contacts.probability.push_back(k % 7 == 3 ? std::numeric_limits<double>::quiet_NaN() : 1.0 / (1.0 + k));
    }
    s.coordination_all_confirmed = 5.25;
  }
  s.markers = RandomMarkers(s.particles, seed + 2);
  s.density_voxels = 0.6 + 0.01 * index;
  s.density_particles = 0.61 + 0.01 * index;
  s.coordination_all = 5.5;  // coordination_interior left NaN on purpose
  return s;
}

}  // namespace tomosinter::testing
