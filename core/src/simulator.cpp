#include "impactsim/core/simulator.hpp"

#include <cmath>
#include <optional>
#include <sstream>
#include <type_traits>

#include "impactsim/core/controller.hpp"
#include "impactsim/core/impulse_floor.hpp"
#include "impactsim/core/root_finding.hpp"
#include "impactsim/core/run_health.hpp"
#include "impactsim/core/validation.hpp"
#include "impactsim/core/number_format.hpp"
#include "impactsim/core/plant.hpp"
#include "impactsim/core/rk4.hpp"

namespace impactsim::core {

// What Simulator reads, whatever size the run is compiled at.
struct Simulator::Impl {
  explicit Impl(const Scenario& s) : sc(s) {}
  virtual ~Impl() = default;
  // The run at its size: plant_size() of the arm on `path`.
  static std::unique_ptr<Impl> make(const Scenario& s, DynamicsPath path);

  virtual bool step(Observer* observer) = 0;
  virtual bool fixed_size() const = 0;

  const Scenario& sc;
  double t = 0.0;
  Result result;
  bool finished = false;
  RunMonitor monitor;

  // The run-health assessment, once, after the run (it allocates: not in
  // the step loop).
  void assess_once() {
    if (assessed || !finished) return;
    assessed = true;
    monitor.assess(result.summary);
    // The floor of the planned path (cached: a sweep over the controller's
    // settings computes it once). Not for a scenario that failed validation.
    const std::optional<Failure>& f = result.summary.failure;
    if (!f || f->kind != Failure::Kind::invalid_scenario) result.summary.impulse_floor = impulse_floor(sc, monitor.plan());
  }
  bool assessed = false;
};

namespace {

// One run at size N (a compile-time joint count, or Eigen::Dynamic): its
// state, workspaces and control output all of that size.
template <int N>
struct Loop final : Simulator::Impl {
  using Vec = typename ArmSizes<N>::Vec;
  using Data = ArmDataT<N>;
  using Output = ControlOutputT<N>;

  Loop(const Scenario& s, DynamicsPath path);
  bool step(Observer* observer) override;
  bool fixed_size() const override { return N != Eigen::Dynamic; }

  const ArmModel& model;
  const int n;
  Data data;
  // `data` is already at (θ, θ̇) (compute_all at the period's end, for the
  // tip): the next period's control need not compute it again.
  bool data_at_state = false;
  Data probe_data;  // the hold prediction's mid-period state
  PlantT<N> plant;
  std::optional<Controller> controller;
  Output out;        // the period's control, held under zoh
  Output stage_out;  // per_stage evaluations
  Vec2 start_point = Vec2::Zero();
  std::int64_t k = 0;          // control period index
  std::int64_t qp_short_period = -1;  // the last period counted in qp_not_converged_periods
  std::int64_t periods = 0;    // K: periods to reach the duration
  Vec theta, theta_dot;
  std::vector<bool> resting;   // per wall: tip left on it by a rebound
  Sample sample;
  // Integrator scratch.
  Vec previous_acc;  // θ̈ at the previous period's start (hold prediction)
  bool predict_hold = false;
  Vec acc0, acc, th_new, thd_new, th_probe, thd_probe;
  // The impact model on the generic workspace (an impact is rare): the
  // same bits on every path.
  ArmData impact_data;
  Vec2 period_target = Vec2::Zero();  // x_d at the period's start (control())
  // The reported κ bound (out.kappa_bound), computed only in the periods
  // that record a sample at their start; in the others from M and N of the
  // workspace the controller ran on, kept here, if a sample is recorded
  // after all (a stopped run's impact, the last period of a run to its
  // duration).
  typename ArmSizes<N>::Mat bound_mass;
  Vec bound_bias;
  bool bound_pending = false;
  const KappaBound& period_kappa_bound() {
    if (bound_pending) {
      out.kappa_bound = reported_kappa_bound<N>(bound_mass, bound_bias, out, controller->torque_limit_sq());
      bound_pending = false;
    }
    return out.kappa_bound;
  }

