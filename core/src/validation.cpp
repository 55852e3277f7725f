#include "impactsim/core/validation.hpp"

#include <cmath>
#include <string>

#include "impactsim/core/number_format.hpp"

namespace impactsim::core {

namespace {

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
    if (std::isnan(l.angle_min) || std::isnan(l.angle_max) || !(l.angle_min < l.angle_max) ||
        std::isinf(l.angle_min) != std::isinf(l.angle_max))
      check.fail(path + ".angle_limit_deg", "must be finite numbers [min, max] with min < max");
    if (!(l.impact_speed_limit > 0.0)) check.fail(path + ".impact_speed_limit", "must be > 0 (rad/s), got " + fmt(l.impact_speed_limit));
    if (!(l.impulse_limit > 0.0)) check.fail(path + ".impulse_limit", "must be > 0 (N*m*s), got " + fmt(l.impulse_limit));
    if (issues.size() == before && !(l.inertia + l.mass * l.com * l.com > 0.0))
      check.fail(path, "moment of inertia about the joint (inertia + mass*com^2) must be > 0, "
                       "or the mass matrix is singular");
    arm_ok = arm_ok && issues.size() == before;
  }
  arm_ok = check.all_finite("arm.gravity", s.arm.gravity) && arm_ok;

  bool theta_finite = check.all_finite("initial.theta", s.theta0);
  // Beyond 1e6 rad a double holds an angle to no better than 1e-10 rad (and
  // the tip, a turn in 10^10 away, to micrometres): no pose needs it.
  for (int i = 0; theta_finite && i < s.theta0.size(); ++i)
    if (std::abs(s.theta0[i]) > kMaxInitialAngle) {
      check.fail("initial.theta[" + std::to_string(i) + "]",
                 "must be within ±" + fmt(kMaxInitialAngle) + " rad (a joint's angle, turns included), got " +
                     fmt(s.theta0[i]));
      theta_finite = false;
    }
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
  check.non_negative("controller.floor_gain", c.floor_gain);
  check.positive("controller.impact_braking", c.impact_braking);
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
  if (c.term_mode[Term::impact] != TermMode::off && !wall_index_ok) {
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
  // A run is a whole number of control periods: one longer than the run
  // would run past its duration by up to the period itself.
  if (std::isfinite(sim.dt) && sim.dt > 0.0 && std::isfinite(sim.duration) && sim.duration > 0.0 &&
      sim.dt > sim.duration)
    check.fail("simulation.dt", "must be at most simulation.duration (" + fmt(sim.duration) +
                                    " s): a run is a whole number of control periods, got " + fmt(sim.dt));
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

}  // namespace impactsim::core
