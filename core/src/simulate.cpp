#include "impactsim/core/simulate.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "impactsim/core/root_finding.hpp"

namespace impactsim::core {

std::string_view to_string(EndReason reason) {
  switch (reason) {
    case EndReason::impact: return "impact";
    case EndReason::duration: return "duration";
    case EndReason::sustained_contact: return "sustained_contact";
    case EndReason::cancelled: return "cancelled";
    case EndReason::failed: return "failed";
  }
  return "?";
}

std::string_view to_string(Failure::Kind kind) {
  switch (kind) {
    case Failure::Kind::invalid_scenario: return "invalid_scenario";
    case Failure::Kind::non_finite: return "non_finite";
    case Failure::Kind::singular: return "singular";
    case Failure::Kind::diverged: return "diverged";
  }
  return "?";
}

// ---------------------------------------------------------------- validation

namespace {

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

std::string indexed(const std::string& path, std::size_t i) {
  return path + "[" + std::to_string(i) + "]";
}

class Checker {
 public:
  explicit Checker(std::vector<ValidationIssue>& out) : out_(out) {}
  void fail(std::string path, std::string message) {
    out_.push_back({std::move(path), std::move(message)});
  }
  bool finite(const std::string& path, double v) {
    if (std::isfinite(v)) return true;
    fail(path, "must be a finite number, got " + fmt(v));
    return false;
  }
  void positive(const std::string& path, double v) {
    if (finite(path, v) && !(v > 0.0)) fail(path, "must be > 0, got " + fmt(v));
  }
  void non_negative(const std::string& path, double v) {
    if (finite(path, v) && v < 0.0) fail(path, "must be >= 0, got " + fmt(v));
  }
  void in_range(const std::string& path, double v, double lo, double hi) {
    if (finite(path, v) && (v < lo || v > hi))
      fail(path, "must be in [" + fmt(lo) + ", " + fmt(hi) + "], got " + fmt(v));
  }
  template <typename V>
  bool all_finite(const std::string& path, const V& v) {
    bool ok = true;
    for (Eigen::Index i = 0; i < v.size(); ++i) ok = finite(indexed(path, i), v[i]) && ok;
    return ok;
  }
  template <typename V>
  bool size_is(const std::string& path, const V& v, int n, const char* what) {
    if (v.size() == n) return true;
    fail(path, "must have " + std::to_string(n) + " entries (" + what + "), got " +
                   std::to_string(v.size()));
    return false;
  }

