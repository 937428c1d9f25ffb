#include "dem/network.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter::dem {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

Mat3 Skew(const Vec3& c) {  // Skew(c) v = c x v
  Mat3 m;
  m << 0.0, -c.z(), c.y(), c.z(), 0.0, -c.x(), -c.y(), c.x(), 0.0;
  return m;
}
Mat3 DampingMatrix(const ContactTerm& t) {  // D = c_n n n^T + c_t (I - n n^T)
  return t.c_t * Mat3::Identity() + (t.c_n - t.c_t) * t.n * t.n.transpose();
}
bool ContactLess(const DemContact& a, const DemContact& b) {
  return a.i != b.i ? a.i < b.i : a.j < b.j;
}
// v_rel of contact t for velocities u; a periodic partner's image moves with the cell, v_j + diag(e) s
// (dem/periodic_box.h), returned in *image_v (0 otherwise).
Vec3 ContactRelativeVelocity(const DemState& s, const ContactTerm& t, const Eigen::VectorXd& u, Vec3* image_v) {
  Vec3 v_rel = u.segment<3>(6 * t.i) + u.segment<3>(6 * t.i + 3).cross(t.c_i);
  if (t.j >= 0) v_rel -= u.segment<3>(6 * t.j) + u.segment<3>(6 * t.j + 3).cross(t.c_j);
  *image_v = t.j >= 0 && s.periodic()
                 ? Vec3(s.box_rate.cwiseProduct(s.Branch(t.i, t.j) - (s.position_m[t.j] - s.position_m[t.i])))
                 : Vec3::Zero();
  return v_rel - *image_v;
}
static_assert(kNormalViscosityNeckPower == 4 && kTangentialViscosityNeckPower == 2,
              "TravelAverage integrates c_n ~ (a^2)^2 and c_t ~ a^2");
}  // namespace

double ClampedPowerMean(double s0, double x, double lo, double hi, int p) {
  lo = std::min(lo, hi);
  auto pw = [p](double v) { return p == 1 ? v : v * v; };
  if (!(std::abs(x) > 0.0)) return pw(std::min(std::max(s0, lo), hi));
  const double a = std::min(s0, s0 + x), b = std::max(s0, s0 + x);
  double integral = 0.0;
  if (a < lo) integral += pw(lo) * (std::min(b, lo) - a);  // below the floor: constant
  if (b > hi) integral += pw(hi) * (b - std::max(a, hi));  // above the cap: constant
  const double p0 = std::max(a, lo), q0 = std::min(b, hi);
  if (q0 > p0)  // int s ds, int s^2 ds in a cancellation-free form
    integral += p == 1 ? (q0 - p0) * 0.5 * (p0 + q0) : (q0 - p0) * (p0 * p0 + p0 * q0 + q0 * q0) / 3.0;
  return integral / (b - a);
}

double DeterministicDot(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  constexpr int kBlocks = 64;
  const Eigen::Index n = a.size();
  double partial[kBlocks];
#pragma omp parallel for schedule(static) if (n > 8 * kParallelMin)
  for (int blk = 0; blk < kBlocks; ++blk) {
    const Eigen::Index lo = n * blk / kBlocks, hi = n * (blk + 1) / kBlocks;
    double s = 0.0;
    for (Eigen::Index k = lo; k < hi; ++k) s += a[k] * b[k];
    partial[blk] = s;
  }
  double s = 0.0;
  for (double p : partial) s += p;
  return s;
}

Network::Network(const std::vector<Material>& materials, const SimulationOptions& options)
    : materials_(materials),
      options_(options),
      law_mm_(ContactLaw::Make(options.law_metal_metal)),
      law_mi_(ContactLaw::Make(options.law_metal_inclusion)),
      law_ii_(ContactLaw::Make(options.law_inclusion_inclusion)),
      law_wall_(ContactLaw::Make(options.law_wall)) {}

bool Network::Sinters(const DemState& s, std::int64_t p) const {
  return materials_[s.material[p]].sintering && !(s.flags[p] & kParticleInclusion);
}

const ContactLaw& Network::LawFor(const DemState& s, std::int64_t i, std::int64_t j) const {
  if (j < 0) return law_wall_;
  const bool si = Sinters(s, i), sj = Sinters(s, j);
  if (si && sj) return law_mm_;
  if (si || sj) return law_mi_;
  return law_ii_;
}

double Network::EquivalentRadius(const DemState& s, const DemContact& c) const {
  const double rj = c.j >= 0 ? s.radius_m[c.j] : kInf;
  return LawFor(s, c.i, c.j).EquivalentRadius(s.radius_m[c.i], rj, Sinters(s, c.i),
                                               c.j >= 0 && Sinters(s, c.j));
}

