#include "dem/integrators.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "core/units.h"
#include "dem/periodic_box.h"

namespace tomosinter::dem {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
// A closing pair may pass its touch within a step by this fraction of the smaller radius: the step's
// tolerance (a contact may approach by tol d per step, Network::MaxRelativeRate), at least 1e-3. It
// forms with the overlap reached and the Coble neck a^2 = 2 R h of it (Network::UpdateContacts), the
// state a touch during the step grows into; a smaller overshoot cuts the step at every formation
// and makes the step climb back by doublings (the copper scene: 2/3 of the steps).
double GapOvershootFrac(double tolerance) { return std::max(1e-3, tolerance); }

Eigen::VectorXd PackVelocities(const DemState& s) {
  Eigen::VectorXd u(6 * s.size());
  for (std::int64_t p = 0; p < s.size(); ++p) {
    u.segment<3>(6 * p) = s.velocity_m_per_s[p];
    u.segment<3>(6 * p + 3) = s.angular_velocity[p];
  }
  return u;
}

std::vector<char> FixedMask(const DemState& s) {
  std::vector<char> f(s.size(), 0);
  for (std::int64_t p = 0; p < s.size(); ++p) f[p] = (s.flags[p] & kParticleFixed) ? 1 : 0;
  return f;
}

// Moves particles by u * dt: centres, and orientations/orientation vectors by the exact rotation of
// a constant angular velocity (dq/dt = 0.5 (0, w) q; seed 003 d(phi)/dt = w x phi).
void Advance(DemState* s, const Eigen::VectorXd& u, double dt) {
#pragma omp parallel for schedule(static) if (s->size() > kParallelMin)
  for (std::int64_t p = 0; p < s->size(); ++p) {
    const Vec3 v = u.segment<3>(6 * p), w = u.segment<3>(6 * p + 3);
    s->velocity_m_per_s[p] = v;
    s->angular_velocity[p] = w;
    if (s->flags[p] & kParticleFixed) continue;
    s->position_m[p] += v * dt;
    const double angle = w.norm() * dt;
    if (angle > 0.0) {
      const Quat dq(Eigen::AngleAxisd(angle, w.normalized()));
      s->world_from_particle[p] = (dq * s->world_from_particle[p]).normalized();
      s->orientation_vector[p] = dq * s->orientation_vector[p];
    }
  }
}

// Delta_b of every material at temperature T, divided by `divisor` (the reference Delta_b for
// reduced time, 1 for physical time); the reference material's ratio is exactly 1.
std::vector<double> MaterialDeltas(const std::vector<Material>& mats, double T, std::int32_t ref,
                                   bool reduced) {
  std::vector<double> d(mats.size(), 0.0);
  const double d_ref = mats[ref].DeltaB(T);
  for (std::size_t m = 0; m < mats.size(); ++m) {
    if (!mats[m].sintering) continue;
    if (!reduced) d[m] = mats[m].DeltaB(T);
    else d[m] = static_cast<std::int32_t>(m) == ref ? 1.0 : mats[m].DeltaB(T) / d_ref;
  }
  return d;
}

class ImplicitIntegrator : public Integrator {
 public:
  explicit ImplicitIntegrator(const IntegratorContext& c) : c_(c) {}
  std::string name() const override { return "implicit"; }
  double VelocityToPhysical(const DemState& s) const override { return c_.time_map->DeltaB(s.time_s); }

