#include "core/measure.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include <Eigen/SVD>

#include "core/error.h"

namespace tomosinter {

double RotationAngle(const Quat& q) { return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w())); }

RigidTransform KabschFit(const std::vector<Vec3>& from, const std::vector<Vec3>& to) {
  if (from.size() != to.size())
    throw InputError("KabschFit: point sets differ in size (" + std::to_string(from.size()) + " vs " +
                     std::to_string(to.size()) + ")");
  if (from.size() < 3) throw InputError("KabschFit: needs >= 3 points, got " + std::to_string(from.size()));
  Vec3 ca = Vec3::Zero(), cb = Vec3::Zero();
  for (std::size_t k = 0; k < from.size(); ++k) { ca += from[k]; cb += to[k]; }
  ca /= static_cast<double>(from.size());
  cb /= static_cast<double>(to.size());
  Mat3 H = Mat3::Zero();
  double scale = 0.0;
  for (std::size_t k = 0; k < from.size(); ++k) {
    H += (from[k] - ca) * (to[k] - cb).transpose();
    scale = std::max(scale, (from[k] - ca).norm());
  }
  Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Vec3 s = svd.singularValues();
  if (s(1) <= 1e-12 * std::max(s(0), 1e-300))
    throw NumericalError("KabschFit: points are collinear; the rotation is not determined");
  Mat3 D = Mat3::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  RigidTransform t;
  t.rotation = svd.matrixV() * D * svd.matrixU().transpose();
  t.translation = cb - t.rotation * ca;
  return t;
}

Box3 BoundingBox(const ParticleSet& p) {
  Box3 b;
  if (p.empty()) return b;
  b.lo = Vec3::Constant(std::numeric_limits<double>::infinity());
  b.hi = -b.lo;
  for (std::int64_t k = 0; k < p.size(); ++k) {
    b.lo = b.lo.cwiseMin(p.position_m[k] - Vec3::Constant(p.radius_m[k]));
    b.hi = b.hi.cwiseMax(p.position_m[k] + Vec3::Constant(p.radius_m[k]));
  }
  return b;
}

namespace {
// Uniform cell grid over sphere centres for neighbour queries.
struct CellGrid {
  double cell = 1.0;
  Vec3 lo;
  std::unordered_map<std::int64_t, std::vector<std::int64_t>> cells;
  static std::int64_t Key(std::int64_t x, std::int64_t y, std::int64_t z) {
    return (x & 0x1FFFFF) | ((y & 0x1FFFFF) << 21) | ((z & 0x1FFFFF) << 42);
  }
  Eigen::Array3i CellOf(const Vec3& p) const {
    return ((p - lo) / cell).array().floor().cast<int>();
  }
  CellGrid(const ParticleSet& p, double cell_size) : cell(cell_size) {
    lo = p.empty() ? Vec3::Zero() : p.position_m[0];
    for (const auto& x : p.position_m) lo = lo.cwiseMin(x);
    for (std::int64_t k = 0; k < p.size(); ++k) {
      const auto c = CellOf(p.position_m[k]);
      cells[Key(c(0), c(1), c(2))].push_back(k);
    }
  }
};
}  // namespace

double IntersectionCircleRadius(double r1, double r2, double d) {
  if (d >= r1 + r2 || d <= std::abs(r1 - r2) || d <= 0.0) return 0.0;
  const double x = (d * d + r1 * r1 - r2 * r2) / (2.0 * d);
  return std::sqrt(std::max(0.0, r1 * r1 - x * x));
}

ContactSet FindGeometricContacts(const ParticleSet& p, double gap_tol) {
  ContactSet out;
  if (p.size() < 2) return out;
  const double rmax = *std::max_element(p.radius_m.begin(), p.radius_m.end());
  const CellGrid grid(p, 2.0 * rmax + std::max(gap_tol, 0.0));
  for (std::int64_t a = 0; a < p.size(); ++a) {
    const auto c = grid.CellOf(p.position_m[a]);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          auto it = grid.cells.find(CellGrid::Key(c(0) + dx, c(1) + dy, c(2) + dz));
          if (it == grid.cells.end()) continue;
          for (std::int64_t b : it->second) {
            if (b <= a) continue;
            const double d = (p.position_m[b] - p.position_m[a]).norm();
            const double h = p.radius_m[a] + p.radius_m[b] - d;
            if (h > -gap_tol) {
              const double neck = IntersectionCircleRadius(p.radius_m[a], p.radius_m[b], d);
              out.Add(p.id[a], p.id[b], h, neck, neck > 0 ? kContactNeck : kContactNone);
            }
          }
        }
  }
  return out;
}