ContactGeometry Network::Geometry(const DemState& s, const DemContact& c) const {
  const Vec3& x = s.position_m[c.i];
  if (c.j >= 0)  // periodic: the partner's nearest image (free boundaries keep x_j bit-exact)
    return SphereSphereGeometry(x, s.radius_m[c.i], s.periodic() ? Vec3(x + s.Branch(c.i, c.j)) : s.position_m[c.j],
                                s.radius_m[c.j]);
  // Rigid cylinder along z (capillary): nearest wall point and inward normal.
  const Vec3 axis(options_.cylinder_centre_x_m, options_.cylinder_centre_y_m, x.z());
  Vec3 rho = x - axis;
  const double d = rho.norm();
  rho = d > 0.0 ? Vec3(rho / d) : Vec3::UnitX();
  return SphereWallGeometry(x, s.radius_m[c.i], axis + options_.cylinder_radius_m * rho, -rho);
}

void Network::SeedContacts(DemState* s) {
  num_particles_ = s->size();
  mean_radius_m_ = 0.0;
  for (double r : s->radius_m) mean_radius_m_ += r;
  if (num_particles_ > 0) mean_radius_m_ /= static_cast<double>(num_particles_);
  std::vector<DemContact> seeded;
  for (DemContact c : s->contacts) {
    const ContactGeometry g = Geometry(*s, c);
    const double rmin = c.j >= 0 ? std::min(s->radius_m[c.i], s->radius_m[c.j]) : s->radius_m[c.i];
    if (g.overlap_m > options_.max_initial_overlap_frac * rmin)
      throw InputError("initial contact of particles " + std::to_string(s->id[c.i]) + " and " +
                       (c.j >= 0 ? std::to_string(s->id[c.j]) : std::string("wall")) + ": overlap h = " +
                       internal::ToString(g.overlap_m) + " m. Violated constraint: h <= " +
                       internal::ToString(options_.max_initial_overlap_frac) + " * min(R_i, R_j) = " +
                       internal::ToString(options_.max_initial_overlap_frac * rmin) + " m");
    c.h0_m = g.overlap_m;
    if (c.a0_m <= 0.0) {
      if (g.overlap_m <= 0.0) continue;  // a measured gap without a neck is not a contact
      c.a0_m = std::sqrt(2.0 * EquivalentRadius(*s, c) * g.overlap_m);  // a^2 = 2 R h from h0
    } else {
      c.flags |= kContactNeck;
    }
    seeded.push_back(c);
  }
  std::sort(seeded.begin(), seeded.end(), ContactLess);
  seeded.erase(std::unique(seeded.begin(), seeded.end(),
                           [](const DemContact& a, const DemContact& b) { return a.i == b.i && a.j == b.j; }),
               seeded.end());
  s->contacts = std::move(seeded);
  neighbours_.Invalidate();
  UpdateContacts(s);
  for (const DemContact& c : s->contacts) {
    const double rmin = c.j >= 0 ? std::min(s->radius_m[c.i], s->radius_m[c.j]) : s->radius_m[c.i];
    if (c.overlap_m > options_.max_initial_overlap_frac * rmin)
      throw InputError("initial overlap of particles " + std::to_string(s->id[c.i]) + " and " +
                       (c.j >= 0 ? std::to_string(s->id[c.j]) : std::string("wall")) + ": h = " +
                       internal::ToString(c.overlap_m) + " m. Violated constraint: h <= " +
                       internal::ToString(options_.max_initial_overlap_frac) + " * min(R_i, R_j)");
  }
}