 private:
  std::vector<ValidationIssue>& out_;
};

// Longest run accepted by the core; servers may set lower limits.
constexpr double kMaxControlPeriods = 1.0e9;
// Impacts are located to this bracket width in time, s.
constexpr double kImpactTimeTolerance = 1.0e-12;
// After a rebound the tip sits on the wall; round-off below this (m) is not
// a new penetration.
constexpr double kContactTolerance = 1.0e-12;
// How far from its wall a located impact may be, m: the root finder stops
// within 1e-12 s, so a smooth path is within nm of the wall.
constexpr double kOnWallTolerance = 1.0e-6;

}  // namespace

std::vector<ValidationIssue> validate(const Scenario& s) {
  std::vector<ValidationIssue> issues;
  Checker check(issues);
  const int n = s.arm.dof();
  bool arm_ok = true;
  if (n < 2 || n > kMaxJoints) {
    check.fail("arm.links", "must have between 2 and " + std::to_string(kMaxJoints) +
                                " links, got " + std::to_string(n));
    arm_ok = false;
  }
  for (int i = 0; i < n && i <= kMaxJoints; ++i) {
    const std::string path = indexed("arm.links", i);
    const Link& l = s.arm.links[i];
    const std::size_t before = issues.size();
    check.positive(path + ".length", l.length);
    check.positive(path + ".mass", l.mass);
    check.finite(path + ".com", l.com);
    check.non_negative(path + ".inertia", l.inertia);
    if (issues.size() == before && !(l.inertia + l.mass * l.com * l.com > 0.0))
      check.fail(path, "moment of inertia about the joint (inertia + mass*com^2) must be > 0, "
                       "or the mass matrix is singular");
    arm_ok = arm_ok && issues.size() == before;
  }
  arm_ok = check.all_finite("arm.gravity", s.arm.gravity) && arm_ok;

  const bool theta_finite = check.all_finite("initial.theta", s.theta0);
  bool start_ok =
      arm_ok && check.size_is("initial.theta", s.theta0, n, "one per joint") && theta_finite;
  if (s.theta_dot0.size() != 0) {
    start_ok = check.size_is("initial.theta_dot", s.theta_dot0, n, "one per joint") &&
               check.all_finite("initial.theta_dot", s.theta_dot0) && start_ok;
  }

  const Trajectory& tr = s.trajectory;
  // The paths of the scenario file, where the duration sits in the kind's block.
  if (tr.kind == Trajectory::Kind::bang_bang) {
    check.non_negative("trajectory.bang_bang.duration", tr.duration);
    check.all_finite("trajectory.bang_bang.acceleration", tr.acceleration);
  } else {
    check.non_negative("trajectory.quintic.duration", tr.duration);
    check.all_finite("trajectory.quintic.end_point", tr.end_point);
  }

  const Vec2 tip = start_ok ? tip_position(s.arm, s.theta0) : Vec2::Zero();
  for (std::size_t w = 0; w < s.walls.size(); ++w) {
    const std::string path = indexed("walls", w);
    const Wall& wall = s.walls[w];
    bool ok = check.all_finite(path + ".point", wall.point);
    if (check.all_finite(path + ".normal", wall.normal)) {
      const double norm = wall.normal.norm();
      if (std::abs(norm - 1.0) > 1.0e-6) {
        check.fail(path + ".normal", "must be a unit vector, got norm " + fmt(norm));
        ok = false;
      }
    } else {
      ok = false;
    }
    check.in_range(path + ".restitution", wall.restitution, 0.0, 1.0);
    if (ok && start_ok) {
      const double d = wall.signed_distance(tip);
      if (!(d > 0.0)) {
        check.fail(path, "the tip must start in free space in front of the wall, but its "
                         "signed distance at initial.theta is " + fmt(d) + " m");
      }
    }
  }

  const ControllerConfig& c = s.controller;
  check.non_negative("controller.kappa", c.kappa);
  check.non_negative("controller.null_damping", c.null_damping);
  if (c.kappa_fraction <= 0.0 || c.kappa_fraction > 1.0 || !std::isfinite(c.kappa_fraction))
    check.fail("controller.kappa_fraction", "must be in (0, 1], got " + fmt(c.kappa_fraction));
  for (int i = 0; i < 2; ++i) {
    check.non_negative(indexed("controller.kp", i), c.kp[i]);
    check.non_negative(indexed("controller.kv", i), c.kv[i]);
  }
  if (c.torque_limit.size() != 0 && check.size_is("controller.torque_limit", c.torque_limit, n,
                                                  "one per joint")) {
    for (int i = 0; i < n; ++i) check.positive(indexed("controller.torque_limit", i), c.torque_limit[i]);
  }
  const bool wall_index_ok =
      c.impact_wall >= 0 && static_cast<std::size_t>(c.impact_wall) < s.walls.size();
  if (c.impact_term != TermMode::off && !wall_index_ok) {
    check.fail("controller.impact_wall",
               "the impact term needs a wall: index " + std::to_string(c.impact_wall) +
                   " is out of range for " + std::to_string(s.walls.size()) + " wall(s)");
  } else if (!s.walls.empty() && !wall_index_ok) {
    check.fail("controller.impact_wall", "must index walls (0.." +
                                             std::to_string(s.walls.size() - 1) + "), got " +
                                             std::to_string(c.impact_wall));
  }

  const SimulationConfig& sim = s.simulation;
  check.positive("simulation.dt", sim.dt);
  check.non_negative("simulation.duration", sim.duration);
  if (std::isfinite(sim.dt) && sim.dt > 0.0 && std::isfinite(sim.duration) &&
      sim.duration / sim.dt > kMaxControlPeriods) {
    check.fail("simulation.duration", "is " + fmt(sim.duration / sim.dt) +
                                          " control periods at simulation.dt, more than the "
                                          "limit of " + fmt(kMaxControlPeriods));
  }
  if (sim.sample_every < 1)
    check.fail("simulation.sample_every", "must be >= 1, got " + std::to_string(sim.sample_every));
  check.non_negative("simulation.singular_threshold", sim.singular_threshold);
  check.non_negative("simulation.contact_speed", sim.contact_speed);
  if (sim.max_impacts < 1)
    check.fail("simulation.max_impacts", "must be >= 1, got " + std::to_string(sim.max_impacts));
  return issues;
}

// ---------------------------------------------------------------- samples

void SampleTable::reset(int dof, std::size_t capacity) {
  dof_ = dof;
  for (auto* v : {&t_, &h_, &kappa_, &kappa_max_, &tau_norm_}) {
    v->clear();
    v->reserve(capacity);
  }
  terms_.clear();
  terms_.reserve(capacity);
  joint_.clear();
  joint_.reserve(capacity * 4 * static_cast<std::size_t>(dof));
  task_.clear();
  task_.reserve(capacity * 6);
}

void SampleTable::append(const Sample& s) {
  t_.push_back(s.t);
  h_.push_back(s.h);
  kappa_.push_back(s.kappa);
  kappa_max_.push_back(s.kappa_max.value_or(std::numeric_limits<double>::quiet_NaN()));
  tau_norm_.push_back(s.tau_norm);
  terms_.push_back(static_cast<std::uint8_t>((s.torque_added ? 1 : 0) | (s.impact_added ? 2 : 0)));
  for (const JointVec* v : {&s.theta, &s.theta_dot, &s.theta_ddot, &s.tau})
    for (int i = 0; i < dof_; ++i) joint_.push_back((*v)[i]);
  for (const Vec2* v : {&s.x, &s.xdot, &s.x_desired}) {
    task_.push_back(v->x());
    task_.push_back(v->y());
  }
}

Sample SampleTable::at(std::size_t i) const {
  Sample s;
  s.t = t_[i];
  s.h = h_[i];
  s.kappa = kappa_[i];
  if (!std::isnan(kappa_max_[i])) s.kappa_max = kappa_max_[i];
  s.tau_norm = tau_norm_[i];
  s.torque_added = (terms_[i] & 1) != 0;
  s.impact_added = (terms_[i] & 2) != 0;
  const double* j = joint_.data() + i * 4 * static_cast<std::size_t>(dof_);
  JointVec* vs[] = {&s.theta, &s.theta_dot, &s.theta_ddot, &s.tau};
  for (JointVec* v : vs) {
    *v = Eigen::Map<const Eigen::VectorXd>(j, dof_);
    j += dof_;
  }
  const double* x = task_.data() + i * 6;
  s.x = Vec2(x[0], x[1]);
  s.xdot = Vec2(x[2], x[3]);
  s.x_desired = Vec2(x[4], x[5]);
  return s;
}

// ---------------------------------------------------------------- simulator

struct Simulator::Impl {
  explicit Impl(const Scenario& s);

