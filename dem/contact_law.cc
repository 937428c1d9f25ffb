#include "dem/contact_law.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <sstream>

#include "core/error.h"
#include "core/units.h"

namespace tomosinter::dem {

ContactGeometry SphereSphereGeometry(const Vec3& x_i, double r_i, const Vec3& x_j, double r_j) {
  ContactGeometry g;
  const Vec3 d = x_j - x_i;
  g.distance_m = d.norm();
  g.normal = g.distance_m > 0.0 ? Vec3(d / g.distance_m) : Vec3::UnitX();
  g.overlap_m = r_i + r_j - g.distance_m;                 // PHYSICS.md: h = R_i + R_j - |x_j - x_i|
  g.arm_i_m = (r_i - 0.5 * g.overlap_m) * g.normal;       // c_i = (R_i - h/2) n
  g.arm_j_m = -(r_j - 0.5 * g.overlap_m) * g.normal;      // c_j = -(R_j - h/2) n
  return g;
}

ContactGeometry SphereWallGeometry(const Vec3& x_i, double r_i, const Vec3& wall_point,
                                   const Vec3& wall_normal) {
  ContactGeometry g;
  g.normal = -wall_normal;
  g.distance_m = (x_i - wall_point).dot(wall_normal);  // centre-to-wall distance
  g.overlap_m = r_i - g.distance_m;
  g.arm_i_m = (r_i - 0.5 * g.overlap_m) * g.normal;
  g.arm_j_m = Vec3::Zero();
  return g;
}

Vec3 RelativeVelocity(const ContactGeometry& g, const Vec3& v_i, const Vec3& w_i, const Vec3& v_j,
                      const Vec3& w_j) {
  // PHYSICS.md: v_rel = (v_i + w_i x c_i) - (v_j + w_j x c_j).
  return (v_i + w_i.cross(g.arm_i_m)) - (v_j + w_j.cross(g.arm_j_m));
}

Vec3 ForceOnI(const ContactGeometry& g, const ContactResponse& r, const Vec3& v_rel) {
  const double v_n = NormalApproachRate(g, v_rel);
  const Vec3 u_t = v_rel - v_n * g.normal;
  const double f_n = r.static_normal_N + r.c_n * v_n;  // seed 001 Eq. (1): positive = repulsive
  return -f_n * g.normal - r.c_t * u_t;                // f_i = -F_n n + F_t, F_t = -c_t u_t
}

double DihedralEquilibriumNeckRadius(double r_i, double r_j, double psi) {
  if (!(psi > 0.0)) return std::numeric_limits<double>::infinity();
  if (!std::isfinite(r_j)) return r_i * std::sin(std::min(psi, 0.5 * kPi));  // plane limit
  const double d = std::sqrt(r_i * r_i + r_j * r_j + 2.0 * r_i * r_j * std::cos(psi));
  return r_i * r_j * std::sin(psi) / d;
}

double CobleNeckRadius(double a0, double h0, double h, double R, double r_cap, double* a2_raw) {
  const double a2 = a0 * a0 + 2.0 * R * (h - h0);  // PHYSICS.md / seed 001: da/dt = (R/a) V_n
  if (a2_raw) *a2_raw = a2;
  const double a_min = kNeckFloorFraction * R;
  const double a = std::sqrt(std::max(a2, 0.0));
  return std::min(std::max(a, a_min), r_cap);
}

double LensVolume(double r1, double r2, double d) {
  if (d >= r1 + r2) return 0.0;
  const double rmin = std::min(r1, r2), rmax = std::max(r1, r2);
  if (d <= rmax - rmin) return 4.0 / 3.0 * kPi * rmin * rmin * rmin;  // small sphere inside
  const double s = r1 + r2 - d;
  return kPi * s * s * (d * d + 2.0 * d * (r1 + r2) - 3.0 * (r1 - r2) * (r1 - r2)) / (12.0 * d);
}

namespace {

// Sintering parameters of a contact: the mean over its sintering partners (one for metal-inclusion
// and wall contacts). Documented in docs/dem.md.
struct SinterParams {
  double alpha = 0.0, beta = 1.0, gamma_s = 0.0, eta = 0.0, psi_rad = 0.0;
};
SinterParams SinteringParams(const ContactInput& in) {
  SinterParams p;
  int n = 0;
  p.beta = 0.0;
  for (const Material* m : {in.material_i, in.material_j}) {
    if (m == nullptr || !m->sintering) continue;
    p.alpha += m->alpha;
    p.beta += m->beta;
    p.gamma_s += m->gamma_s;
    p.eta += m->eta;
    p.psi_rad += DegreesToRadians(m->dihedral_angle_deg);
    ++n;
  }
  if (n == 0) return SinterParams{};
  p.alpha /= n;
  p.beta /= n;
  p.gamma_s /= n;
  p.eta /= n;
  p.psi_rad /= n;
  return p;
}

// --- radius models ---
class PairRadius : public RadiusModel {  // seed 001: R = 2 R_i R_j/(R_i + R_j); wall: 2 R_i
 public:
  double EquivalentRadius(double r_i, double r_j, bool, bool) const override {
    if (!std::isfinite(r_j)) return 2.0 * r_i;
    return 2.0 * r_i * r_j / (r_i + r_j);
  }
};
class OnPlaneRadius : public RadiusModel {  // seed 000: metal particle on a plane, R = 2 R_metal
 public:
  double EquivalentRadius(double r_i, double r_j, bool i_sinters, bool j_sinters) const override {
    if (i_sinters && !j_sinters) return 2.0 * r_i;
    if (j_sinters && !i_sinters) return 2.0 * r_j;
    return PairRadius().EquivalentRadius(r_i, r_j, i_sinters, j_sinters);
  }
};
class StarRadius : public RadiusModel {  // elastic laws: R* = R_i R_j/(R_i + R_j) = R/2
 public:
  double EquivalentRadius(double r_i, double r_j, bool, bool) const override {
    if (!std::isfinite(r_j)) return r_i;
    return r_i * r_j / (r_i + r_j);
  }
};

// --- normal models ---
// seed 001 Eq. (1): F_n = -(alpha/beta) pi R gamma_s + pi a^4/(2 beta Delta_b) V_n. alpha_override > 0
// replaces the material alpha (seed 002 presets).
class ParhamiMcMeeking : public NormalModel {
 public:
  explicit ParhamiMcMeeking(double alpha_override = 0.0) : alpha_override_(alpha_override) {}
  void Evaluate(const ContactInput& in, ContactResponse* out) const override {
    const SinterParams p = SinteringParams(in);
    const double alpha = alpha_override_ > 0.0 ? alpha_override_ : p.alpha;
    const double R = in.equivalent_radius_m, a = in.neck_radius_m;
    out->static_normal_N = out->equilibrium ? 0.0 : -(alpha / p.beta) * kPi * R * p.gamma_s;
    out->c_n = in.delta_b > 0.0 ? kPi * a * a * a * a / (2.0 * p.beta * in.delta_b) : 0.0;
  }