  // Where the integration of one control period stands: it is split at
  // every impact.
  struct Period {
    double time = 0.0;       // start of the remaining interval
    double remaining = 0.0;  // its length
    Vec2 tip = Vec2::Zero();  // tip at `time`
  };
  enum class ImpactOutcome { ended, period_done, go_on };

  // The phases of a step, in order.
  bool control(Vec2& tracking_error);
  void record_statistics(const Vec2& tracking_error);
  bool integrate_period(Observer* observer);
  // Earliest wall crossed during the interval that ends at (th_new, θ̇_new);
  // -1 if none, else the wall, with the time into the interval in `hit_h`.
  // `tip_end` is the tip at (th_new, θ̇_new).
  int first_crossing(const Period& p, const Vec2& tip_end, double& hit_h);
  // No wall crossed: walls the tip rests on are left or, if it sinks into
  // one, the run ends in sustained contact. False if the run ended.
  bool settle_resting_walls(const Period& p, const Vec2& tip_end);
  ImpactOutcome impact(int wall_index, double hit_h, Period& p, Observer* observer);

  // The jump metrics of an impact: the summary's per-joint peaks and the
  // impact bounds' tally.
  void record_jump(const ImpactEvent& ev);
  void fail(Failure::Kind kind, std::string quantity, int joint, std::string detail);
  // False (and the run failed) if some a_i or b_i (of the same size) is
  // NaN or infinite, naming the first such one; `cause`, if given, is added
  // to the failure's message.
  bool check_finite(const char* quantity_a, const Vec& a, const char* quantity_b, const Vec& b,
                    const char* cause = nullptr) {
    // x·0 is 0 for finite x and NaN otherwise: one branch for both vectors.
    double zero = 0.0;
    for (int i = 0; i < a.size(); ++i) zero += a[i] * 0.0 + b[i] * 0.0;
    return zero == 0.0 || (report_non_finite(quantity_a, a, cause) && report_non_finite(quantity_b, b, cause));
  }
  bool report_non_finite(const char* quantity, const Vec& v, const char* cause);
  // `h` overrides the period's H (the impact sample is not at the period start).
  // `x_desired`: x_d at `time`, where the caller has it.
  void record_sample(double time, const Vec& th, const Vec& thd, const Vec& thdd,
                     std::optional<double> h = std::nullopt, const Vec2* x_desired = nullptr);
  // θ̈ at an integrator stage under the per-stage hold: the controller
  // evaluated at the stage's state.
  void stage_acceleration(const Vec& th, const Vec& thd, double time, Vec& a);
  // This period (k) counted in qp_not_converged_periods, once.
  void count_qp_not_converged();
  // Integrates (θ, θ̇) from `time` over h; the acceleration at the start (a0)
  // is passed in so that root finding reuses it.
  void advance(const Vec& th, const Vec& thd, const Vec& a0, double time, double h,
               Vec& th_out, Vec& thd_out);
  void finish(EndReason reason) {
    finished = true;
    result.summary.end_reason = reason;
    result.summary.end_time = t;
  }
};

}  // namespace

namespace {

// Impacts are located to this bracket width in time, s.
constexpr double kImpactTimeTolerance = 1.0e-12;
// After a rebound the tip sits on the wall; round-off below this (m) is not
// a new penetration.
constexpr double kContactTolerance = 1.0e-12;
// What a non-finite state or command from a finite one says to do.
constexpr const char* kIntegrationBlewUp =
    "the integration diverged within the period: lower controller.kappa (or kappa_mode: bounded), the gains "
    "or simulation.dt";
constexpr const char* kCommandBlewUp =
    "the command overflowed: lower controller.kappa (or kappa_mode: bounded), the gains or simulation.dt";
// How far from its wall a located impact may be, m: the root finder stops
// within 1e-12 s, so a smooth path is within nm of the wall.
constexpr double kOnWallTolerance = 1.0e-6;

// ‖v‖ summed as a JointVec's (Eigen's reductions sum in an order that
// depends on the size type): the same bits on every path.
template <typename V>
double joint_norm(const V& v) {
  if constexpr (std::is_same_v<V, JointVec>) {
    return v.norm();
  } else {
    return JointVec(v).norm();
  }
}

// The workspace is sized before validation; an arm too large for the
// fixed-capacity types gets a stand-in and the run ends invalid before any step.
const ArmModel& sizable(const ArmModel& arm) {
  static const ArmModel stand_in = ArmModel::paper();
  return arm.dof() <= kMaxJoints ? arm : stand_in;
}

// Samples reserved up front; longer runs grow the table (and allocate).
constexpr std::size_t kMaxReservedSamples = 1u << 20;
constexpr std::size_t kMaxReservedImpacts = 1024;

}  // namespace

template <int N>
Loop<N>::Loop(const Scenario& s, DynamicsPath path)
    : Impl(s),
      model(s.arm),
      n(s.arm.dof()),
      data(sizable(s.arm)),
      probe_data(sizable(s.arm)),
      plant(sizable(s.arm)),
      impact_data(sizable(s.arm)) {
  Summary& sum = result.summary;
  sum.redundant = model.redundant();
  if (!sum.redundant)
    sum.note = "the arm is not redundant (" + std::to_string(n) +
               " joints for a 2-D task): the null-space terms are zero";
  const std::vector<ValidationIssue> issues = validate(s);
  if (!issues.empty()) {
    std::string msg = "invalid scenario:";
    for (const auto& i : issues) msg += " " + i.path + ": " + i.message + ";";
    msg.pop_back();
    Failure f;
    f.kind = Failure::Kind::invalid_scenario;
    f.quantity = issues.front().path;
    f.message = msg;
    sum.failure = f;
    finished = true;
    sum.end_reason = EndReason::failed;
    return;
  }
  controller.emplace(scenario_controller(s, path));
  theta = s.theta0;
  theta_dot = s.theta_dot0.size() == n ? s.theta_dot0 : JointVec::Zero(n);
  previous_acc = Vec::Zero(n);
  predict_hold = controller->config().hold_prediction && s.simulation.control_hold == ControlHold::zoh;
  start_point = tip_position(model, theta);
  periods = static_cast<std::int64_t>(std::ceil(s.simulation.duration / s.simulation.dt - 1e-9));
  if (periods < 0) periods = 0;
  resting.assign(s.walls.size(), false);
  result.samples.reset(n, std::min(kMaxReservedSamples,
                                   static_cast<std::size_t>(periods / s.simulation.sample_every) + 3));
  // Stopping at the first impact, a run records one; rebounding, up to
  // max_impacts (an event is ~1.4 KB: room for 1000 of them is 1.4 MB that
  // every job would otherwise ask for and a server's heap hand out fresh).
  result.impacts.reserve(s.simulation.on_impact == OnImpact::stop
                             ? std::size_t{1}
                             : std::min<std::size_t>(kMaxReservedImpacts,
                                                     static_cast<std::size_t>(s.simulation.max_impacts)));
  sum.peak_abs_tau = JointVec::Zero(n);
  sum.peak_abs_tau_after_impact = JointVec::Zero(n);
  sum.warnings = s.input_warnings;
  PlannedPath plan = plan_path(s);  // the run monitor keeps it (and the floor reads it)
  for (Warning& w : predicted_warnings(s, plan)) sum.warnings.push_back(std::move(w));
  monitor = RunMonitor(s, controller->config().torque_limit, std::move(plan));
  sum.torque_limit_norm = controller->config().torque_limit.norm();
  for (Vec* v : {&acc0, &acc, &th_new, &thd_new, &th_probe, &thd_probe})
    v->setZero(n);
}

template <int N>
void Loop<N>::fail(Failure::Kind kind, std::string quantity, int joint, std::string detail) {
  Failure f;
  f.kind = kind;
  f.quantity = std::move(quantity);
  f.joint = joint;
  f.step = k;
  f.time = t;
  std::ostringstream msg;
  msg << detail << " at step " << k << " (t = " << fmt(t) << " s)";
  if (joint >= 0) msg << ", joint " << joint + 1;
  f.message = msg.str();
  result.summary.failure = std::move(f);
  finish(EndReason::failed);
}

template <int N>
bool Loop<N>::report_non_finite(const char* quantity, const Vec& v, const char* cause) {
  for (int i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      fail(Failure::Kind::non_finite, quantity, i,
           std::string("non-finite ") + quantity + "[" + std::to_string(i) + "] = " + fmt(v[i]));
      if (cause) result.summary.failure->message += std::string(": ") + cause;
      return false;
    }
  }
  return true;
}

