// PhantomSolid: the rendered geometry of a scan as an implicit solid, with exact partial volumes.
//
// The solid is  union_i (ball_i minus its marker holes)  union  union_c (neck fillet of contact c).
// It is described in a scaled frame u = (x_world - origin_m) / unit_m (voxel units when rendering),
// as a set of objects (one per particle, one per neck), each with an axis-aligned bounding box and a
// 1-Lipschitz signed-distance bound phi (negative inside, |phi| <= true distance, phi = 0 exactly on
// the surface) with its gradient and the surface's mean curvature.
//
// Neck fillet of a contact between spheres (c1, r1) and (c2, r2) with neck radius a: in the plane
// (z along c1 -> c2, r distance from that axis) a circle of radius rho centred at (z_t, a + rho) is
// tangent to both sphere profiles; the fillet is the triangle (c1, centre, c2) minus that disc,
// revolved about the axis. Its narrowest radius is a; it exists for a > intersection-circle radius.
#pragma once

#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "core/contacts.h"
#include "core/markers.h"
#include "core/particles.h"
#include "core/types.h"

namespace tomosinter::phantom {

// Signed-distance sample of one object.
struct SdfSample {
  double phi = 0.0;         // signed distance bound (negative inside), frame units
  Vec3 grad = Vec3::UnitX();  // gradient of phi (unit length where defined)
  double curvature = 0.0;   // mean curvature of the nearest surface (1/r for a sphere, > 0 convex)
  // Largest principal curvature magnitude (inf where the surface has an edge): sets leaf size.
  double error_curvature = 0.0;
  // phi minus the largest non-selected term of a max/min composition (>= 0); where it exceeds twice
  // a cell's half diagonal, no seam (hole rim, fillet end) crosses the cell.
  double margin = std::numeric_limits<double>::infinity();
};

// Axis-aligned box in frame units.
struct FrameBox {
  Vec3 lo = Vec3::Zero();
  Vec3 hi = Vec3::Zero();
};

// Torus-fillet parameters of a neck in its (z, r) plane; valid = false when no fillet is needed
// (a <= intersection-circle radius) or it cannot be built (a >= the smaller radius).
struct NeckFillet {
  bool valid = false;
  double z_t = 0.0;    // axial position of the fillet circle's centre, from c1
  double rho = 0.0;    // fillet circle radius
  double ring = 0.0;   // radial position of its centre, a + rho
};
NeckFillet SolveNeckFillet(double r1, double r2, double distance, double neck_radius);

class PhantomSolid {
 public:
  struct Options {
    Vec3 origin_m = Vec3::Zero();  // world position of the frame origin, m
    double unit_m = 1.0;           // frame unit, m (the voxel size when rendering), > 0
    bool necks = true;             // build neck fillets
    bool markers = true;           // drill marker holes
  };
  // Throws InputError for an unknown particle id in contacts or markers, a marker wider than the
  // particle's diameter or deeper than its radius, or a neck radius >= the smaller radius.
  PhantomSolid(const ParticleSet& particles, const ContactSet& contacts, const MarkerSet& markers,
               const Options& options);

  std::int32_t num_objects() const { return static_cast<std::int32_t>(bounds_.size()); }
  const FrameBox& bounds(std::int32_t object) const { return bounds_[object]; }
  // Signed distance sample of one object at frame point u.
  SdfSample Evaluate(std::int32_t object, const Vec3& u) const;
  // Inside test (phi < 0 for some object); for tests and sampling references.
  bool Inside(const Vec3& u) const;

  // Fraction of the cube of edge h centred at u inside the union of `candidates` (object indices),
  // by octree subdivision down to `max_depth` levels with plane-cut leaves. Objects not in
  // `candidates` must not intersect the cube.
  // Cells cut by a single smooth surface stop subdividing once the estimated error of the cube of
  // edge h, 0.05 * curvature * h^2 (fitted to sag-corrected plane leaves on spheres), is below
  // `tolerance` (a fraction of a unit cell); seams and edges refine to max_depth.
  double CellFraction(const Vec3& u, double h, std::span<const std::int32_t> candidates,
                      int max_depth, double tolerance) const;

 private:
  struct Sphere {
    Vec3 centre;
    double radius;
    std::int32_t first_hole, num_holes;
  };
  struct Hole {
    Vec3 centre;       // centre of the hole solid (box or cylinder)
    Mat3 axes;         // columns: two transverse axes and the radial axis (world directions)
    Vec3 half;         // half extents along the axes (cylinder: radius, radius, half length)
    bool cylinder;
    double bound;      // radius of a sphere about centre containing the hole
  };
  struct Neck {
    Vec3 c1, axis;     // first sphere centre, unit axis towards the second
    double distance;   // centre distance
    NeckFillet fillet;
    Eigen::Vector2d n1, n2;  // outward normals of the triangle sides through c1 and c2 (z, r)
  };
  SdfSample EvaluateSphere(const Sphere& s, const Vec3& u) const;
  SdfSample EvaluateNeck(const Neck& n, const Vec3& u) const;
  double Recurse(const Vec3& u, double h, std::span<const std::int32_t> cand, int depth,
                 int max_depth, double tol) const;

  std::vector<Sphere> spheres_;
  std::vector<Hole> holes_;
  std::vector<Neck> necks_;
  std::vector<FrameBox> bounds_;  // spheres first, then necks
};

// Volume fraction of the unit cube [0,1]^3 below the plane m . x = alpha, for m >= 0 componentwise
// with m1 + m2 + m3 = 1 (Scardovelli & Zaleski 2000, J. Comput. Phys. 164). For tests and leaves.
double CubePlaneVolume(const Vec3& m, double alpha);
// Fraction of a cube of edge h centred at the sample point inside {phi + grad . (x - u) <= 0}.
double PlaneCellFraction(double phi, const Vec3& grad, double h);

}  // namespace tomosinter::phantom