  StepStats Step(DemState* s, double t_target) override {
    StepStats st;
    const SimulationOptions& o = *c_.options;
    const double theta_target = c_.time_map->Theta(t_target);
    if (s->size() == 0 || theta_target <= s->reduced_time) {
      s->time_s = std::max(s->time_s, t_target);
      s->reduced_time = std::max(s->reduced_time, theta_target);
      ++s->step;
      return st;
    }
    std::vector<double> mass, inertia;
    ParticleMasses(*s, *c_.materials, &mass, &inertia);
    const auto deltas = MaterialDeltas(*c_.materials, c_.time_map->Temperature(s->time_s),
                                       c_.reference_material, true);
    const std::vector<char> fixed = FixedMask(*s);
    const Eigen::VectorXd u_old = PackVelocities(*s);
    Eigen::VectorXd u, rhs;
    std::vector<double> reg_m, reg_i;
    double d_theta = 0.0;
    if (!s->periodic() && o.implicit_necks == "travel") {
      d_theta = TravelAveragedStep(s, deltas, mass, inertia, fixed, u_old, theta_target - s->reduced_time, &u, &st);
    } else {
      // Lagged coefficients (implicit_necks = lagged, and always in a periodic cell): those of the
      // step's start (backward Euler, geometry and necks lagged) and the lagged-coefficient step
      // control. The travel average in a cell needs the Newton correction in the cell-strain rows
      // too, which SolvePeriodicBox does not take.
      double d_lin = s->next_step;
      const Vec3 box_rate_old = s->box_rate;
      for (int attempt = 0; attempt < 4; ++attempt) {
        const bool elastic = Assemble(s, deltas, mass, inertia, u_old, d_lin, &reg_m, &reg_i, &rhs);
        u = u_old;
        if (s->periodic()) {  // the cell's strain rate is an extra unknown (dem/periodic_box.h)
          st.cg_iterations += SolvePeriodicBox(*c_.network, s, reg_m, reg_i, fixed, rhs, box_rate_old,
                                               o.cg_tolerance, o.cg_max_iterations, &u, &st.cg_residual);
          ++st.solves;
        } else {
          SolveFree(reg_m, reg_i, fixed, rhs, &u, &st);
        }
        StepLimitInfo why;
        const double rate = c_.network->MaxRelativeRate(*s, u, o.implicit_tolerance, false, &why);
        double d_acc = rate > 0.0 ? o.implicit_tolerance / rate : kInf;
        const double d_gap = c_.network->GapClosingLimit(*s, u, GapOvershootFrac(o.implicit_tolerance));
        if (d_gap < d_acc) { d_acc = d_gap; why = {StepLimit::kGapClosing, -1}; }
        if (s->next_step > 0.0 && 2.0 * s->next_step < d_acc) { d_acc = 2.0 * s->next_step; why = {StepLimit::kGrowth, -1}; }
        d_theta = std::min(d_acc, theta_target - s->reduced_time);
        st.limit = d_theta < d_acc ? StepLimitInfo{StepLimit::kTarget, -1} : why;
        s->next_step = std::isfinite(d_acc) ? d_acc : 0.0;
        // Elastic contacts are linearised with the step: re-solve when it changed noticeably.
        if (!elastic || std::abs(d_theta - d_lin) <= 0.2 * d_theta) break;
        d_lin = d_theta;
      }
    }
    Advance(s, u, d_theta);
    AdvanceBox(s, d_theta);  // periodic cell: L (1 + e dtheta), centres wrapped
    if (s->reduced_time + d_theta >= theta_target) {
      s->reduced_time = theta_target;
      s->time_s = t_target;
    } else {
      s->reduced_time += d_theta;
      s->time_s = std::min(c_.time_map->Time(s->reduced_time), t_target);
    }
    ++s->step;
    c_.network->UpdateContacts(s, &st.formed, &st.broken);
    return st;
  }

 private:
  // Evaluates the network (elastic laws linearised with `d_lin`) and the pseudo-inertia R = lambda M,
  // lambda = eps tr(diag K)/tr(M), which depends on geometry only, so the trajectory in theta stays
  // independent of Delta_b (time-scaling property); *rhs = b + R u_old. Returns whether any contact
  // is elastic.
  bool Assemble(DemState* s, const std::vector<double>& deltas, const std::vector<double>& mass,
                const std::vector<double>& inertia, const Eigen::VectorXd& u_old, double d_lin,
                std::vector<double>* reg_m, std::vector<double>* reg_i, Eigen::VectorXd* rhs) {
    c_.network->Evaluate(s, deltas, d_lin, {});
    bool elastic = false;
    for (const ContactTerm& t : c_.network->terms()) elastic = elastic || t.k_n > 0.0;
    std::vector<Mat6> blocks;
    c_.network->DiagonalBlocks(&blocks);
    double tr_k = 0.0, tr_m = 0.0;
    for (std::int64_t p = 0; p < s->size(); ++p) {
      tr_k += blocks[p].trace();
      tr_m += 3.0 * (mass[p] + inertia[p]);
    }
    const double lambda = tr_k > 0.0 ? c_.options->implicit_regulariser * tr_k / tr_m : 1.0;
    reg_m->resize(s->size());
    reg_i->resize(s->size());
    for (std::int64_t p = 0; p < s->size(); ++p) { (*reg_m)[p] = lambda * mass[p]; (*reg_i)[p] = lambda * inertia[p]; }
    c_.network->StaticForce(rhs);
    for (std::int64_t p = 0; p < s->size(); ++p) {
      rhs->segment<3>(6 * p) += (*reg_m)[p] * u_old.segment<3>(6 * p);
      rhs->segment<3>(6 * p + 3) += (*reg_i)[p] * u_old.segment<3>(6 * p + 3);
    }
    return elastic;
  }