  const Scenario& sc;
  const ArmModel& model;
  const int n;
  ArmData data;
  std::optional<Controller> controller;
  ControlOutput out;        // the period's control, held under zoh
  ControlOutput stage_out;  // per_stage evaluations
  Vec2 start_point = Vec2::Zero();
  std::int64_t k = 0;          // control period index
  std::int64_t periods = 0;    // K: periods to reach the duration
  double t = 0.0;
  JointVec theta, theta_dot;
  std::vector<bool> resting;   // per wall: tip left on it by a rebound
  Result result;
  bool finished = false;
  Sample sample;
  // Integrator scratch.
  JointVec previous_acc;  // θ̈ at the previous period's start (hold prediction)
  bool predict_hold = false;
  JointVec acc0, acc, th_stage, thd_stage, dth_sum, dthd_sum, th_new, thd_new, th_probe, thd_probe;

  bool step(Observer* observer);
  void fail(Failure::Kind kind, std::string quantity, int joint, std::string detail);
  bool check_finite(const char* quantity, const JointVec& v);
  // `h` overrides the period's H (the impact sample is not at the period start).
  void record_sample(double time, const JointVec& th, const JointVec& thd, const JointVec& thdd,
                     std::optional<double> h = std::nullopt);
  void plant_acceleration(const JointVec& th, const JointVec& thd, double time, JointVec& a);
  // Integrates (θ, θ̇) from `time` over h; the acceleration at the start (a0)
  // is passed in so that root finding reuses it.
  void advance(const JointVec& th, const JointVec& thd, const JointVec& a0, double time, double h,
               JointVec& th_out, JointVec& thd_out);
  void finish(EndReason reason) {
    finished = true;
    result.summary.end_reason = reason;
    result.summary.end_time = t;
  }
};

namespace {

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

Simulator::Impl::Impl(const Scenario& s)
    : sc(s), model(s.arm), n(s.arm.dof()), data(sizable(s.arm)) {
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
  std::optional<Vec2> normal;
  if (!s.walls.empty()) normal = s.walls[static_cast<std::size_t>(s.controller.impact_wall)].normal;
  controller.emplace(model, s.controller, normal);
  theta = s.theta0;
  theta_dot = s.theta_dot0.size() == n ? s.theta_dot0 : JointVec::Zero(n);
  previous_acc = JointVec::Zero(n);
  predict_hold = controller->config().hold_prediction && s.simulation.control_hold == ControlHold::zoh;
  start_point = tip_position(model, theta);
  periods = static_cast<std::int64_t>(std::ceil(s.simulation.duration / s.simulation.dt - 1e-9));
  if (periods < 0) periods = 0;
  resting.assign(s.walls.size(), false);
  result.samples.reset(n, std::min(kMaxReservedSamples,
                                   static_cast<std::size_t>(periods / s.simulation.sample_every) + 3));
  result.impacts.reserve(std::min<std::size_t>(kMaxReservedImpacts,
                                               static_cast<std::size_t>(s.simulation.max_impacts)));
  sum.peak_abs_tau = JointVec::Zero(n);
  sum.torque_limit_norm = controller->config().torque_limit.norm();
  for (JointVec* v : {&acc0, &acc, &th_stage, &thd_stage, &dth_sum, &dthd_sum, &th_new, &thd_new,
                      &th_probe, &thd_probe})
    v->setZero(n);
}

void Simulator::Impl::fail(Failure::Kind kind, std::string quantity, int joint,
                           std::string detail) {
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

bool Simulator::Impl::check_finite(const char* quantity, const JointVec& v) {
  for (int i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      fail(Failure::Kind::non_finite, quantity, i,
           std::string("non-finite ") + quantity + "[" + std::to_string(i) + "] = " + fmt(v[i]));
      return false;
    }
  }
  return true;
}

void Simulator::Impl::plant_acceleration(const JointVec& th, const JointVec& thd, double time,
                                         JointVec& a) {
  compute_all(model, data, th, thd);
  if (sc.simulation.control_hold == ControlHold::per_stage) {
    controller->compute(data, thd, data.joints.col(n), sc.trajectory.at(time, start_point),
                        stage_out);
    forward_dynamics(data, stage_out.tau, a);
  } else {
    forward_dynamics(data, out.tau, a);
  }
}

void Simulator::Impl::advance(const JointVec& th, const JointVec& thd, const JointVec& a0,
                              double time, double h, JointVec& th_out, JointVec& thd_out) {
  if (sc.simulation.integrator == Integrator::semi_implicit_euler) {
    thd_out = thd + h * a0;
    th_out = th + h * thd_out;
    return;
  }
  // Classical RK4 on (θ, θ̇).
  dth_sum = thd;
  dthd_sum = a0;
  th_stage = th + 0.5 * h * thd;
  thd_stage = thd + 0.5 * h * a0;
  plant_acceleration(th_stage, thd_stage, time + 0.5 * h, acc);  // k2
  dth_sum += 2.0 * thd_stage;
  dthd_sum += 2.0 * acc;
  th_stage = th + 0.5 * h * thd_stage;
  thd_stage = thd + 0.5 * h * acc;
  plant_acceleration(th_stage, thd_stage, time + 0.5 * h, acc);  // k3
  dth_sum += 2.0 * thd_stage;
  dthd_sum += 2.0 * acc;
  th_stage = th + h * thd_stage;
  thd_stage = thd + h * acc;
  plant_acceleration(th_stage, thd_stage, time + h, acc);  // k4
  dth_sum += thd_stage;
  dthd_sum += acc;
  th_out = th + (h / 6.0) * dth_sum;
  thd_out = thd + (h / 6.0) * dthd_sum;
}

void Simulator::Impl::record_sample(double time, const JointVec& th, const JointVec& thd,
                                    const JointVec& thdd, std::optional<double> h) {
  sample.t = time;
  sample.theta = th;
  sample.theta_dot = thd;
  sample.theta_ddot = thdd;
  sample.tau = out.tau;
  sample.x = data.joints.col(n);
  sample.xdot = data.jacobian * thd;
  sample.x_desired = sc.trajectory.at(time, start_point).x;
  sample.h = h.value_or(out.h);
  sample.kappa = out.kappa;
  sample.kappa_max = out.kappa_bound.max();
  sample.torque_added = out.torque_added;
  sample.impact_added = out.impact_added;
  sample.tau_norm = out.tau_norm;
  result.samples.append(sample);
}

bool Simulator::Impl::step(Observer* observer) {
  if (finished) return false;
  if (observer && observer->stop_requested()) {
    finish(EndReason::cancelled);
    return false;
  }
  const SimulationConfig& cfg = sc.simulation;
  Summary& sum = result.summary;
  if (!check_finite("theta", theta) || !check_finite("theta_dot", theta_dot)) return false;
  compute_all(model, data, theta, theta_dot);
  if (!data.mass_factor.ok()) {
    fail(Failure::Kind::non_finite, "mass_matrix", -1, "mass matrix not positive definite");
    return false;
  }
  const TaskTarget target = sc.trajectory.at(t, start_point);
  // Measured at the period start, whatever state the controller works on.
  const Vec2 tracking_error = target.x - data.joints.col(n);
  if (predict_hold) {
    // Two passes: predict with the previous period's acceleration, then
    // again with the acceleration the first pass's torque gives here.
    const double half = 0.5 * cfg.dt;
    const TaskTarget mid = sc.trajectory.at(t + half, start_point);
    acc = previous_acc;
    for (int pass = 0; pass < 2; ++pass) {
      th_probe = theta + half * theta_dot + (0.5 * half * half) * acc;
      thd_probe = theta_dot + half * acc;
      compute_all(model, data, th_probe, thd_probe);
      controller->compute(data, thd_probe, data.joints.col(n), mid, out);
      compute_all(model, data, theta, theta_dot);  // back to the actual state
      if (pass == 0) forward_dynamics(data, out.tau, acc);
    }
  } else {
    controller->compute(data, theta_dot, data.joints.col(n), target, out);
  }
  if (out.sigma_min < cfg.singular_threshold) {
    fail(Failure::Kind::singular, "sigma_min(J)", -1,
         "singular pose: sigma_min(J) = " + fmt(out.sigma_min) +
             " is below simulation.singular_threshold = " + fmt(cfg.singular_threshold));
    return false;
  }
  if (!check_finite("thdd_command", out.thdd_command) || !check_finite("tau", out.tau)) return false;
  if (!std::isfinite(out.h)) {
    fail(Failure::Kind::non_finite, "h", -1, "non-finite H = " + fmt(out.h));
    return false;
  }
  if (k == 0) sum.kappa_max_initial = out.kappa_bound.max();

  // θ̈ at the period start: the sample's and the integrator's first stage.
  forward_dynamics(data, out.tau, acc0);
  previous_acc = acc0;
  const Vec2 tip_at_start = data.joints.col(n);
  const bool last = k >= periods;
  if (k % cfg.sample_every == 0 || last) {
    record_sample(t, theta, theta_dot, acc0);
    if (observer) observer->on_sample(sample);
  }
  if (last) {
    finish(EndReason::duration);
    return false;
  }

  // Statistics of the torque applied over this period.
  ++sum.steps;
  if (sum.impact_count == 0) {
    sum.peak_abs_tau = sum.peak_abs_tau.cwiseMax(out.tau.cwiseAbs());
    sum.peak_tau_norm = std::max(sum.peak_tau_norm, out.tau_norm);
    sum.max_tracking_error = std::max(sum.max_tracking_error, tracking_error.norm());
    sum.max_null_speed = std::max(sum.max_null_speed, out.thetadot_null.norm());
  }
  if (out.exceeds_norm_limit) ++sum.norm_limit_exceedances;
  if (out.joints_over_limit > 0) ++sum.joint_limit_exceedances;
  BranchCounts& b = sum.branches;
  (out.torque_added ? (out.impact_added ? b.both : b.torque_only)
                    : (out.impact_added ? b.impact_only : b.neither))++;

  // Integrate the period, splitting it at every impact.
  double time = t;
  double remaining = cfg.dt;
  const double period_end = static_cast<double>(k + 1) * cfg.dt;
  bool at_period_start = true;
  Vec2 tip_now = tip_at_start;
  while (true) {
    if (!at_period_start) forward_dynamics(data, out.tau, acc0);
    if (cfg.control_hold == ControlHold::per_stage && !at_period_start)
      plant_acceleration(theta, theta_dot, time, acc0);
    at_period_start = false;
    advance(theta, theta_dot, acc0, time, remaining, th_new, thd_new);
    if (!check_finite("theta", th_new) || !check_finite("theta_dot", thd_new)) return false;

    // Earliest wall crossed during [time, time + remaining]. A wall the tip
    // was left on by a rebound is "resting": it must get out before it can
    // hit again, and is judged only if no other wall cuts this interval short.
    int hit = -1;
    double hit_h = remaining;
    const Vec2 tip_start = tip_now;
    const Vec2 tip_end = tip_position(model, th_new);
    for (std::size_t w = 0; w < sc.walls.size(); ++w) {
      const Wall& wall = sc.walls[w];
      const double d_end = wall.signed_distance(tip_end);
      if (resting[w] || d_end >= 0.0) continue;
      auto distance_at = [&](double h) {
        advance(theta, theta_dot, acc0, time, h, th_probe, thd_probe);
        return wall.signed_distance(tip_position(model, th_probe));
      };
      const double h = locate_crossing(distance_at, 0.0, wall.signed_distance(tip_start),
                                       remaining, d_end, kImpactTimeTolerance);
      if (hit < 0 || h < hit_h) {
        hit = static_cast<int>(w);
        hit_h = h;
      }
    }
    if (hit < 0) {
      for (std::size_t w = 0; w < sc.walls.size(); ++w) {
        if (!resting[w]) continue;
        const double d_end = sc.walls[w].signed_distance(tip_end);
        if (d_end > 0.0) {
          resting[w] = false;
        } else if (d_end < -kContactTolerance) {
          t = time;
          finish(EndReason::sustained_contact);
          return false;
        }
      }
    }
    if (hit < 0) {
      theta = th_new;
      theta_dot = thd_new;
      break;
    }

    // The impact state, eq. 27 and eq. 20.
    advance(theta, theta_dot, acc0, time, hit_h, th_new, thd_new);
    theta = th_new;
    theta_dot = thd_new;
    time += hit_h;
    remaining -= hit_h;
    t = time;
    const Wall& wall = sc.walls[static_cast<std::size_t>(hit)];
    compute_all(model, data, theta, theta_dot);
    ImpactModel im;
    impact_model(model, data, wall.normal, im);
    ImpactEvent ev;
    ev.wall = hit;
    ev.step = k;
    ev.time = time;
    ev.theta = theta;
    ev.theta_dot = theta_dot;
    ev.x = data.joints.col(n);
    ev.xdot = data.jacobian * theta_dot;
    tip_now = ev.x;
    // A located crossing must be on the wall with the tip moving into it.
    // When the step has diverged (huge gains or kappa), the integrated path
    // is no longer smooth and the "crossing" is neither: say so instead of
    // reporting an impulse of, say, -1e37 N*s.
    {
      const double gap = wall.signed_distance(ev.x);
      const double approach = -ev.xdot.dot(wall.normal);
      if (!(std::abs(gap) <= kOnWallTolerance) || !(approach > 0.0)) {
        fail(Failure::Kind::diverged, "impact", -1,
             "the integration diverged: wall " + std::to_string(hit) + " was crossed during the period, "
             "but at the located instant the tip is " + fmt(gap) + " m from it, moving at " + fmt(approach) +
             " m/s into it (|theta_dot| = " + fmt(theta_dot.norm()) +
             " rad/s); lower controller.kappa (or kappa_mode: bounded), the gains or simulation.dt");
        return false;
      }
    }
    ev.h = im.h;
    ev.impulse = impulse_magnitude(im.h, ev.xdot, wall);
    ev.effective_mass = 1.0 / im.h;
    ev.delta_theta_dot = velocity_jump(im, ev.impulse);
    ++sum.impact_count;
    if (!sum.first_impact) sum.first_impact = ev;
    result.impacts.push_back(ev);
    if (observer) observer->on_impact(ev);

    if (cfg.on_impact == OnImpact::stop) {
      forward_dynamics(data, out.tau, acc);
      record_sample(time, theta, theta_dot, acc, ev.h);
      if (observer) observer->on_sample(sample);
      finish(EndReason::impact);
      return false;
    }
    const double approach_speed = -ev.xdot.dot(wall.normal);
    if (approach_speed < cfg.contact_speed || sum.impact_count >= cfg.max_impacts) {
      finish(EndReason::sustained_contact);
      return false;
    }
    theta_dot += ev.delta_theta_dot;  // eq. 20
    resting[static_cast<std::size_t>(hit)] = true;
    if (remaining <= 0.0) break;
    compute_all(model, data, theta, theta_dot);
  }
  ++k;
  t = period_end;
  return true;
}

}  // namespace impactsim::core

namespace impactsim::core {

Simulator::Simulator(const Scenario& scenario) : impl_(std::make_unique<Impl>(scenario)) {}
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
const Result& Simulator::result() const { return impl_->result; }
Result Simulator::take_result() { return std::move(impl_->result); }

Result simulate(const Scenario& scenario, Observer* observer) {
  Simulator sim(scenario);
  while (sim.step(observer)) {
  }
  return sim.take_result();
}

Scenario paper_scenario(Preset preset) {
  Scenario s;
  s.name = std::string("paper-") + std::string(to_string(preset));
  s.arm = ArmModel::paper();
  const double deg = 3.14159265358979323846 / 180.0;
  s.theta0 = JointVec(3);
  s.theta0 << 180.0 * deg, -90.0 * deg, 0.0;
  s.trajectory.kind = Trajectory::Kind::bang_bang;
  s.trajectory.acceleration = Vec2(3.0, -2.0);
  s.trajectory.duration = 2.0;
  s.walls = {Wall{Vec2(1.0, 0.0), Vec2(-1.0, 0.0), 0.9}};
  apply_preset(preset, s.controller);
  s.controller.kappa = 1.0e4;
  s.controller.torque_limit = JointVec::Constant(3, 1000.0);
  s.simulation.duration = 2.0;
  return s;
}

std::optional<StateEvaluation> evaluate_state(const Scenario& scenario, const StateQuery& query) {
  const ArmModel& model = scenario.arm;
  const int n = model.dof();
  if (!validate(scenario).empty() || query.theta.size() != n ||
      (query.theta_dot.size() != 0 && query.theta_dot.size() != n))
    return std::nullopt;
  ArmData data(model);
  const JointVec theta_dot = query.theta_dot.size() == n ? query.theta_dot : JointVec::Zero(n);
  compute_all(model, data, query.theta, theta_dot);
  std::optional<Vec2> normal;
  const auto wall = static_cast<std::size_t>(scenario.controller.impact_wall);
  if (wall < scenario.walls.size()) normal = scenario.walls[wall].normal;
  Controller controller(model, scenario.controller, normal);
  StateEvaluation ev;
  controller.compute(data, theta_dot, data.joints.col(n), query.target, ev.control);
  ev.mass = data.mass;
  ev.bias = data.bias;
  ev.jacobian = data.jacobian;
  ev.jdot_qdot = data.jdot_qdot;
  ev.x = data.joints.col(n);
  return ev;
}

}  // namespace impactsim::core