template <int N>
void Loop<N>::stage_acceleration(const Vec& th, const Vec& thd, double time, Vec& a) {
  plant.compute_all(th, thd, data);
  controller->set_report_kappa_bound(false);  // stage_out's is never read
  controller->compute_sized<N>(data, thd, data.joints.col(n), sc.trajectory.at(time, start_point), stage_out);
  if (stage_out.qp_not_converged) count_qp_not_converged();  // a per_stage torque is applied too
  plant.forward_dynamics(data, stage_out.tau, a);
}

template <int N>
void Loop<N>::count_qp_not_converged() {
  if (qp_short_period == k) return;  // once a period, however many of its solves
  qp_short_period = k;
  ++result.summary.qp_not_converged_periods;
}

template <int N>
void Loop<N>::advance(const Vec& th, const Vec& thd, const Vec& a0, double time, double h, Vec& th_out,
                      Vec& thd_out) {
  if (sc.simulation.integrator == Integrator::semi_implicit_euler) {
    thd_out = thd + h * a0;
    th_out = th + h * thd_out;
    return;
  }
  // Classical RK4 on (θ, θ̇): under a zero-order hold, all of it in the
  // plant, its stages' sines and cosines rotated from the workspace's (at
  // θ, or at the period's end while a crossing is located); per stage,
  // with the controller in every stage.
  if (sc.simulation.control_hold == ControlHold::zoh) {
    plant.rk4(th, thd, a0, out.tau, h, data, th_out, thd_out);
    return;
  }
  rk4_step(
      th, thd, a0, h,
      [&](const Vec& th_s, const Vec& thd_s, double s, Vec& a) {
        stage_acceleration(th_s, thd_s, time + s * h, a);
      },
      th_out, thd_out);
}