void Network::UpdateContacts(DemState* s, std::int64_t* formed, std::int64_t* broken) {
  num_particles_ = s->size();
  std::int64_t n_broken = 0, n_formed = 0;
  // Existing contacts: new overlap, neck, break on separation.
  std::vector<char> keep(s->contacts.size(), 1);
#pragma omp parallel for schedule(static) reduction(+ : n_broken) if (static_cast<std::int64_t>(s->contacts.size()) > kParallelMin)
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(s->contacts.size()); ++k) {
    DemContact& c = s->contacts[k];
    const ContactGeometry g = Geometry(*s, c);
    c.overlap_m = g.overlap_m;
    const double rcap = c.j >= 0 ? std::min(s->radius_m[c.i], s->radius_m[c.j]) : s->radius_m[c.i];
    double a2 = 0.0;
    c.neck_radius_m = CobleNeckRadius(c.a0_m, c.h0_m, c.overlap_m, EquivalentRadius(*s, c), rcap, &a2);
    // Separated: no overlap and (for necked contacts) the Coble neck has vanished.
    if (g.overlap_m < 0.0 && (a2 <= 0.0 || c.j < 0 || !LawFor(*s, c.i, c.j).viscous())) {
      keep[k] = 0;
      ++n_broken;
    }
  }
  if (n_broken > 0) {
    std::vector<DemContact> kept;
    kept.reserve(s->contacts.size());
    for (std::size_t k = 0; k < s->contacts.size(); ++k)
      if (keep[k]) kept.push_back(s->contacts[k]);
    s->contacts = std::move(kept);
  }
  // New contacts where spheres touch.
  if (neighbours_.NeedsRebuild(s->position_m, s->radius_m, s->box_m))
    neighbours_.Build(s->position_m, s->radius_m, options_.neighbour_skin_frac * mean_radius_m_, s->box_m);
  std::vector<std::int64_t> first(s->size() + 1, 0);
  for (const DemContact& c : s->contacts) ++first[c.i + 1];
  for (std::int64_t p = 0; p < s->size(); ++p) first[p + 1] += first[p];
  std::vector<DemContact> added;
  for (std::int64_t i = 0; i < s->size(); ++i) {
    for (const std::int64_t* it = neighbours_.begin(i); it != neighbours_.end(i); ++it) {
      const std::int64_t j = *it;
      const Vec3 d = s->Branch(i, j);  // minimum image in a periodic box
      const double reach = s->radius_m[i] + s->radius_m[j];
      if (d.squaredNorm() >= reach * reach) continue;
      bool exists = false;
      for (std::int64_t k = first[i]; k < first[i + 1] && !exists; ++k) exists = s->contacts[k].j == j;
      if (exists) continue;
      DemContact c;
      c.i = i;
      c.j = j;
      added.push_back(c);
    }
    if (options_.boundary == "cylinder") {
      DemContact c;
      c.i = i;
      c.j = kWallIndex;
      const bool exists = first[i + 1] > first[i] && s->contacts[first[i]].j == kWallIndex;
      if (!exists && Geometry(*s, c).overlap_m > 0.0) added.push_back(c);
    }
  }
  for (DemContact& c : added) {
    const ContactGeometry g = Geometry(*s, c);
    c.h0_m = c.overlap_m = g.overlap_m;
    const double R = EquivalentRadius(*s, c);
    c.a0_m = std::sqrt(2.0 * R * std::max(g.overlap_m, 0.0));  // a^2 = 2 R h from h0 (PHYSICS.md)
    const double rcap = c.j >= 0 ? std::min(s->radius_m[c.i], s->radius_m[c.j]) : s->radius_m[c.i];
    c.neck_radius_m = CobleNeckRadius(c.a0_m, c.h0_m, c.overlap_m, R, rcap);
    c.lens_volume_m3 = c.j >= 0 ? LensVolume(s->radius_m[c.i], s->radius_m[c.j], g.distance_m) : 0.0;
  }
  n_formed = static_cast<std::int64_t>(added.size());
  if (!added.empty()) {
    s->contacts.insert(s->contacts.end(), added.begin(), added.end());
    std::sort(s->contacts.begin(), s->contacts.end(), ContactLess);  // canonical order (resume)
  }
  if (formed) *formed = n_formed;
  if (broken) *broken = n_broken;
}