  // (R + K) u = rhs with the network's current coefficients, warm-started from *u.
  // `loosest`: a CG tolerance the caller accepts above cg_tolerance (the Newton iterates' forcing term).
  void SolveFree(const std::vector<double>& reg_m, const std::vector<double>& reg_i, const std::vector<char>& fixed,
                 const Eigen::VectorXd& rhs, Eigen::VectorXd* u, StepStats* st, double loosest = 0.0) {
    const SimulationOptions& o = *c_.options;
    Eigen::MatrixXd x = *u;
    st->cg_iterations += SolveViscousNetwork(*c_.network, reg_m, reg_i, fixed, rhs, std::max(o.cg_tolerance, loosest),
                                             o.cg_max_iterations, &x, &st->cg_residual, &factor_);
    ++st->solves;
    *u = x.col(0);
  }

  // Largest step the solution u allows: force change and normal turn (Network::MaxRelativeRate; the
  // normal viscous force exempt when `integrated`) and gap closing; *why what sets it.
  double LargestStep(const DemState& s, const Eigen::VectorXd& u, bool integrated, StepLimitInfo* why) const {
    const double tol = c_.options->implicit_tolerance;
    const double rate = c_.network->MaxRelativeRate(s, u, tol, integrated, why);
    const double d_rate = rate > 0.0 ? tol / rate : kInf;
    const double d_gap = c_.network->GapClosingLimit(s, u, GapOvershootFrac(tol));
    if (d_gap < d_rate) *why = {StepLimit::kGapClosing, -1};
    return std::min(d_rate, d_gap);
  }

  // Newton iteration for the step's velocities at step d with the travel-averaged coefficients: with
  // G(u) = K_mean(u) u the step's mean viscous force (Network::TravelAverage), solve
  // (R + K_tan) u_new = rhs + (K_tan - K_mean) u. The normal part of K_tan is the exact derivative,
  // the tangential part is a fixed point (c_t's weak dependence on V_n), so convergence is quadratic
  // for normal-dominated steps. Each iteration is one solve warm-started from the last (stale factor
  // above the direct range). Returns false when not converged in kNewtonMaxIterations.
  bool NewtonSolve(const DemState& s, const std::vector<double>& reg_m, const std::vector<double>& reg_i,
                   const std::vector<char>& fixed, const Eigen::VectorXd& rhs, double d, Eigen::VectorXd* u,
                   StepStats* st) {
    Network& net = *c_.network;
    // Converged at a relative change of 1e-3 tol (the step's own error is ~tol). Anderson mixing of
    // the iterates was tried and lost: on the k = 20 opal it cut the simulated time reached in 60 s
    // by 4x (more rejected trials), on the copper scene by 1.25x.
    const double newton_tol = std::clamp(1e-3 * c_.options->implicit_tolerance, 1e-10, 1e-5);
    Eigen::VectorXd k_mean_u, k_tan_u;
    double f_norm_prev = kInf, size_prev = 1.0;
    for (int it = 0; it < kNewtonMaxIterations; ++it) {
      net.TravelAverage(s, *u, d, false);
      net.Multiply(*u, &k_mean_u);
      net.TravelAverage(s, *u, d, true);
      net.Multiply(*u, &k_tan_u);
      // Inexact Newton (Eisenstat-Walker): an iterate whose linearisation point is still off by a
      // relative change c needs no residual below ~1e-3 c; the last iterates, at c ~ newton_tol, are
      // solved to cg_tolerance's order. Capped at 1e-6 (the warm start's residual is ~c).
      const double forcing = it == 0 ? 1e-6 : std::min(1e-6, 1e-3 * f_norm_prev / size_prev);
      Eigen::VectorXd next = *u;
      SolveFree(reg_m, reg_i, fixed, rhs + k_tan_u - k_mean_u, &next, st, forcing);
      const Eigen::VectorXd f = next - *u;
      const double f_norm = std::sqrt(DeterministicDot(f, f));
      const double size = std::sqrt(DeterministicDot(next, next));
      // Converged; or stalled within 100x of it (the change no longer halves an iteration): the floor
      // of the stale-factor CG's accuracy, at which the old fixed 1e-6 test could fail at any step
      // (the copper and k = 20 opal scenes threw "did not converge ... after 12 halvings").
      const bool stalled = it > 0 && f_norm <= 1e2 * newton_tol * size && f_norm >= 0.5 * f_norm_prev;
      if (f_norm <= newton_tol * size || stalled) {
        *u = next;
        net.TravelAverage(s, *u, d, false);
        return true;
      }
      f_norm_prev = f_norm;
      size_prev = size;
      *u = next;
    }
    return false;
  }