template <int N>
void Loop<N>::record_sample(double time, const Vec& th, const Vec& thd, const Vec& thdd, std::optional<double> h,
                            const Vec2* x_desired) {
  sample.t = time;
  sample.theta = th;
  sample.theta_dot = thd;
  sample.theta_ddot = thdd;
  sample.tau = out.tau;
  sample.x = data.joints.col(n);
  // As the generic path multiplies (Eigen sums a product in an order of
  // its size types): the same bits on every path.
  sample.xdot = TaskJointMat(data.jacobian) * JointVec(thd);
  sample.x_desired = x_desired ? *x_desired : sc.trajectory.at(time, start_point).x;
  sample.h = h.value_or(out.h);
  sample.kappa = out.kappa;
  sample.kappa_max = period_kappa_bound().max();
  sample.terms = out.added;
  sample.tau_norm = out.tau_norm;
  result.samples.append(sample);
}

template <int N>
bool Loop<N>::step(Observer* observer) {
  if (finished) return false;
  if (observer && observer->stop_requested()) {
    finish(EndReason::cancelled);
    return false;
  }
  Vec2 tracking_error;
  if (!control(tracking_error)) return false;

  // θ̈ at the period start: the sample's and the integrator's first stage.
  plant.forward_dynamics(data, out.tau, acc0);
  previous_acc = acc0;
  const bool last = k >= periods;
  if (k % sc.simulation.sample_every == 0 || last) {
    record_sample(t, theta, theta_dot, acc0, std::nullopt, &period_target);
    if (observer) observer->on_sample(sample);
  }
  if (last) {
    finish(EndReason::duration);
    return false;
  }
  record_statistics(tracking_error);
  const double period_end = static_cast<double>(k + 1) * sc.simulation.dt;
  if (!integrate_period(observer)) return false;
  ++k;
  t = period_end;
  return true;
}

