// Seeded random (non-lattice) sintered packings with known truth for segmentation tests and the
// bench: a force-biased random packing (phantom::GeneratePacking) in a box, radii scaled up so that
// touching neighbours overlap (Coble necks a^2 = 2 R_eq h, at least `min_neck_ratio` R_eq, at most
// `max_neck_ratio` min(R)), marker holes drilled in random directions. Independent of the lattice
// generator in scene.h: random coordination, neighbour directions and gaps.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>

#include "core/measure.h"
#include "phantom/packing.h"
#include "scene.h"

namespace tomosinter::testing {

struct PackingSceneOptions {
  Shape3 shape{96, 96, 96};
  double radius_vox = 10.0;       // mean radius
  double radius_sigma = 0.08;     // relative standard deviation (lognormal)
  double density = 0.5;           // packing density before the radius scale
  double radius_scale = 1.04;     // > 1: neighbours overlap (pre-sintered)
  double min_neck_ratio = 0.2;    // a >= this * R_eq for every contact
  double max_neck_ratio = 0.5;    // a <= this * min(R_i, R_j)
  double contact_gap_vox = 0.3;   // pairs closer than this get a neck too (neck without overlap)
  int markers = 2;                // holes per sphere (2.5 x 3.5 and 3.5 x 4.5 voxels)
  double blur = 1.0, snr = 10.0;
  unsigned seed = 1;
};

inline LatticeScene MakePacking(const PackingSceneOptions& o) {
  LatticeScene s;
  const double vs = 1e-6;
  phantom::PackingOptions po;
  po.container = phantom::ContainerKind::kBox;
  // The packing fills the volume less 2 voxels per side (spheres cut by the faces are part of the case).
  po.box_size_m = Vec3(o.shape.nx - 4.0, o.shape.ny - 4.0, o.shape.nz - 4.0) * vs;
  po.target_density = o.density;
  po.sizes.kind = phantom::SizeKind::kLognormal;
  po.sizes.mean_radius_m = o.radius_vox * vs;
  po.sizes.sigma_radius_m = o.radius_sigma * o.radius_vox * vs;
  po.sizes.min_radius_m = 0.7 * o.radius_vox * vs;
  po.sizes.max_radius_m = 1.3 * o.radius_vox * vs;
  po.seed = o.seed;
  po.num_threads = 1;
  ParticleSet p = phantom::GeneratePacking(po);
  for (std::int64_t i = 0; i < p.size(); ++i) {
    p.position_m[i] += Vec3::Constant(1.5 * vs);
    p.radius_m[i] *= o.radius_scale;
  }
  const ContactSet geo = FindGeometricContacts(p, o.contact_gap_vox * vs);
  for (std::int64_t k = 0; k < geo.size(); ++k) {
    const double ri = p.radius_m[p.IndexOf(geo.i[k])], rj = p.radius_m[p.IndexOf(geo.j[k])];
    const double r_eq = 2.0 * ri * rj / (ri + rj);
    double a = std::sqrt(2.0 * r_eq * std::max(geo.overlap_m[k], 0.0));
    a = std::clamp(a, o.min_neck_ratio * r_eq, o.max_neck_ratio * std::min(ri, rj));
    s.contacts.Add(geo.i[k], geo.j[k], geo.overlap_m[k], a, kContactNeck);
  }
  std::mt19937 rng(o.seed * 7919u + 13u);
  std::normal_distribution<double> g(0.0, 1.0);
  for (std::int64_t i = 0; i < p.size(); ++i)
    for (int m = 0; m < o.markers; ++m) {
      const Vec3 d = Vec3(g(rng), g(rng), g(rng)).normalized();
      const double w = m == 0 ? 2.5 : 3.5, depth = m == 0 ? 3.5 : 4.5;
      s.markers.Add(p.id[i], d, std::min(w, p.radius_m[i] / vs) * vs, std::min(depth, 0.9 * p.radius_m[i] / vs) * vs);
    }
  s.particles = std::move(p);
  s.render.shape = o.shape;
  s.render.voxel_size_m = vs;
  s.render.apply_imaging = true;
  s.render.imaging.pore_grey = 0.1;
  s.render.imaging.solid_grey = 1.0;
  s.render.imaging.psf_sigma_vox = o.blur;
  s.render.imaging.noise = phantom::NoiseKind::kGaussian;
  s.render.imaging.snr = o.snr;
  s.render.imaging.seed = o.seed;
  return s;
}

}  // namespace tomosinter::testing