 private:
  double alpha_override_;
};
// Hertz: F = (4/3) E* sqrt(R*) h^(3/2), 1/E* = (1-nu_1^2)/E_1 + (1-nu_2^2)/E_2 (seed 000). R* is
// computed here from the radii (not from the radius model) to keep R and R* apart by name.
class Hertz : public NormalModel {
 public:
  void Evaluate(const ContactInput& in, ContactResponse* out) const override {
    double inv_e = 0.0;
    for (const Material* m : {in.material_i, in.material_j}) {
      if (m == nullptr) continue;  // rigid wall
      if (m->youngs_modulus > 0.0)
        inv_e += (1.0 - m->poisson_ratio * m->poisson_ratio) / m->youngs_modulus;
    }
    const double r_star = StarRadius().EquivalentRadius(in.radius_i_m, in.radius_j_m, false, false);
    const double h = std::max(in.geometry.overlap_m, 0.0);
    if (inv_e <= 0.0 || h <= 0.0) return;
    const double e_star = 1.0 / inv_e;
    out->static_normal_N += 4.0 / 3.0 * e_star * std::sqrt(r_star) * h * std::sqrt(h);
    out->k_n += 2.0 * e_star * std::sqrt(r_star * h);
  }
};
class NoNormal : public NormalModel {
 public:
  void Evaluate(const ContactInput&, ContactResponse*) const override {}
};

// --- tangential models ---
// seed 001 Eq. (2) / seed 003 Eq. (2): F_t = -eta pi a^2 R^2/(2 beta Delta_b) u_t.
class ViscousTangential : public TangentialModel {
 public:
  void Evaluate(const ContactInput& in, ContactResponse* out) const override {
    const SinterParams p = SinteringParams(in);
    const double R = in.equivalent_radius_m, a = in.neck_radius_m;
    out->c_t = in.delta_b > 0.0 ? p.eta * kPi * a * a * R * R / (2.0 * p.beta * in.delta_b) : 0.0;
  }
};
class NoTangential : public TangentialModel {
 public:
  void Evaluate(const ContactInput&, ContactResponse*) const override {}
};

// --- cut-off models ---
class DihedralCutoff : public CutoffModel {  // seed 000: equilibrium neck from the dihedral angle
 public:
  double EquilibriumNeckRadius(const ContactInput& in) const override {
    const SinterParams p = SinteringParams(in);
    const bool i_s = in.material_i && in.material_i->sintering;
    const bool j_s = in.material_j && in.material_j->sintering;
    double ri = in.radius_i_m, rj = in.radius_j_m;
    if (!j_s && i_s) rj = std::numeric_limits<double>::infinity();  // on a plane (seed 000)
    if (!i_s && j_s) { ri = in.radius_j_m; rj = std::numeric_limits<double>::infinity(); }
    return DihedralEquilibriumNeckRadius(ri, rj, p.psi_rad);
  }
};
class NoCutoff : public CutoffModel {
 public:
  double EquilibriumNeckRadius(const ContactInput&) const override {
    return std::numeric_limits<double>::infinity();
  }
};

// The registry: one table per role, keyed by name (LAMMPS gran_sub_mod_register.cpp).
template <typename T>
using Table = std::map<std::string, std::function<std::shared_ptr<const T>()>>;
const Table<RadiusModel>& RadiusTable() {
  static const Table<RadiusModel> t{
      {"pair", [] { return std::make_shared<PairRadius>(); }},
      {"on_plane", [] { return std::make_shared<OnPlaneRadius>(); }},
      {"star", [] { return std::make_shared<StarRadius>(); }}};
  return t;
}
const Table<NormalModel>& NormalTable() {
  static const Table<NormalModel> t{
      {"parhami_mcmeeking", [] { return std::make_shared<ParhamiMcMeeking>(); }},
      // seed 002: alpha/beta = 9/8 (alpha = 9/2 with beta = 4) grain-boundary diffusion
      {"seed002_grain_boundary", [] { return std::make_shared<ParhamiMcMeeking>(4.5); }},
      // seed 002: alpha = 5/2 surface-diffusion-dominated sintering
      {"seed002_surface", [] { return std::make_shared<ParhamiMcMeeking>(2.5); }},
      {"hertz", [] { return std::make_shared<Hertz>(); }},
      {"none", [] { return std::make_shared<NoNormal>(); }}};
  return t;
}
const Table<TangentialModel>& TangentialTable() {
  static const Table<TangentialModel> t{
      {"viscous", [] { return std::make_shared<ViscousTangential>(); }},
      {"none", [] { return std::make_shared<NoTangential>(); }}};
  return t;
}
const Table<CutoffModel>& CutoffTable() {
  static const Table<CutoffModel> t{
      {"dihedral", [] { return std::make_shared<DihedralCutoff>(); }},
      {"none", [] { return std::make_shared<NoCutoff>(); }}};
  return t;
}
const std::map<std::string, std::string>& Presets() {
  static const std::map<std::string, std::string> p{
      {"sintering", "radius=pair,normal=parhami_mcmeeking,tangential=viscous,cutoff=dihedral"},
      {"sintering_on_plane",
       "radius=on_plane,normal=parhami_mcmeeking,tangential=viscous,cutoff=dihedral"},
      {"seed002_grain_boundary",
       "radius=pair,normal=seed002_grain_boundary,tangential=viscous,cutoff=dihedral"},
      {"seed002_surface", "radius=pair,normal=seed002_surface,tangential=viscous,cutoff=dihedral"},
      {"hertz", "radius=star,normal=hertz,tangential=none,cutoff=none"}};
  return p;
}

template <typename T>
std::vector<std::string> NamesOf(const Table<T>& t) {
  std::vector<std::string> v;
  for (const auto& kv : t) v.push_back(kv.first);
  return v;
}
template <typename T>
std::shared_ptr<const T> Lookup(const Table<T>& t, const std::string& role, const std::string& name) {
  auto it = t.find(name);
  if (it == t.end())
    throw OptionError("contact law " + role + " sub-model '" + name + "' is unknown (did you mean '" +
                      NearestKey(name, NamesOf(t)) + "'?)");
  return it->second();
}

}  // namespace

ContactLaw ContactLaw::Make(const std::string& spec0) {
  std::string spec = spec0;
  if (spec.find('=') == std::string::npos) {
    auto it = Presets().find(spec);
    if (it == Presets().end())
      throw OptionError("contact law '" + spec + "' is unknown (did you mean '" +
                        NearestKey(spec, PresetNames()) + "'?)");
    spec = it->second;
  }
  ContactLaw law;
  law.spec_ = spec0;
  std::string radius = "pair", normal = "parhami_mcmeeking", tangential = "viscous", cutoff = "none";
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto eq = item.find('=');
    if (eq == std::string::npos)
      throw OptionError("contact law item '" + item + "'. Violated constraint: role=name");
    const std::string role = item.substr(0, eq), name = item.substr(eq + 1);
    if (role == "radius") radius = name;
    else if (role == "normal") normal = name;
    else if (role == "tangential") tangential = name;
    else if (role == "cutoff") cutoff = name;
    else
      throw OptionError("contact law role '" + role + "' is unknown (did you mean '" +
                        NearestKey(role, {"radius", "normal", "tangential", "cutoff"}) + "'?)");
  }
  law.radius_ = Lookup(RadiusTable(), "radius", radius);
  law.normal_ = Lookup(NormalTable(), "normal", normal);
  law.tangential_ = Lookup(TangentialTable(), "tangential", tangential);
  law.cutoff_ = Lookup(CutoffTable(), "cutoff", cutoff);
  law.viscous_ = normal != "hertz" && normal != "none";
  return law;
}

std::vector<std::string> ContactLaw::PresetNames() {
  std::vector<std::string> v;
  for (const auto& kv : Presets()) v.push_back(kv.first);
  return v;
}

std::vector<std::string> ContactLaw::SubModelNames(const std::string& role) {
  if (role == "radius") return NamesOf(RadiusTable());
  if (role == "normal") return NamesOf(NormalTable());
  if (role == "tangential") return NamesOf(TangentialTable());
  if (role == "cutoff") return NamesOf(CutoffTable());
  return {};
}

double ContactLaw::EquivalentRadius(double r_i, double r_j, bool i_s, bool j_s) const {
  return radius_->EquivalentRadius(r_i, r_j, i_s, j_s);
}

void ContactLaw::Evaluate(const ContactInput& in, ContactResponse* out) const {
  *out = ContactResponse{};
  out->equilibrium_neck_m = cutoff_->EquilibriumNeckRadius(in);
  out->equilibrium = in.neck_radius_m >= out->equilibrium_neck_m;
  normal_->Evaluate(in, out);
  tangential_->Evaluate(in, out);
}

}  // namespace tomosinter::dem