// The period's control at its start (or, with hold prediction, at mid-period),
// checked: σmin(J), finite command and torque, finite H.
template <int N>
bool Loop<N>::control(Vec2& tracking_error) {
  const SimulationConfig& cfg = sc.simulation;
  if (!check_finite("theta", theta, "theta_dot", theta_dot)) return false;
  if (!data_at_state) plant.compute_all(theta, theta_dot, data);
  data_at_state = false;
  if (!data.mass_factor.ok()) {
    fail(Failure::Kind::non_finite, "mass_matrix", -1, "mass matrix not positive definite");
    return false;
  }
  const TaskTarget target = sc.trajectory.at(t, start_point);
  period_target = target.x;
  // Measured at the period start, whatever state the controller works on.
  tracking_error = target.x - data.joints.col(n);
  // The reported κ bound where this period's start records a sample (and
  // at k = 0, the summary's kappa_max_initial); else later, if needed.
  const bool report_bound = k % cfg.sample_every == 0;
  controller->set_report_kappa_bound(report_bound);
  if (predict_hold) {
    // Two passes: predict with the previous period's acceleration, then
    // again with the acceleration the first pass's torque gives here. The
    // predicted state has its own workspace, its sines and cosines rotated
    // from the actual one's: `data` stays at the actual state.
    const double half = 0.5 * cfg.dt;
    const TaskTarget mid = sc.trajectory.at(t + half, start_point);
    acc = previous_acc;
    for (int pass = 0; pass < 2; ++pass) {
      th_probe = theta + half * theta_dot + (0.5 * half * half) * acc;
      thd_probe = theta_dot + half * acc;
      plant.compute_all_near(th_probe, thd_probe, data, probe_data);
      controller->set_report_kappa_bound(pass == 1 && report_bound);  // the first pass's is never read
      controller->compute_sized<N>(probe_data, thd_probe, probe_data.joints.col(n), mid, out);
      if (pass == 0) plant.forward_dynamics(data, out.tau, acc);
    }
  } else {
    controller->compute_sized<N>(data, theta_dot, data.joints.col(n), target, out);
  }
  bound_pending = !report_bound;
  if (bound_pending) {
    const Data& worked_on = predict_hold ? probe_data : data;
    bound_mass = worked_on.mass;
    bound_bias = worked_on.bias;
  }
  // σmin = 0 is singular whatever the threshold (0 included): its command
  // is no number, and would otherwise be reported as an overflow.
  if (out.sigma_min < cfg.singular_threshold || !(out.sigma_min > 0.0)) {
    fail(Failure::Kind::singular, "sigma_min(J)", -1,
         "singular pose: sigma_min(J) = " + fmt(out.sigma_min) +
             (out.sigma_min < cfg.singular_threshold
                  ? " is below simulation.singular_threshold = " + fmt(cfg.singular_threshold)
                  : std::string(": the task cannot be resolved there")));
    return false;
  }
  // From a finite state: the command overflowed.
  if (!check_finite("thdd_command", out.thdd_command, "tau", out.tau, kCommandBlewUp)) return false;
  if (!std::isfinite(out.h)) {
    fail(Failure::Kind::non_finite, "h", -1, "non-finite H = " + fmt(out.h));
    return false;
  }
  if (k == 0) result.summary.kappa_max_initial = out.kappa_bound.max();
  return true;
}