void Network::Evaluate(DemState* s, const std::vector<double>& delta_b_of_material, double elastic_dt,
                       const std::vector<double>& masses) {
  const std::int64_t nc = static_cast<std::int64_t>(s->contacts.size());
  terms_.resize(nc);
  static const Material kWall = [] {
    Material m;
    m.sintering = false;
    return m;
  }();
  Material wall = kWall;
  wall.youngs_modulus = options_.wall_youngs_modulus;
  wall.poisson_ratio = options_.wall_poisson_ratio;
#pragma omp parallel for schedule(static) if (nc > kParallelMin)
  for (std::int64_t k = 0; k < nc; ++k) {
    DemContact& c = s->contacts[k];
    ContactInput in;
    in.geometry = Geometry(*s, c);
    in.radius_i_m = s->radius_m[c.i];
    in.radius_j_m = c.j >= 0 ? s->radius_m[c.j] : kInf;
    in.material_i = &materials_[s->material[c.i]];
    in.material_j = c.j >= 0 ? &materials_[s->material[c.j]] : &wall;
    const bool si = Sinters(*s, c.i), sj = c.j >= 0 && Sinters(*s, c.j);
    // Delta_b of the contact: mean over its sintering partners (docs/dem.md).
    double db = 0.0;
    int ns = 0;
    if (si) { db += delta_b_of_material[s->material[c.i]]; ++ns; }
    if (sj) { db += delta_b_of_material[s->material[c.j]]; ++ns; }
    in.delta_b = ns > 0 ? db / ns : 0.0;
    const ContactLaw& law = LawFor(*s, c.i, c.j);
    in.equivalent_radius_m = EquivalentRadius(*s, c);
    in.neck_radius_m = c.neck_radius_m;
    ContactResponse r;
    law.Evaluate(in, &r);
    if (r.equilibrium) c.flags |= kContactEquilibrium; else c.flags &= ~kContactEquilibrium;
    ContactTerm& t = terms_[k];
    t.i = c.i;
    t.j = c.j;
    t.n = in.geometry.normal;
    t.c_i = in.geometry.arm_i_m;
    t.c_j = in.geometry.arm_j_m;
    t.f0 = r.static_normal_N;
    t.k_n = r.k_n;
    t.c_t = r.c_t;
    t.c_n = r.c_n + r.k_n * elastic_dt;
    t.c_n0 = r.c_n;
    t.c_t0 = r.c_t;
    t.travel = law.viscous() && r.k_n == 0.0 && (r.c_n > 0.0 || r.c_t > 0.0);
    if (t.travel) {
      const double R = in.equivalent_radius_m;
      const double rcap = c.j >= 0 ? std::min(in.radius_i_m, in.radius_j_m) : in.radius_i_m;
      CobleNeckRadius(c.a0_m, c.h0_m, in.geometry.overlap_m, R, rcap, &t.a2_raw);
      t.a2_min = (kNeckFloorFraction * R) * (kNeckFloorFraction * R);
      t.a2_max = rcap * rcap;
      t.two_r = 2.0 * R;
      t.a2_eq = r.equilibrium_neck_m * r.equilibrium_neck_m;
    }
    if (!masses.empty() && r.k_n > 0.0 && options_.hertz_damping_ratio > 0.0) {
      const double m_eff = c.j >= 0 ? masses[c.i] * masses[c.j] / (masses[c.i] + masses[c.j]) : masses[c.i];
      t.c_n += 2.0 * options_.hertz_damping_ratio * std::sqrt(m_eff * r.k_n);
    }
  }
  RebuildAdjacency();
}

void Network::RebuildAdjacency() {
  const std::int64_t n = num_particles_;
  adj_offset_.assign(n + 1, 0);
  for (const ContactTerm& t : terms_) {
    ++adj_offset_[t.i + 1];
    if (t.j >= 0) ++adj_offset_[t.j + 1];
  }
  for (std::int64_t p = 0; p < n; ++p) adj_offset_[p + 1] += adj_offset_[p];
  adj_contact_.resize(adj_offset_[n]);
  std::vector<std::int64_t> fill(adj_offset_.begin(), adj_offset_.end() - 1);
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(terms_.size()); ++k) {
    adj_contact_[fill[terms_[k].i]++] = 2 * k;
    if (terms_[k].j >= 0) adj_contact_[fill[terms_[k].j]++] = 2 * k + 1;
  }
}

void Network::Multiply(const Eigen::VectorXd& u, Eigen::VectorXd* y) const {
  const std::int64_t nc = static_cast<std::int64_t>(terms_.size());
  scratch_f_.resize(nc);
#pragma omp parallel for schedule(static) if (nc > kParallelMin)
  for (std::int64_t k = 0; k < nc; ++k) {
    const ContactTerm& t = terms_[k];
    Vec3 v_rel = u.segment<3>(6 * t.i) + u.segment<3>(6 * t.i + 3).cross(t.c_i);
    if (t.j >= 0) v_rel -= u.segment<3>(6 * t.j) + u.segment<3>(6 * t.j + 3).cross(t.c_j);
    const double vn = v_rel.dot(t.n);
    scratch_f_[k] = t.c_t * v_rel + (t.c_n - t.c_t) * vn * t.n;  // D v_rel
  }
  y->resize(6 * num_particles_);
#pragma omp parallel for schedule(static) if (num_particles_ > kParallelMin)
  for (std::int64_t p = 0; p < num_particles_; ++p) {
    Vec3 f = Vec3::Zero(), m = Vec3::Zero();
    for (std::int64_t e = adj_offset_[p]; e < adj_offset_[p + 1]; ++e) {
      const std::int64_t k = adj_contact_[e] >> 1;
      const ContactTerm& t = terms_[k];
      if ((adj_contact_[e] & 1) == 0) { f += scratch_f_[k]; m += t.c_i.cross(scratch_f_[k]); }
      else { f -= scratch_f_[k]; m -= t.c_j.cross(scratch_f_[k]); }
    }
    y->segment<3>(6 * p) = f;
    y->segment<3>(6 * p + 3) = m;
  }
}

