// Measurements of particle sets: one implementation for measured scans and simulated frames
// (PHYSICS.md "Measured and simulated quantities"). Rotations follow PHYSICS.md conventions.
#pragma once

#include <vector>

#include "core/contacts.h"
#include "core/particles.h"
#include "core/types.h"

namespace tomosinter {

// Rotation angle of a unit quaternion, radians in [0, pi]: 2 atan2(|vec(q)|, |w(q)|).
double RotationAngle(const Quat& q);

// Rigid transform `to_from_from` that best maps points `from` onto `to` (Kabsch, unweighted
// centroids, proper rotation). Throws InputError for fewer than 3 points or differing sizes; the
// rotation is well defined only for non-collinear points (collinear input: throws NumericalError).
struct RigidTransform {
  Mat3 rotation = Mat3::Identity();
  Vec3 translation = Vec3::Zero();
  Vec3 operator*(const Vec3& p) const { return rotation * p + translation; }
};
RigidTransform KabschFit(const std::vector<Vec3>& from, const std::vector<Vec3>& to);

// Axis-aligned box in metres.
struct Box3 {
  Vec3 lo = Vec3::Zero();
  Vec3 hi = Vec3::Zero();
  double Volume() const { return (hi - lo).prod(); }
  bool Contains(const Vec3& p) const { return (p.array() >= lo.array()).all() && (p.array() < hi.array()).all(); }
};
// Bounding box of the spheres (centres +- radii).
Box3 BoundingBox(const ParticleSet& p);

// Solid fraction of the union of the spheres inside `box`, by deterministic point sampling on a
// regular grid of spacing `spacing_m` (midpoint rule; error ~ (spacing/R)^2 for the surfaces).
// Overlapping spheres are counted once.
double SolidFractionInBox(const ParticleSet& p, const Box3& box, double spacing_m);

// Pairs whose surfaces are closer than `gap_tolerance_m` (overlap h > -gap_tolerance_m), found with a
// cell list. Neck radius from the sphere-sphere intersection circle where they overlap (0 otherwise).
ContactSet FindGeometricContacts(const ParticleSet& p, double gap_tolerance_m);

// Radius of the circle where two spheres at distance d intersect (0 if they do not).
double IntersectionCircleRadius(double r1, double r2, double d);

// Coordination numbers: mean contacts per particle over all particles, and over interior particles
// (centre at least `border_m` inside the bounding box of all centres). Wall contacts are excluded. An
// ambiguous contact counts with its weight c.probability[k] (the probability that the pair is in
// contact; 0 when c.probability is empty or the entry is not finite), so `all` and `interior` are
// expected values; `*_confirmed` leave every ambiguous contact out (a lower bound).
struct Coordination {
  double all = 0.0;
  double interior = 0.0;
  double all_confirmed = 0.0;
  double interior_confirmed = 0.0;
  std::int64_t num_interior = 0;
};
Coordination ComputeCoordination(const ParticleSet& p, const ContactSet& c, double border_m);

}  // namespace tomosinter