  // Free boundaries: the step with the viscous coefficients integrated over its own travel
  // (Network::TravelAverage), a free pair exact at any step. The trial step is the previous step's
  // proposal (at most twice the last accepted step); a solution that violates the step control
  // (Network::MaxRelativeRate with the normal viscous force exempt, gap closing) is redone at 0.95 of
  // the limit it implies, a Newton failure at half the step. Without a proposal (first step), the
  // backward-Euler solve with the start-of-step coefficients and the lagged control give the trial.
  // Returns the step; *u the step's velocities.
  double TravelAveragedStep(DemState* s, const std::vector<double>& deltas, const std::vector<double>& mass,
                            const std::vector<double>& inertia, const std::vector<char>& fixed,
                            const Eigen::VectorXd& u_old, double remaining, Eigen::VectorXd* u, StepStats* st) {
    std::vector<double> reg_m, reg_i;
    Eigen::VectorXd rhs;
    double proposal = s->next_step;
    StepLimitInfo why = next_limit_;
    // The first step's trial comes from the lagged control, which bounds |da|/a of every young neck:
    // on the k = 20 opal ~1.6e4 below the step the travel-averaged control allows, climbed by 14
    // doublings. So the first step searches upwards: while a trial is accepted with a limit above
    // kSearchFactor times itself, a longer one is tried (below); a rejected longer trial falls back
    // to the last accepted one.
    int searches = (proposal > 0.0) ? kFirstStepSearches : 0;
    double d_ok = 0.0, limit_ok = 0.0;
    Eigen::VectorXd u_ok;
    StepLimitInfo why_ok, why_next_ok;
    if (!(proposal > 0.0)) {
      Assemble(s, deltas, mass, inertia, u_old, 0.0, &reg_m, &reg_i, &rhs);
      *u = u_old;
      SolveFree(reg_m, reg_i, fixed, rhs, u, st);
      proposal = std::min(LargestStep(*s, *u, false, &why), remaining);
    }
    double d_prev = 0.0, limit_prev = 0.0;  // the last rejected trial and the limit it implied
    Eigen::VectorXd u_prev_trial;            // and its solution
    for (int attempt = 0;; ++attempt) {
      const double d = std::min(proposal, remaining);
      Assemble(s, deltas, mass, inertia, u_old, d, &reg_m, &reg_i, &rhs);
      if (attempt == 0) *u = u_old;  // a redone step starts from the last iterate
      const bool converged = NewtonSolve(*s, reg_m, reg_i, fixed, rhs, d, u, st);
      StepLimitInfo why_next;
      const double limit = converged ? LargestStep(*s, *u, true, &why_next) : 0.0;
      if (d_ok > 0.0 && !(converged && d <= limit)) {  // the first step's longer trial failed
        *u = u_ok;
        st->limit = why_ok;
        s->next_step = std::min(limit_ok, 2.0 * d_ok);
        next_limit_ = 2.0 * d_ok < limit_ok ? StepLimitInfo{StepLimit::kGrowth, -1} : why_next_ok;
        return d_ok;
      }
      if (converged && d <= limit && searches < kFirstStepSearches && d < remaining &&
          limit > kSearchFactor * d && attempt + 2 < kMaxStepAttempts) {
        ++searches;
        // The limit grows with the trial (limit ~ trial^b, b ~ 2/3 for a free neck's approach): from
        // the second trial on, aim at half the fixed point limit(d) = d of the power law through the
        // last two trials, at least half the limit.
        proposal = 0.5 * limit;
        if (d_ok > 0.0 && d > d_ok && limit_ok > 0.0) {
          const LimitPowerLaw fit(d_ok, limit_ok, d, limit);
          if (fit.b < 0.9) proposal = std::max(proposal, 0.5 * fit.FixedPoint());
          else proposal = std::max(proposal, 0.5 * limit * (limit / d));
        }
        d_ok = d, limit_ok = limit, u_ok = *u;
        why_ok = why, why_next_ok = why_next;
        why = StepLimitInfo{StepLimit::kGrowth, -1};
        continue;
      }
      if (converged && (d <= limit || attempt + 1 >= kMaxStepAttempts)) {
        st->limit = d < proposal ? StepLimitInfo{StepLimit::kTarget, -1} : why;
        if (d > limit) {  // out of trials: accepted above the limit
          st->limit = {StepLimit::kUnresolved, why_next.contact};
          st->over_limit = d / limit;
        }
        s->next_step = std::min(limit, 2.0 * proposal);
        next_limit_ = 2.0 * proposal < limit ? StepLimitInfo{StepLimit::kGrowth, -1} : why_next;
        return d;
      }
      if (attempt + 1 >= kMaxStepAttempts)
        throw NumericalError("implicit step: the travel-averaged Newton iteration did not converge in " +
                             std::to_string(kNewtonMaxIterations) + " iterations at step " +
                             internal::ToString(d) + " (reduced time) after " + std::to_string(attempt + 1) +
                             " halvings");
      ++st->rejections;
      if (!converged) {
        proposal = 0.5 * d;
        d_prev = 0.0;
        continue;
      }
      // The limit grows with the trial step where young necks limit it (a longer step averages their
      // viscosity over more growth), so 0.95 limit can still be too long: with two rejected trials,
      // the fixed point limit(d) = d of ln limit = c + b ln d, kept within [0.1, 0.95] of the limit.
      // Where the limit shrinks in proportion to the trial (b >= 0.9: no fixed point), shorter steps do
      // not lower the error relative to the step: a young neck whose sliding moves its particle by a
      // fixed distance however short the step (velocity ~ 1/d, a snap). Halving on would end at
      // kMaxStepAttempts with the same relative error; the longer of the two trials is accepted
      // instead, and counted (StepLimit::kUnresolved).
      proposal = 0.95 * limit;
      why = why_next;
      if (d_prev > 0.0 && d_prev != d && limit_prev > 0.0) {
        const LimitPowerLaw fit(d_prev, limit_prev, d, limit);
        if (fit.b < 0.9) {
          proposal = std::clamp(0.95 * fit.FixedPoint(), 0.1 * limit, 0.95 * limit);
        } else if (d < d_prev && u_prev_trial.size() == u->size()) {
          *u = u_prev_trial;
          st->limit = {StepLimit::kUnresolved, why_next.contact};
          st->over_limit = d_prev / limit_prev;
          s->next_step = d_prev;
          next_limit_ = st->limit;
          return d_prev;
        }
      }
      d_prev = d;
      limit_prev = limit;
      u_prev_trial = *u;
    }
  }