void Network::StaticForce(Eigen::VectorXd* b) const {
  b->setZero(6 * num_particles_);
#pragma omp parallel for schedule(static) if (num_particles_ > kParallelMin)
  for (std::int64_t p = 0; p < num_particles_; ++p) {
    Vec3 f = Vec3::Zero(), m = Vec3::Zero();
    for (std::int64_t e = adj_offset_[p]; e < adj_offset_[p + 1]; ++e) {
      const ContactTerm& t = terms_[adj_contact_[e] >> 1];
      const Vec3 fi = -t.f0 * t.n;  // force on i: -F_n n (PHYSICS.md "Forces")
      if ((adj_contact_[e] & 1) == 0) { f += fi; m += t.c_i.cross(fi); }
      else { f -= fi; m -= t.c_j.cross(fi); }
    }
    b->segment<3>(6 * p) = f;
    b->segment<3>(6 * p + 3) = m;
  }
}

void Network::DiagonalBlocks(std::vector<Mat6>* blocks) const {
  blocks->assign(num_particles_, Mat6::Zero());
#pragma omp parallel for schedule(static) if (num_particles_ > kParallelMin)
  for (std::int64_t p = 0; p < num_particles_; ++p) {
    Mat6& blk = (*blocks)[p];
    for (std::int64_t e = adj_offset_[p]; e < adj_offset_[p + 1]; ++e) {
      const ContactTerm& t = terms_[adj_contact_[e] >> 1];
      const Mat3 D = DampingMatrix(t);
      const Mat3 C = Skew((adj_contact_[e] & 1) == 0 ? t.c_i : t.c_j);
      blk.topLeftCorner<3, 3>() += D;
      blk.topRightCorner<3, 3>() -= D * C;
      blk.bottomLeftCorner<3, 3>() += C * D;
      blk.bottomRightCorner<3, 3>() -= C * D * C;
    }
  }
}

void Network::AssembleSparse(const std::vector<double>& reg_m, const std::vector<double>& reg_i,
                             const std::vector<char>& fixed, Eigen::SparseMatrix<double>* a) const {
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(36 * (num_particles_ + 2 * terms_.size()));
  std::vector<Mat6> blocks;
  DiagonalBlocks(&blocks);
  for (std::int64_t p = 0; p < num_particles_; ++p) {
    if (fixed[p]) {
      for (int r = 0; r < 6; ++r) trip.emplace_back(6 * p + r, 6 * p + r, 1.0);
      continue;
    }
    Mat6 b = blocks[p];
    b.diagonal().head<3>().array() += reg_m[p];
    b.diagonal().tail<3>().array() += reg_i[p];
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) trip.emplace_back(6 * p + r, 6 * p + c, b(r, c));
  }
  for (const ContactTerm& t : terms_) {
    if (t.j < 0 || fixed[t.i] || fixed[t.j]) continue;
    const Mat3 D = DampingMatrix(t), Ci = Skew(t.c_i), Cj = Skew(t.c_j);
    Mat6 off;  // B_i^T D B_j
    off << -D, D * Cj, -Ci * D, Ci * D * Cj;
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) {
        trip.emplace_back(6 * t.i + r, 6 * t.j + c, off(r, c));
        trip.emplace_back(6 * t.j + c, 6 * t.i + r, off(r, c));
      }
  }
  a->resize(6 * num_particles_, 6 * num_particles_);
  a->setFromTriplets(trip.begin(), trip.end());
}