// Statistics of the torque applied over this period: before the first
// impact, and after it, each its own window.
template <int N>
void Loop<N>::record_statistics(const Vec2& tracking_error) {
  Summary& sum = result.summary;
  ++sum.steps;
  const bool after_impact = sum.impact_count > 0;
  if (!after_impact) {
    sum.peak_abs_tau = sum.peak_abs_tau.cwiseMax(out.tau.cwiseAbs());
    sum.peak_tau_norm = std::max(sum.peak_tau_norm, out.tau_norm);
    sum.max_tracking_error = std::max(sum.max_tracking_error, tracking_error.norm());
    sum.max_null_speed = std::max(sum.max_null_speed, joint_norm(out.thetadot_null));
    if (out.exceeds_norm_limit) ++sum.norm_limit_exceedances;
    if (out.joints_over_limit > 0) ++sum.joint_limit_exceedances;
  } else {
    sum.peak_abs_tau_after_impact = sum.peak_abs_tau_after_impact.cwiseMax(out.tau.cwiseAbs());
    if (out.joints_over_limit > 0) ++sum.joint_limit_exceedances_after_impact;
  }
  if (out.task_over_limit) ++sum.task_over_limit_periods;
  if (out.qp_not_converged) count_qp_not_converged();
  monitor.observe(data, theta, out, t, after_impact);
  ++sum.branches.periods[out.added];
}

// Integrates the period, splitting it at every impact. False if the run ended.
template <int N>
bool Loop<N>::integrate_period(Observer* observer) {
  Period p;
  p.time = t;
  p.remaining = sc.simulation.dt;
  p.tip = data.joints.col(n);
  bool at_period_start = true;
  while (true) {
    if (!at_period_start) plant.forward_dynamics(data, out.tau, acc0);
    if (sc.simulation.control_hold == ControlHold::per_stage && !at_period_start)
      stage_acceleration(theta, theta_dot, p.time, acc0);
    at_period_start = false;
    advance(theta, theta_dot, acc0, p.time, p.remaining, th_new, thd_new);
    // From a finite state and control: the integration itself blew up.
    if (!check_finite("theta", th_new, "theta_dot", thd_new, kIntegrationBlewUp)) return false;
    double hit_h = p.remaining;
    // Under a zero-order hold, the tip at the period's end from the
    // workspace there, which the next period's control then reuses (the
    // same bits as tip_position: the same sums in the same order). Under
    // the per-stage hold the integrator's stages, and the root finder's,
    // use `data` themselves: the tip alone.
    const bool zoh = sc.simulation.control_hold == ControlHold::zoh;
    Vec2 tip_end;
    if (zoh) {
      plant.compute_all(th_new, thd_new, data);
      tip_end = data.joints.col(n);
    } else {
      tip_end = plant.tip(th_new);
    }
    const int hit = first_crossing(p, tip_end, hit_h);
    if (hit < 0) {
      if (!settle_resting_walls(p, tip_end)) return false;
      theta = th_new;
      theta_dot = thd_new;
      data_at_state = zoh;
      return true;
    }
    switch (impact(hit, hit_h, p, observer)) {
      case ImpactOutcome::ended: return false;
      case ImpactOutcome::period_done: return true;
      case ImpactOutcome::go_on: break;
    }
  }
}

template <int N>
int Loop<N>::first_crossing(const Period& p, const Vec2& tip_end, double& hit_h) {
  // A wall the tip was left on by a rebound is "resting": it must get out
  // before it can hit again, and is judged only if no other wall cuts this
  // interval short.
  int hit = -1;
  for (std::size_t w = 0; w < sc.walls.size(); ++w) {
    const Wall& wall = sc.walls[w];
    const double d_end = wall.signed_distance(tip_end);
    if (resting[w] || d_end >= 0.0) continue;
    auto distance_at = [&](double h) {
      advance(theta, theta_dot, acc0, p.time, h, th_probe, thd_probe);
      return wall.signed_distance(plant.tip(th_probe));
    };
    const double h = locate_crossing(distance_at, 0.0, wall.signed_distance(p.tip), p.remaining,
                                     d_end, kImpactTimeTolerance);
    if (hit < 0 || h < hit_h) {
      hit = static_cast<int>(w);
      hit_h = h;
    }
  }
  return hit;
}