  // The step limit as a power law of the trial step through two trials, ln limit = c + b ln d, and
  // its fixed point limit(d) = d (meaningful for b < 1).
  struct LimitPowerLaw {
    LimitPowerLaw(double d0, double limit0, double d1, double limit1)
        : b(std::log(limit1 / limit0) / std::log(d1 / d0)), d(d1), limit(limit1) {}
    double FixedPoint() const { return std::exp((std::log(limit) - b * std::log(d)) / (1.0 - b)); }
    double b, d, limit;
  };

  static constexpr int kNewtonMaxIterations = 30;
  static constexpr int kMaxStepAttempts = 12;
  static constexpr int kFirstStepSearches = 6;  // longer trials of the first step at most
  static constexpr double kSearchFactor = 4.0;  // ... while its limit exceeds this times the trial

  IntegratorContext c_;
  StepLimitInfo next_limit_;   // what set s->next_step
  ViscousFactorCache factor_;  // stale-factor CG preconditioner, kept across steps

 public:
  LinearSolverStats solver_stats() const override { return factor_.stats; }
};

class ExplicitIntegrator : public Integrator {
 public:
  explicit ExplicitIntegrator(const IntegratorContext& c) : c_(c) {}
  std::string name() const override { return "explicit"; }
  double VelocityToPhysical(const DemState&) const override { return 1.0; }