void Network::GershgorinBounds(const std::vector<double>& masses, const std::vector<double>& inertias,
                               std::vector<double>* bound) const {
  // Gershgorin on the symmetric S = M^-1/2 K M^-1/2 (same eigenvalues as M^-1 K, unit-consistent).
  bound->assign(num_particles_, 0.0);
#pragma omp parallel for schedule(static) if (num_particles_ > kParallelMin)
  for (std::int64_t p = 0; p < num_particles_; ++p) {
    Vec6 w_self;
    w_self << Vec3::Constant(1.0 / std::sqrt(masses[p])), Vec3::Constant(1.0 / std::sqrt(inertias[p]));
    Vec6 rows = Vec6::Zero();
    for (std::int64_t e = adj_offset_[p]; e < adj_offset_[p + 1]; ++e) {
      const ContactTerm& t = terms_[adj_contact_[e] >> 1];
      const bool side_i = (adj_contact_[e] & 1) == 0;
      const Mat3 D = DampingMatrix(t);
      const Mat3 Cs = Skew(side_i ? t.c_i : t.c_j), Co = Skew(side_i ? t.c_j : t.c_i);
      Mat6 diag, off;
      diag << D, -D * Cs, Cs * D, -Cs * D * Cs;
      off << -D, D * Co, -Cs * D, Cs * D * Co;  // B_s^T D B_o
      rows += (w_self.asDiagonal() * diag * w_self.asDiagonal()).cwiseAbs().rowwise().sum();
      if (t.j >= 0) {
        const std::int64_t q = side_i ? t.j : t.i;
        Vec6 w_other;
        w_other << Vec3::Constant(1.0 / std::sqrt(masses[q])), Vec3::Constant(1.0 / std::sqrt(inertias[q]));
        rows += (w_self.asDiagonal() * off * w_other.asDiagonal()).cwiseAbs().rowwise().sum();
      }
    }
    (*bound)[p] = rows.maxCoeff();
  }
}

double Network::MaxSpringRate(const std::vector<double>& masses) const {
  double w2 = 0.0;
  for (const ContactTerm& t : terms_) {
    if (t.k_n <= 0.0) continue;
    const double m = t.j >= 0 ? std::min(masses[t.i], masses[t.j]) : masses[t.i];
    w2 = std::max(w2, 2.0 * t.k_n / m);
  }
  return w2;
}

void Network::NormalDampingRates(const std::vector<double>& masses, std::vector<double>* rate) const {
  rate->assign(num_particles_, 0.0);
  for (const ContactTerm& t : terms_) {
    (*rate)[t.i] += t.c_n / masses[t.i];
    if (t.j >= 0) (*rate)[t.j] += t.c_n / masses[t.j];
  }
}

double Network::Dissipation(const Eigen::VectorXd& u) const {
  Eigen::VectorXd y;
  Multiply(u, &y);
  return DeterministicDot(u, y);
}

void Network::TravelAverage(const DemState& s, const Eigen::VectorXd& u, double dtheta, bool tangent) {
  const std::int64_t nc = static_cast<std::int64_t>(terms_.size());
#pragma omp parallel for schedule(static) if (nc > kParallelMin)
  for (std::int64_t k = 0; k < nc; ++k) {
    ContactTerm& t = terms_[k];
    if (!t.travel) continue;
    Vec3 image_v;
    const double x = t.two_r * ContactRelativeVelocity(s, t, u, &image_v).dot(t.n) * dtheta;  // d(a^2)
    const double a2 = std::min(std::max(t.a2_raw, t.a2_min), t.a2_max);
    double c_n = t.c_n0 * ClampedPowerMean(t.a2_raw, x, t.a2_min, t.a2_max, 2) / (a2 * a2);
    if (tangent) {
      const double a2_end = std::min(std::max(t.a2_raw + x, t.a2_min), t.a2_max);
      c_n = std::max(c_n, t.c_n0 * a2_end * a2_end / (a2 * a2));
    }
    t.c_n = c_n;
    t.c_t = t.c_t0 * ClampedPowerMean(t.a2_raw, x, t.a2_min, t.a2_max, 1) / a2;
  }
}

const char* StepLimitName(StepLimit limit) {
  switch (limit) {
    case StepLimit::kNone: return "none";
    case StepLimit::kForce: return "force";
    case StepLimit::kNeckEquilibrium: return "neck_equilibrium";
    case StepLimit::kNormalTurn: return "normal_turn";
    case StepLimit::kApproach: return "approach";
    case StepLimit::kGapClosing: return "gap_closing";
    case StepLimit::kGrowth: return "growth";
    case StepLimit::kTarget: return "target";
    case StepLimit::kStability: return "stability";
    case StepLimit::kUnresolved: return "unresolved";
    case StepLimit::kCount: break;
  }
  return "?";
}