double SolidFractionInBox(const ParticleSet& p, const Box3& box, double spacing) {
  CheckOption(spacing > 0, "sampling spacing (m)", spacing, "> 0");
  const Vec3 ext = box.hi - box.lo;
  CheckOption((ext.array() > 0).all(), "measurement box extent", ext.minCoeff(), "> 0 in every axis");
  const Eigen::Array3i n = (ext / spacing).array().ceil().cast<int>().max(1);
  const Vec3 step = ext.array() / n.cast<double>();
  if (p.empty()) return 0.0;
  const double rmax = *std::max_element(p.radius_m.begin(), p.radius_m.end());
  const CellGrid grid(p, 2.0 * rmax);
  std::int64_t solid = 0;
  for (int z = 0; z < n(2); ++z)
    for (int y = 0; y < n(1); ++y)
      for (int x = 0; x < n(0); ++x) {
        const Vec3 q = box.lo + Vec3((x + 0.5) * step(0), (y + 0.5) * step(1), (z + 0.5) * step(2));
        const auto c = grid.CellOf(q);
        bool in = false;
        for (int dz = -1; dz <= 1 && !in; ++dz)
          for (int dy = -1; dy <= 1 && !in; ++dy)
            for (int dx = -1; dx <= 1 && !in; ++dx) {
              auto it = grid.cells.find(CellGrid::Key(c(0) + dx, c(1) + dy, c(2) + dz));
              if (it == grid.cells.end()) continue;
              for (std::int64_t b : it->second) {
                if ((q - p.position_m[b]).squaredNorm() <= p.radius_m[b] * p.radius_m[b]) { in = true; break; }
              }
            }
        solid += in ? 1 : 0;
      }
  return static_cast<double>(solid) / (static_cast<double>(n(0)) * n(1) * n(2));
}

Coordination ComputeCoordination(const ParticleSet& p, const ContactSet& c, double border_m) {
  Coordination out;
  if (p.empty()) return out;
  const bool weighted = c.probability.size() == static_cast<std::size_t>(c.size());
  std::vector<double> count(p.size(), 0.0), confirmed(p.size(), 0.0);
  for (std::int64_t k = 0; k < c.size(); ++k) {
    if (c.flags[k] & kContactWall) continue;
    const bool ambiguous = c.flags[k] & kContactAmbiguous;
    double w = 1.0;
    if (ambiguous) {
      const double pk = weighted ? c.probability[k] : 0.0;
      w = std::isfinite(pk) ? std::clamp(pk, 0.0, 1.0) : 0.0;
    }
    for (const auto id : {c.i[k], c.j[k]}) {
      const auto a = p.IndexOf(id);
      if (a < 0) continue;
      count[a] += w;
      if (!ambiguous) confirmed[a] += 1.0;
    }
  }
  Vec3 lo = p.position_m[0], hi = p.position_m[0];
  for (const auto& x : p.position_m) { lo = lo.cwiseMin(x); hi = hi.cwiseMax(x); }
  double sum = 0, sum_in = 0, sum_c = 0, sum_c_in = 0;
  for (std::int64_t k = 0; k < p.size(); ++k) {
    sum += count[k];
    sum_c += confirmed[k];
    const Vec3& x = p.position_m[k];
    if (((x - lo).array() >= border_m).all() && ((hi - x).array() >= border_m).all()) {
      sum_in += count[k];
      sum_c_in += confirmed[k];
      ++out.num_interior;
    }
  }
  const double np = static_cast<double>(p.size()), ni = static_cast<double>(out.num_interior);
  out.all = sum / np;
  out.all_confirmed = sum_c / np;
  out.interior = out.num_interior > 0 ? sum_in / ni : 0.0;
  out.interior_confirmed = out.num_interior > 0 ? sum_c_in / ni : 0.0;
  return out;
}

}  // namespace tomosinter