  StepStats Step(DemState* s, double t_target) override {
    StepStats st;
    const SimulationOptions& o = *c_.options;
    if (s->size() == 0 || t_target <= s->time_s) {
      s->time_s = std::max(s->time_s, t_target);
      s->reduced_time = c_.time_map->Theta(s->time_s);
      ++s->step;
      return st;
    }
    std::vector<double> mass, inertia;
    ParticleMasses(*s, *c_.materials, &mass, &inertia);
    const auto deltas = MaterialDeltas(*c_.materials, c_.time_map->Temperature(s->time_s),
                                       c_.reference_material, false);
    std::vector<double> scaled(mass);
    for (double& m : scaled) m *= s->mass_scaling;
    c_.network->Evaluate(s, deltas, 0.0, scaled);
    const Eigen::VectorXd v = PackVelocities(*s);
    Eigen::VectorXd b, kv;
    c_.network->StaticForce(&b);
    c_.network->Multiply(v, &kv);
    std::vector<double> bound;
    c_.network->GershgorinBounds(mass, inertia, &bound);
    std::int64_t worst = -1;
    double g_max = 0.0;
    for (std::int64_t p = 0; p < s->size(); ++p)
      if (bound[p] > g_max) { g_max = bound[p]; worst = p; }

    // Accuracy step: the rate of relative change from the larger of the current velocities and a
    // block-Jacobi quasi-static estimate (a lagging velocity must not enlarge the step).
    Eigen::VectorXd v_qs(v.size());
    {
      std::vector<Mat6> blocks;
      c_.network->DiagonalBlocks(&blocks);
      for (std::int64_t p = 0; p < s->size(); ++p) {
        Mat6 a = blocks[p];
        a.diagonal().array() += 1e-12 * std::max(a.diagonal().maxCoeff(), 1e-300);
        v_qs.segment<6>(6 * p) = a.ldlt().solve(b.segment<6>(6 * p));
      }
    }
    StepLimitInfo why_v, why_qs;
    const double rate_v = c_.network->MaxRelativeRate(*s, v, o.explicit_tolerance, false, &why_v);
    const double rate_qs = c_.network->MaxRelativeRate(*s, v_qs, o.explicit_tolerance, false, &why_qs);
    const double rate = std::max(rate_v, rate_qs);
    st.limit = rate_v >= rate_qs ? why_v : why_qs;
    // Inertial lag: with uniform mass scaling s = dt g_max/(2 safety), the slowest normal relaxation
    // time of a particle is s m_p / C_n,p = dt L/(2 safety), L = g_max / min_p(C_n,p/m_p). Keeping it
    // below explicit_tolerance / rate bounds the lag error like the implicit step bounds its own.
    std::vector<double> damping_rate;
    c_.network->NormalDampingRates(mass, &damping_rate);
    double slowest = kInf;
    for (std::int64_t p = 0; p < s->size(); ++p)
      if (damping_rate[p] > 0.0 && !(s->flags[p] & kParticleFixed)) slowest = std::min(slowest, damping_rate[p]);
    const double spread = std::isfinite(slowest) && g_max > 0.0 ? g_max / slowest : 1.0;
    double dt_auto = rate > 0.0 ? o.explicit_tolerance / rate * std::min(1.0, 2.0 * o.explicit_stability_safety / spread) : kInf;
    const double dt_gap = std::min(c_.network->GapClosingLimit(*s, v, GapOvershootFrac(o.explicit_tolerance)),
                                   c_.network->GapClosingLimit(*s, v_qs, GapOvershootFrac(o.explicit_tolerance)));
    if (dt_gap < dt_auto) { dt_auto = dt_gap; st.limit = {StepLimit::kGapClosing, -1}; }
    if (s->next_step > 0.0 && 1.5 * s->next_step < dt_auto) { dt_auto = 1.5 * s->next_step; st.limit = {StepLimit::kGrowth, -1}; }
    double dt = o.explicit_dt_s > 0.0 ? o.explicit_dt_s : dt_auto;
    if (o.explicit_dt_s > 0.0) st.limit = {StepLimit::kNone, -1};  // the user's fixed step
    if (t_target - s->time_s < dt) { dt = t_target - s->time_s; st.limit = {StepLimit::kTarget, -1}; }

    // Stability: dt * lambda_max(M_s^-1 K) <= dt * g_max / scaling (Gershgorin), stable below 2.
    // Elastic springs: dt sqrt(2 k / m_s) <= 2 safety as well.
    const double w2 = c_.network->MaxSpringRate(mass);
    const double safety2 = 2.0 * o.explicit_stability_safety;
    double scaling = o.explicit_mass_scaling;
    if (scaling == 0.0) {
      scaling = std::max({1.0, dt * g_max / safety2, dt * dt * w2 / (safety2 * safety2)});
    } else if (dt * g_max / scaling > 2.0 || dt * std::sqrt(w2 / scaling) > 2.0) {
      if (o.explicit_on_unstable == "refuse") {
        throw NumericalError(
            "explicit step dt = " + internal::ToString(dt) + " s exceeds the stability bound 2 m_s/C = " +
            internal::ToString(2.0 * scaling / g_max) + " s at particle " + std::to_string(s->id[worst]) +
            " (dt*C/m_s = " + internal::ToString(dt * g_max / scaling) +
            " > 2, mass scaling " + internal::ToString(scaling) +
            "); lower explicit_dt_s, raise explicit_mass_scaling or set explicit_on_unstable = adapt");
      }
      dt = std::min(g_max > 0.0 ? safety2 * scaling / g_max : kInf,
                    w2 > 0.0 ? safety2 * std::sqrt(scaling / w2) : kInf);
      st.limit = {StepLimit::kStability, -1};
    }
    st.stability_number = g_max > 0.0 ? dt * g_max / scaling : 0.0;

    Eigen::VectorXd v_new = v;
    double p_inertia = 0.0;
    for (std::int64_t p = 0; p < s->size(); ++p) {
      if (s->flags[p] & kParticleFixed) { v_new.segment<6>(6 * p).setZero(); continue; }
      const Vec6 f = b.segment<6>(6 * p) - kv.segment<6>(6 * p);
      for (int r = 0; r < 6; ++r) v_new[6 * p + r] += dt * f[r] / (scaling * (r < 3 ? mass[p] : inertia[p]));
      for (int r = 0; r < 6; ++r)
        p_inertia += std::abs(scaling * (r < 3 ? mass[p] : inertia[p]) * (v_new[6 * p + r] - v[6 * p + r]) / dt *
                              v_new[6 * p + r]);
    }
    const double p_diss = c_.network->Dissipation(v_new);
    st.inertia_ratio = p_diss > 0.0 ? p_inertia / p_diss : 0.0;
    // Inertial-lag feedback: the ratio of inertial to viscous power is the relative velocity lag of
    // the mass-scaled dynamics behind the quasi-static solution; keep it near explicit_tolerance.
    // Measured lag spread: the inertial/viscous power ratio is ~ tau_slow * rate with
    // tau_slow = L dt/(2 safety); its moving average replaces the prior L when larger (soft modes).
    Advance(s, v_new, dt);
    s->mass_scaling = scaling;
    s->next_step = std::isfinite(dt_auto) ? dt_auto : 0.0;
    s->time_s = (s->time_s + dt >= t_target) ? t_target : s->time_s + dt;
    s->reduced_time = c_.time_map->Theta(s->time_s);
    ++s->step;
    c_.network->UpdateContacts(s, &st.formed, &st.broken);
    return st;
  }

 private:
  IntegratorContext c_;
};

}  // namespace

void ParticleMasses(const DemState& s, const std::vector<Material>& materials, std::vector<double>* mass,
                    std::vector<double>* inertia) {
  mass->resize(s.size());
  inertia->resize(s.size());
  for (std::int64_t p = 0; p < s.size(); ++p) {
    const double r = s.radius_m[p];
    (*mass)[p] = materials[s.material[p]].density * 4.0 / 3.0 * kPi * r * r * r;
    (*inertia)[p] = 0.4 * (*mass)[p] * r * r;
  }
}

std::unique_ptr<Integrator> MakeIntegrator(const IntegratorContext& c) {
  if (c.options->integrator == "explicit") return std::make_unique<ExplicitIntegrator>(c);
  return std::make_unique<ImplicitIntegrator>(c);
}

}  // namespace tomosinter::dem
