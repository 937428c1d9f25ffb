#include "phantom/solid.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>

#include "core/error.h"
#include "core/measure.h"

namespace tomosinter::phantom {
namespace {

constexpr double kHalfDiagonal = 0.86602540378443864676;  // sqrt(3)/2

// Unit vector perpendicular to d (deterministic choice).
Vec3 Perpendicular(const Vec3& d) {
  const Vec3 a = std::abs(d.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  return d.cross(a).normalized();
}

// Exact signed distance of an axis-aligned box of half extents b centred at 0, with gradient and
// the edge margin (how far the nearest face is from an edge or corner, 0 in the corner regions).
void BoxSdf(const Vec3& p, const Vec3& b, double& phi, Vec3& grad, double& margin) {
  const Vec3 q = p.cwiseAbs() - b;
  const Vec3 o = q.cwiseMax(0.0);
  const double on = o.norm();
  int k = 0;
  q.maxCoeff(&k);
  margin = std::numeric_limits<double>::infinity();
  if (on > 0.0) {
    phi = on;
    grad = (o / on).cwiseProduct(p.cwiseSign());
    for (int a = 0; a < 3; ++a)
      if (p[a] == 0.0) grad[a] = 0.0;
    for (int a = 0; a < 3; ++a)
      if (a != k) margin = std::min(margin, std::max(0.0, -q[a]));
    return;
  }
  phi = q[k];
  for (int a = 0; a < 3; ++a)
    if (a != k) margin = std::min(margin, q[k] - q[a]);
  grad = Vec3::Zero();
  grad[k] = p[k] >= 0.0 ? 1.0 : -1.0;
}

// Exact signed distance of a finite cylinder along z (radius rc, half length hz), with gradient.
void CylinderSdf(const Vec3& p, double rc, double hz, double& phi, Vec3& grad, double& curv,
                 double& margin) {
  const double rxy = std::hypot(p.x(), p.y());
  const double qa = rxy - rc, qb = std::abs(p.z()) - hz;
  const Vec3 er = rxy > 0.0 ? Vec3(p.x() / rxy, p.y() / rxy, 0.0) : Vec3::UnitX();
  const Vec3 ez(0.0, 0.0, p.z() >= 0.0 ? 1.0 : -1.0);
  curv = 0.0;
  if (qa > 0.0 || qb > 0.0) {
    const double oa = std::max(qa, 0.0), ob = std::max(qb, 0.0);
    phi = std::hypot(oa, ob);
    grad = (oa * er + ob * ez) / phi;
    margin = qa > 0.0 && qb > 0.0 ? 0.0 : std::max(0.0, -std::min(qa, qb));
    if (qa > 0.0 && qb <= 0.0) curv = 1.0 / (2.0 * rc);
    return;
  }
  margin = std::abs(qa - qb);
  if (qa > qb) {
    phi = qa;
    grad = er;
    curv = 1.0 / (2.0 * rc);  // mean curvature of the cylinder wall (convex as a solid)
  } else {
    phi = qb;
    grad = ez;
  }
}

}  // namespace

NeckFillet SolveNeckFillet(double r1, double r2, double d, double a) {
  NeckFillet f;
  if (!(d > 0.0) || !(a > 0.0) || a >= std::min(r1, r2)) return f;
  if (a <= IntersectionCircleRadius(r1, r2, d) || d <= std::abs(r1 - r2)) return f;
  // z_t = A + B rho (radical-plane relation); |(z_t, a + rho)| = r1 + rho is quadratic in rho.
  const double A = (d * d + r1 * r1 - r2 * r2) / (2.0 * d);
  const double B = (r1 - r2) / d;
  const double qa = B * B, qb = 2.0 * A * B + 2.0 * a - 2.0 * r1, qc = A * A + a * a - r1 * r1;
  double rho = -1.0;
  if (std::abs(qa) < 1e-14) {
    if (qb < 0.0) rho = -qc / qb;
  } else {
    const double disc = qb * qb - 4.0 * qa * qc;
    if (disc >= 0.0) {
      const double s = std::sqrt(disc);
      // Stable roots; take the smallest positive one.
      const double q = -0.5 * (qb + (qb >= 0 ? s : -s));
      const double x1 = q / qa, x2 = q != 0.0 ? qc / q : -1.0;
      for (double x : {x1, x2})
        if (x > 0.0 && (rho < 0.0 || x < rho)) rho = x;
    }
  }
  if (!(rho > 0.0)) return f;
  f.rho = rho;
  f.z_t = A + B * rho;
  f.ring = a + rho;
  // The fillet circle must touch both spheres between their centres.
  f.valid = f.z_t > 0.0 && f.z_t < d;
  return f;
}

double CubePlaneVolume(const Vec3& m_in, double alpha) {
  if (alpha <= 0.0) return 0.0;
  if (alpha >= 1.0) return 1.0;
  if (alpha > 0.5) return 1.0 - CubePlaneVolume(m_in, 1.0 - alpha);
  std::array<double, 3> m{m_in.x(), m_in.y(), m_in.z()};
  std::sort(m.begin(), m.end());
  const double m1 = m[0], m2 = m[1], m3 = m[2], m12 = m1 + m2;
  if (alpha < m1) return alpha * alpha * alpha / (6.0 * m1 * m2 * m3);
  if (alpha < m2) return (3.0 * alpha * alpha - 3.0 * alpha * m1 + m1 * m1) / (6.0 * m2 * m3);
  if (alpha < std::min(m12, m3)) {
    const double t = alpha - m2;
    return (3.0 * alpha * alpha - 3.0 * alpha * m1 + m1 * m1) / (6.0 * m2 * m3) -
           t * t * t / (6.0 * m1 * m2 * m3);
  }
  if (m3 < m12) {  // m3 <= alpha < m12
    const double t2 = alpha - m2, t3 = alpha - m3;
    return (3.0 * alpha * alpha - 3.0 * alpha * m1 + m1 * m1) / (6.0 * m2 * m3) -
           (t2 * t2 * t2 + t3 * t3 * t3) / (6.0 * m1 * m2 * m3);
  }
  return (2.0 * alpha - m12) / (2.0 * m3);  // m12 <= alpha <= 1/2
}

double PlaneCellFraction(double phi, const Vec3& grad, double h) {
  const Vec3 g = grad.cwiseAbs();
  const double s = g.sum();
  if (s < 1e-300) return phi < 0.0 ? 1.0 : 0.0;
  return CubePlaneVolume(g / s, 0.5 - phi / (h * s));
}

PhantomSolid::PhantomSolid(const ParticleSet& p, const ContactSet& c, const MarkerSet& m,
                           const Options& o) {
  CheckOption(o.unit_m > 0.0, "PhantomSolid::Options::unit_m", o.unit_m, "> 0");
  p.Validate("phantom particles");
  const double inv = 1.0 / o.unit_m;
  std::vector<std::int32_t> sphere_of(p.size(), -1);
  // Holes grouped per particle.
  std::vector<std::vector<std::int64_t>> holes_of(p.size());
  if (o.markers) {
    for (std::int64_t k = 0; k < m.size(); ++k) {
      const ParticleIndex pi = p.IndexOf(m.particle[k]);
      if (pi < 0)
        throw InputError("marker " + std::to_string(k) + ": unknown particle id " +
                         std::to_string(m.particle[k]));
      const double r = p.radius_m[pi];
      if (!(m.width_m[k] > 0.0) || !(m.width_m[k] < 2.0 * r) || !(m.depth_m[k] > 0.0) ||
          !(m.depth_m[k] < r))
        throw InputError("marker " + std::to_string(k) + " of particle " +
                         std::to_string(m.particle[k]) + ": width " +
                         internal::ToString(m.width_m[k]) + " m, depth " +
                         internal::ToString(m.depth_m[k]) + " m; need 0 < width < diameter " +
                         internal::ToString(2.0 * r) + " m and 0 < depth < radius");
      holes_of[pi].push_back(k);
    }
  }
  for (std::int64_t i = 0; i < p.size(); ++i) {
    if (p.flags[i] & kParticleRemoved) continue;
    Sphere s;
    s.centre = (p.position_m[i] - o.origin_m) * inv;
    s.radius = p.radius_m[i] * inv;
    s.first_hole = static_cast<std::int32_t>(holes_.size());
    s.num_holes = static_cast<std::int32_t>(holes_of[i].size());
    FrameBox b{s.centre.array() - s.radius, s.centre.array() + s.radius};
    for (std::int64_t k : holes_of[i]) {
      const Vec3 dir_b = m.direction_body[k].normalized();
      const Mat3 rot = p.world_from_particle[i].normalized().toRotationMatrix();
      Hole h;
      h.axes.col(0) = rot * Perpendicular(dir_b);
      h.axes.col(2) = rot * dir_b;
      h.axes.col(1) = h.axes.col(2).cross(h.axes.col(0));
      const double w = m.width_m[k] * inv, depth = m.depth_m[k] * inv;
      const double lo = s.radius - depth, hi = s.radius + w;  // through the curved surface
      h.centre = s.centre + h.axes.col(2) * (0.5 * (lo + hi));
      h.half = Vec3(0.5 * w, 0.5 * w, 0.5 * (hi - lo));
      h.cylinder = m.shape[k] == MarkerShape::kCylinder;
      h.bound = h.half.norm();
      holes_.push_back(h);
    }
    sphere_of[i] = static_cast<std::int32_t>(spheres_.size());
    spheres_.push_back(s);
    bounds_.push_back(b);
  }
  if (!o.necks) return;
  for (std::int64_t k = 0; k < c.size(); ++k) {
    if (!(c.neck_radius_m[k] > 0.0) || (c.flags[k] & kContactWall)) continue;
    const ParticleIndex a = p.IndexOf(c.i[k]), b = p.IndexOf(c.j[k]);
    if (a < 0 || b < 0)
      throw InputError("contact " + std::to_string(k) + ": unknown particle id " +
                       std::to_string(a < 0 ? c.i[k] : c.j[k]));
    if (sphere_of[a] < 0 || sphere_of[b] < 0) continue;
    const Sphere& s1 = spheres_[sphere_of[a]];
    const Sphere& s2 = spheres_[sphere_of[b]];
    const double neck = c.neck_radius_m[k] * inv;
    if (neck >= std::min(s1.radius, s2.radius))
      throw InputError("contact " + std::to_string(k) + " (" + std::to_string(c.i[k]) + ", " +
                       std::to_string(c.j[k]) + "): neck radius " +
                       internal::ToString(c.neck_radius_m[k]) +
                       " m; need neck radius < the smaller particle radius");
    Neck n;
    n.c1 = s1.centre;
    const Vec3 dv = s2.centre - s1.centre;
    n.distance = dv.norm();
    n.fillet = SolveNeckFillet(s1.radius, s2.radius, n.distance, neck);
    if (!n.fillet.valid) continue;
    n.axis = dv / n.distance;
    // Outward normals of the sides c1 -> T and c2 -> T of the triangle (c1, T, c2) in (z, r).
    const Eigen::Vector2d t(n.fillet.z_t, n.fillet.ring);
    const Eigen::Vector2d d1 = t.normalized();
    n.n1 = Eigen::Vector2d(-d1.y(), d1.x());
    if (n.n1.x() > 0.0) n.n1 = -n.n1;  // away from c2 = (d, 0)
    const Eigen::Vector2d d2 = (t - Eigen::Vector2d(n.distance, 0.0)).normalized();
    n.n2 = Eigen::Vector2d(-d2.y(), d2.x());
    if (n.n2.x() < 0.0) n.n2 = -n.n2;  // away from c1
    // Bounds: the cylinder z in [0, d], r <= ring about the axis.
    FrameBox bb;
    const Vec3 e = n.axis;
    const Vec3 ext(n.fillet.ring * std::sqrt(std::max(0.0, 1.0 - e.x() * e.x())),
                   n.fillet.ring * std::sqrt(std::max(0.0, 1.0 - e.y() * e.y())),
                   n.fillet.ring * std::sqrt(std::max(0.0, 1.0 - e.z() * e.z())));
    bb.lo = s1.centre.cwiseMin(s2.centre) - ext;
    bb.hi = s1.centre.cwiseMax(s2.centre) + ext;
    necks_.push_back(n);
    bounds_.push_back(bb);
  }
}

SdfSample PhantomSolid::EvaluateSphere(const Sphere& s, const Vec3& u) const {
  SdfSample out;
  const Vec3 d = u - s.centre;
  const double dn = d.norm();
  out.phi = dn - s.radius;
  out.grad = dn > 0.0 ? Vec3(d / dn) : Vec3::UnitX();
  out.curvature = 1.0 / s.radius;
  out.error_curvature = out.curvature;
  double second = -std::numeric_limits<double>::infinity();
  double hole_edge = std::numeric_limits<double>::infinity();
  for (std::int32_t k = 0; k < s.num_holes; ++k) {
    const Hole& h = holes_[s.first_hole + k];
    // phi_hole >= |u - centre| - bound: when that already keeps -phi_hole below phi_ball the hole
    // is not selected; its term is bounded for the margin without evaluating it.
    const double far = (u - h.centre).norm() - h.bound;
    if (far >= -out.phi) {
      second = std::max(second, -far);
      continue;
    }
    const Vec3 q = h.axes.transpose() * (u - h.centre);
    double phi = 0.0, curv = 0.0, edge = 0.0;
    Vec3 g;
    if (h.cylinder) {
      CylinderSdf(q, h.half.x(), h.half.z(), phi, g, curv, edge);
    } else {
      BoxSdf(q, h.half, phi, g, edge);
    }
    if (-phi > out.phi) {  // solid = ball minus hole: max(phi_ball, -phi_hole)
      second = out.phi;
      out.phi = -phi;
      out.grad = -(h.axes * g);
      out.curvature = -curv;
      out.error_curvature = 2.0 * curv;  // flat box faces: 0; cylinder wall: 1/radius
      hole_edge = edge;
    } else {
      second = std::max(second, -phi);
    }
  }
  out.margin = std::min(out.phi - second, hole_edge);
  return out;
}

SdfSample PhantomSolid::EvaluateNeck(const Neck& n, const Vec3& u) const {
  const Vec3 w = u - n.c1;
  const double z = w.dot(n.axis);
  const Vec3 v = w - z * n.axis;
  const double r = v.norm();
  const Vec3 er = r > 1e-12 ? Vec3(v / r) : Vec3(Perpendicular(n.axis));
  const Eigen::Vector2d pt(z, r);
  // Outside the fillet disc: rho - |P - T|.
  const Eigen::Vector2d dt = pt - Eigen::Vector2d(n.fillet.z_t, n.fillet.ring);
  const double dtn = dt.norm();
  const double terms[3] = {n.fillet.rho - dtn, n.n1.dot(pt),
                           n.n2.dot(pt - Eigen::Vector2d(n.distance, 0.0))};
  int sel = 0;
  if (terms[1] > terms[sel]) sel = 1;
  if (terms[2] > terms[sel]) sel = 2;
  SdfSample out;
  out.phi = terms[sel];
  Eigen::Vector2d g;
  if (sel == 0) {
    g = dtn > 0.0 ? Eigen::Vector2d(-dt / dtn) : Eigen::Vector2d(0.0, 1.0);
    // Saddle: concave meridian (-1/rho), convex parallel (+1/r).
    const double kr = 1.0 / std::max(r, 1e-12);
    out.curvature = 0.5 * (kr - 1.0 / n.fillet.rho);
    out.error_curvature = std::max(kr, 1.0 / n.fillet.rho);
  } else {
    g = sel == 1 ? n.n1 : n.n2;
    out.curvature = 0.0;
    out.error_curvature = 0.0;
  }
  double second = -std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k)
    if (k != sel) second = std::max(second, terms[k]);
  out.margin = out.phi - second;
  out.grad = g.x() * n.axis + g.y() * er;
  return out;
}

SdfSample PhantomSolid::Evaluate(std::int32_t object, const Vec3& u) const {
  const std::int32_t ns = static_cast<std::int32_t>(spheres_.size());
  return object < ns ? EvaluateSphere(spheres_[object], u) : EvaluateNeck(necks_[object - ns], u);
}

bool PhantomSolid::Inside(const Vec3& u) const {
  for (std::int32_t k = 0; k < num_objects(); ++k) {
    const FrameBox& b = bounds_[k];
    if ((u.array() < b.lo.array()).any() || (u.array() > b.hi.array()).any()) continue;
    if (Evaluate(k, u).phi < 0.0) return true;
  }
  return false;
}

double PhantomSolid::CellFraction(const Vec3& u, double h, std::span<const std::int32_t> cand,
                                  int max_depth, double leaf_tolerance) const {
  return Recurse(u, h, cand, 0, max_depth, leaf_tolerance);
}

double PhantomSolid::Recurse(const Vec3& u, double h, std::span<const std::int32_t> cand,
                             int depth, int max_depth, double tol) const {
  const double reach = kHalfDiagonal * h;
  // Candidates that may cut this cell; the nearest one decides the leaf plane.
  constexpr int kMaxLocal = 64;
  std::array<std::int32_t, kMaxLocal> local{};
  int num_local = 0;
  bool overflow = false;
  SdfSample best;
  best.phi = std::numeric_limits<double>::infinity();
  std::array<Vec3, kMaxLocal> local_grad;
  double max_error_curvature = 0.0, min_margin = std::numeric_limits<double>::infinity();
  for (std::int32_t k : cand) {
    const SdfSample s = Evaluate(k, u);
    if (s.phi <= -reach) return 1.0;
    if (s.phi >= reach) continue;
    if (num_local < kMaxLocal) {
      local_grad[num_local] = s.grad;
      local[num_local++] = k;
    } else {
      overflow = true;
    }
    if (s.phi < best.phi) best = s;
    max_error_curvature = std::max(max_error_curvature, s.error_curvature);
    min_margin = std::min(min_margin, s.margin);
  }
  if (num_local == 0) return 0.0;
  // Several objects cut the cell: the union is still one smooth surface if their normals agree
  // (tangent joins such as a neck fillet meeting its sphere, or one surface hidden behind another).
  bool aligned = !overflow;
  for (int k = 0; k < num_local && aligned; ++k) aligned = local_grad[k].dot(best.grad) > 0.995;
  // Leaf error model (frame units, fitted to the sag-corrected plane leaf on spheres): a leaf of
  // edge h errs by ~0.05 kappa h^4 and a surface crosses ~1/h^2 of them per unit cell, so the
  // cell's error stays below tol when 0.05 kappa h^2 <= tol.
  const bool smooth_single = aligned && min_margin > 2.0 * reach &&
                             0.05 * max_error_curvature * h * h <= tol;
  if (depth >= max_depth || smooth_single) {
    // Plane through the nearest surface, shifted by the mean sag of a curved surface over the cell.
    return PlaneCellFraction(best.phi + best.curvature * h * h / 12.0, best.grad, h);
  }
  const std::span<const std::int32_t> next =
      overflow ? cand : std::span<const std::int32_t>(local.data(), num_local);
  const double q = 0.25 * h;
  double sum = 0.0;
  for (int c = 0; c < 8; ++c) {
    const Vec3 uc(u.x() + ((c & 1) ? q : -q), u.y() + ((c & 2) ? q : -q),
                  u.z() + ((c & 4) ? q : -q));
    sum += Recurse(uc, 0.5 * h, next, depth + 1, max_depth, tol);
  }
  return 0.125 * sum;
}

}  // namespace tomosinter::phantom