template <int N>
bool Loop<N>::settle_resting_walls(const Period& p, const Vec2& tip_end) {
  for (std::size_t w = 0; w < sc.walls.size(); ++w) {
    if (!resting[w]) continue;
    const double d_end = sc.walls[w].signed_distance(tip_end);
    if (d_end > 0.0) {
      resting[w] = false;
    } else if (d_end < -kContactTolerance) {
      t = p.time;
      finish(EndReason::sustained_contact);
      return false;
    }
  }
  return true;
}

// The impact state, eq. 27 and eq. 20; then stop, sustained contact, or
// rebound and go on with the rest of the period.
template <int N>
typename Loop<N>::ImpactOutcome Loop<N>::impact(int wall_index, double hit_h, Period& p,
                                                       Observer* observer) {
  const SimulationConfig& cfg = sc.simulation;
  Summary& sum = result.summary;
  advance(theta, theta_dot, acc0, p.time, hit_h, th_new, thd_new);
  theta = th_new;
  theta_dot = thd_new;
  p.time += hit_h;
  p.remaining -= hit_h;
  t = p.time;
  const Wall& wall = sc.walls[static_cast<std::size_t>(wall_index)];
  plant.compute_all(theta, theta_dot, data);
  impact_data.assign(data);
  ImpactModel im;
  impact_model(model, impact_data, wall.normal, im);
  ImpactEvent ev;
  ev.wall = wall_index;
  ev.step = k;
  ev.time = p.time;
  ev.theta = theta;
  ev.theta_dot = theta_dot;
  ev.x = data.joints.col(n);
  ev.xdot = impact_data.jacobian * ev.theta_dot;
  p.tip = ev.x;
  // A located crossing must be on the wall with the tip moving into it.
  // When the step has diverged (huge gains or kappa), the integrated path
  // is no longer smooth and the "crossing" is neither: say so instead of
  // reporting an impulse of, say, -1e37 N*s.
  {
    const double gap = wall.signed_distance(ev.x);
    const double approach = -ev.xdot.dot(wall.normal);
    if (!(std::abs(gap) <= kOnWallTolerance) || !(approach > 0.0)) {
      fail(Failure::Kind::diverged, "impact", -1,
           "the integration diverged: wall " + std::to_string(wall_index) + " was crossed during the period, "
           "but at the located instant the tip is " + fmt(gap) + " m from it, moving at " + fmt(approach) +
           " m/s into it (|theta_dot| = " + fmt(ev.theta_dot.norm()) +
           " rad/s); lower controller.kappa (or kappa_mode: bounded), the gains or simulation.dt");
      return ImpactOutcome::ended;
    }
  }
  ev.h = im.h;
  ev.impulse = impulse_magnitude(im.h, ev.xdot, wall);
  ev.effective_mass = 1.0 / im.h;
  ev.delta_theta_dot = velocity_jump(im, ev.impulse);
  ev.theta_dot_after = theta_dot + ev.delta_theta_dot;
  ev.joint_impulse = impact_data.jacobian.transpose() * wall.normal * ev.impulse;
  record_jump(ev);
  ++sum.impact_count;
  if (!sum.first_impact) sum.first_impact = ev;
  result.impacts.push_back(ev);
  if (observer) observer->on_impact(ev);

  if (cfg.on_impact == OnImpact::stop) {
    plant.forward_dynamics(data, out.tau, acc);
    record_sample(p.time, theta, theta_dot, acc, ev.h);
    if (observer) observer->on_sample(sample);
    finish(EndReason::impact);
    return ImpactOutcome::ended;
  }
  const double approach_speed = -ev.xdot.dot(wall.normal);
  if (approach_speed < cfg.contact_speed || sum.impact_count >= cfg.max_impacts) {
    finish(EndReason::sustained_contact);
    return ImpactOutcome::ended;
  }
  theta_dot += ev.delta_theta_dot;  // eq. 20
  // The wall hit rests, and so does any other the tip is on and leaves with
  // it (the same line given twice, say): located at the rebound's own
  // instant, such a wall's "crossing" would be no impact.
  const Vec2 tip_rate_after = impact_data.jacobian * theta_dot;
  for (std::size_t w = 0; w < sc.walls.size(); ++w) {
    const Wall& other = sc.walls[w];
    if (static_cast<int>(w) == wall_index ||
        (std::abs(other.signed_distance(ev.x)) <= kContactTolerance && tip_rate_after.dot(other.normal) >= 0.0))
      resting[w] = true;
  }
  if (p.remaining <= 0.0) return ImpactOutcome::period_done;
  plant.compute_all(theta, theta_dot, data);
  return ImpactOutcome::go_on;
}