double Network::ContactRate(const DemState& s, const Eigen::VectorXd& u, double tolerance, bool integrated_normal,
                            std::int64_t k, StepLimit* kind) const {
  const ContactTerm& t = terms_[k];
  const DemContact& c = s.contacts[k];
  Vec3 image_v;
  const Vec3 v_rel = ContactRelativeVelocity(s, t, u, &image_v);
  const double vn = v_rel.dot(t.n);
  const double ut = (v_rel - vn * t.n).norm();
  // Elastic contacts equilibrate within a step (their displacement does not scale with the step in
  // the quasi-static model): they set no accuracy limit.
  if (!(t.k_n == 0.0 && t.c_n > 0.0)) return 0.0;
  const double R = EquivalentRadius(s, c);
  const double a = c.neck_radius_m, A = a * a;
  // Force accuracy: the step is explicit in the neck geometry, so the contact force is in error by
  // the change of its viscous force over the step, dc_n V_n + dc_t u_t. Bound it by 4 tol times the
  // contact's force scale F = max(|F0|, c_n |V_n|, c_t |u_t|). For a neck carrying its own sintering
  // force (a free pair) this is |da|/a <= tol; a young neck inside a stiffer network (c_n |V_n| <<
  // |F0|: its approach is set by the network) may grow quickly without limiting the step, since its
  // force hardly changes (c_n ~ a^4 ~ h^2 is smooth at the birth of a neck where a ~ sqrt(h) is not).
  // With c_n = k_n a^4, c_t = k_t a^2 and X = d(a^2) = 2 R V_n dt (Coble, PHYSICS.md), exactly:
  //   k_n |2 A X + X^2| |V_n| <= 4 tol F  and  k_t |X| |u_t| <= 4 tol F,  A = a^2.
  const double F = std::max({std::abs(t.f0), t.c_n * std::abs(vn), t.c_t * ut});
  double x = kInf;
  StepLimit force_kind = StepLimit::kForce;
  if (integrated_normal && t.travel) {
    // The normal viscous force is integrated exactly (TravelAverage). The tangential one uses the
    // travel average of c_t = k_t s (s = a^2 from p = A to q = A + X), exact when the step's time
    // is spread evenly over the travel (a contact driven by the network, dt ~ dh); when the neck's
    // own viscosity sets its approach, dt ~ c_n dh ~ s^2 dh, and the time average of c_t is
    // k_t <s^3>/<s^2>, above the travel average by k_t D, D = (p + q)(p - q)^2/(4 (p^2 + pq + q^2))
    // <= (p - q)^2/(3 (p + q)) (second order: A x^2/6 for X = x A). The mean tangential force is
    // then in error by at most k_t D |u_t|: bounded by 2 tol F, as the lagged control bounds the
    // rectangle rule's mean error (half of its force change 4 tol F). Solved for |X| from the
    // bound on D (a quadratic; the smaller root where the neck shrinks).
    // Between the two extremes, with the network's resistance c_net in series with the neck's own
    // c_n, the time spent per unit travel is ~ c_n + c_net and the time average of c_t exceeds the
    // travel average by k_t D phi, phi = <c_n>/(<c_n> + c_net). The drive of an approaching neck is
    // at least its own sintering force |F0| = (<c_n> + c_net) V_n, so phi <= <c_n> V_n / |F0| (t.c_n
    // is the travel mean here): a young neck pulled in by its sintering force against a stiffer
    // network (phi << 1) has a near-uniform approach, and its a^2 may change by many times itself in
    // one step. Where the neck separates or carries no sintering force, phi = 1.
    if (t.c_t0 > 0.0 && ut > 0.0) {
      const double phi = vn > 0.0 && t.f0 < 0.0 ? std::clamp(t.c_n * vn / -t.f0, 1e-12, 1.0) : 1.0;
      const double b = 2.0 * tolerance * F * A / (t.c_t0 * ut * phi);  // D <= b (m^2)
      const double root = std::sqrt(9.0 * b * b + 24.0 * b * A);
      x = vn >= 0.0 ? 0.5 * (3.0 * b + root) : 12.0 * b * A / (3.0 * b + root);
    }
    if (vn > 0.0 && t.a2_raw < t.a2_eq && std::isfinite(t.a2_eq)) {
      const double x_eq = t.a2_eq * (1.0 + 2.0 * tolerance) - t.a2_raw;
      if (x_eq < x) { x = x_eq; force_kind = StepLimit::kNeckEquilibrium; }
    }
  } else {
    if (vn != 0.0) {
      const double q = 4.0 * tolerance * F * A * A / (t.c_n * std::abs(vn));  // |2AX + X^2| <= q
      x = q / (std::sqrt(A * A + q) + A);                                      // conservative for X < 0
    }
    if (t.c_t > 0.0 && ut > 0.0) x = std::min(x, 4.0 * tolerance * F * A / (t.c_t * ut));
  }
  const double dt_force = vn != 0.0 ? x / (2.0 * R * std::abs(vn)) : kInf;
  // Geometry: the normal turns by |w_t| dt / d (w_t the tangential relative velocity of the
  // centres), the arms and d change by |V_n| dt. The force's direction and arms are the step's
  // start values, so a turn by an angle t changes the contact force by t F (its torque arms by at
  // most t d): bounded like the force change above, t <= 4 tol, and |V_n| dt <= 4 tol d.
  Vec3 w = u.segment<3>(6 * t.i);
  if (t.j >= 0) w -= u.segment<3>(6 * t.j) + image_v;
  const double w_t = (w - w.dot(t.n) * t.n).norm();
  const double d = t.j >= 0 ? (s.radius_m[t.i] + s.radius_m[t.j] - c.overlap_m) : s.radius_m[t.i];
  const double dt_geom = 4.0 * tolerance * d / std::max(w_t + std::abs(vn), 1e-300);
  if (kind) *kind = dt_force <= dt_geom ? force_kind : (w_t >= std::abs(vn) ? StepLimit::kNormalTurn : StepLimit::kApproach);
  return tolerance / std::min(dt_force, dt_geom);
}