template <int N>
void Loop<N>::record_jump(const ImpactEvent& ev) {
  Summary& sum = result.summary;
  if (sum.peak_abs_delta_theta_dot.size() != n) {
    sum.peak_abs_delta_theta_dot = JointVec::Zero(n);
    sum.peak_abs_theta_dot_after = JointVec::Zero(n);
    sum.peak_abs_joint_impulse = JointVec::Zero(n);
  }
  sum.peak_abs_delta_theta_dot = sum.peak_abs_delta_theta_dot.cwiseMax(ev.delta_theta_dot.cwiseAbs());
  sum.peak_abs_theta_dot_after = sum.peak_abs_theta_dot_after.cwiseMax(ev.theta_dot_after.cwiseAbs());
  sum.peak_abs_joint_impulse = sum.peak_abs_joint_impulse.cwiseMax(ev.joint_impulse.cwiseAbs());
  if (monitor.observe_impact(ev)) ++sum.impact_limit_exceedances;
}

std::unique_ptr<Simulator::Impl> Simulator::Impl::make(const Scenario& s, DynamicsPath path) {
  // An arm beyond the fixed capacity runs (to its validation failure) on
  // the generic path's stand-in workspace.
  const int size = s.arm.dof() <= kMaxJoints ? plant_size(s.arm, path) : Eigen::Dynamic;
  switch (size) {
#define IMPACTSIM_LOOP_SIZE(N) \
  case N:                      \
    return std::make_unique<Loop<N>>(s, path);
    IMPACTSIM_LOOP_SIZE(2)
    IMPACTSIM_LOOP_SIZE(3)
    IMPACTSIM_LOOP_SIZE(4)
    IMPACTSIM_LOOP_SIZE(5)
    IMPACTSIM_LOOP_SIZE(6)
    IMPACTSIM_LOOP_SIZE(7)
#undef IMPACTSIM_LOOP_SIZE
    default:
      return std::make_unique<Loop<Eigen::Dynamic>>(s, path);
  }
  static_assert(kMinFixedJoints == 2 && kMaxFixedJoints == 7, "a case for every fixed size above");
}

Simulator::Simulator(const Scenario& scenario, DynamicsPath path) : impl_(Impl::make(scenario, path)) {}
Simulator::~Simulator() = default;
Simulator::Simulator(Simulator&&) noexcept = default;
Simulator& Simulator::operator=(Simulator&&) noexcept = default;

bool Simulator::step(Observer* observer) { return impl_->step(observer); }
bool Simulator::finished() const { return impl_->finished; }
double Simulator::time() const { return impl_->t; }
double Simulator::progress() const {
  const double duration = impl_->sc.simulation.duration;
  if (impl_->finished) return 1.0;
  return duration > 0.0 ? std::min(1.0, impl_->t / duration) : 1.0;
}
const Result& Simulator::result() const {
  impl_->assess_once();
  return impl_->result;
}
Result Simulator::take_result() {
  impl_->assess_once();
  return std::move(impl_->result);
}

bool Simulator::fixed_size_dynamics() const { return impl_->fixed_size(); }

Result simulate(const Scenario& scenario, Observer* observer, DynamicsPath path) {
  Simulator sim(scenario, path);
  while (sim.step(observer)) {
  }
  return sim.take_result();
}

}  // namespace impactsim::core