double Network::MaxRelativeRate(const DemState& s, const Eigen::VectorXd& u, double tolerance,
                                bool integrated_normal, StepLimitInfo* why) const {
  const std::int64_t nc = static_cast<std::int64_t>(terms_.size());
  // One pass: each thread keeps its largest rate and the first contact with it; the merge keeps the
  // largest, the lower index on ties (deterministic for any thread count).
  double rate = 0.0;
  std::int64_t arg = -1;
  StepLimit arg_kind = StepLimit::kNone;
#pragma omp parallel if (nc > kParallelMin)
  {
    double best = 0.0;
    std::int64_t best_k = -1;
    StepLimit best_kind = StepLimit::kNone;
#pragma omp for schedule(static) nowait
    for (std::int64_t k = 0; k < nc; ++k) {
      StepLimit kind = StepLimit::kNone;
      const double r = ContactRate(s, u, tolerance, integrated_normal, k, why ? &kind : nullptr);
      if (r > best) { best = r; best_k = k; best_kind = kind; }
    }
#pragma omp critical(tomosinter_dem_max_rate)
    if (best > rate || (best == rate && best_k >= 0 && (arg < 0 || best_k < arg))) {
      rate = best;
      arg = best > 0.0 ? best_k : -1;
      arg_kind = best_kind;
    }
  }
  if (why) *why = rate > 0.0 ? StepLimitInfo{arg_kind, arg} : StepLimitInfo{};
  return rate;
}

double Network::GapClosingLimit(const DemState& s, const Eigen::VectorXd& u, double overshoot_frac) const {
  double limit = kInf;
  std::vector<std::int64_t> first(s.size() + 1, 0);
  for (const DemContact& c : s.contacts) ++first[c.i + 1];
  for (std::int64_t p = 0; p < s.size(); ++p) first[p + 1] += first[p];
#pragma omp parallel for schedule(dynamic, 256) reduction(min : limit) if (s.size() > kParallelMin)
  for (std::int64_t i = 0; i < s.size(); ++i) {
    for (const std::int64_t* it = neighbours_.begin(i); it != neighbours_.end(i); ++it) {
      const std::int64_t j = *it;
      bool exists = false;
      for (std::int64_t k = first[i]; k < first[i + 1] && !exists; ++k) exists = s.contacts[k].j == j;
      if (exists) continue;
      const Vec3 branch = s.Branch(i, j);  // minimum image; the image moves with the cell
      const ContactGeometry g = SphereSphereGeometry(s.position_m[i], s.radius_m[i],
                                                     s.periodic() ? Vec3(s.position_m[i] + branch) : s.position_m[j], s.radius_m[j]);
      const Vec3 v_j = u.segment<3>(6 * j) + s.box_rate.cwiseProduct(branch - (s.position_m[j] - s.position_m[i]));
      const Vec3 v_rel = RelativeVelocity(g, u.segment<3>(6 * i), u.segment<3>(6 * i + 3), v_j,
                                          u.segment<3>(6 * j + 3));
      const double vn = NormalApproachRate(g, v_rel);
      if (vn <= 0.0) continue;
      const double gap = std::max(-g.overlap_m, 0.0);
      if (gap >= 0.5 * neighbours_.skin_m()) continue;  // independent of when the list was built
      limit = std::min(limit, (gap + overshoot_frac * std::min(s.radius_m[i], s.radius_m[j])) / vn);
    }
  }
  return limit;
}

}  // namespace tomosinter::dem
