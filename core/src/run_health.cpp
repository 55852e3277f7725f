#include "impactsim/core/run_health.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "impactsim/core/keyed_cache.hpp"
#include "impactsim/core/number_format.hpp"
#include "impactsim/core/root_finding.hpp"

namespace impactsim::core {

namespace {

// Points the planned path is sampled at for its length, reach and contact.
constexpr int kPathSamples = 2000;

Vec2 start_point(const Scenario& s) { return tip_position(s.arm, s.theta0); }

double reach(const ArmModel& arm) {
  double r = 0.0;
  for (const Link& l : arm.links) r += l.length;
  return r;
}

std::string periods_text(std::int64_t n) {
  return std::to_string(n) + (n == 1 ? " control period" : " control periods");
}

Warning warning(WarningCode code, std::string quantity, double value, double threshold, std::string message) {
  Warning w;
  w.code = code;
  w.quantity = std::move(quantity);
  w.value = value;
  w.threshold = threshold;
  w.message = std::move(message);
  return w;
}

}  // namespace

PlannedPath plan_path_uncached(const Scenario& s) {
  PlannedPath plan;
  const Vec2 start = start_point(s);
  const double T = s.simulation.duration;
  // Per wall, the first sample interval over which the path goes from in
  // front of the wall (d > 0) onto or behind it.
  struct Crossing {
    double t0 = 0.0, d0 = 0.0, t1 = 0.0, d1 = 0.0;
    bool found = false;
  };
  std::vector<Crossing> crossings(s.walls.size());
  Vec2 prev = Vec2::Zero();
  for (int i = 0; i <= kPathSamples; ++i) {
    const double t = T * i / kPathSamples;
    const Vec2 x = s.trajectory.position_at(t, start);
    if (i > 0) plan.length += (x - prev).norm();
    prev = x;
    const double r = x.norm();
    if (r > plan.farthest) {
      plan.farthest = r;
      plan.farthest_time = t;
      plan.farthest_point = x;
    }
    for (std::size_t w = 0; w < s.walls.size(); ++w) {
      Crossing& c = crossings[w];
      if (c.found) continue;
      const double d = s.walls[w].signed_distance(x);
      if (i > 0 && c.d0 > 0.0 && d <= 0.0) {
        c.t1 = t;
        c.d1 = d;
        c.found = true;
      } else {
        c.t0 = t;
        c.d0 = d;
      }
    }
  }
  plan.contacts.resize(s.walls.size());
  for (std::size_t w = 0; w < s.walls.size(); ++w) {
    const Crossing& c = crossings[w];
    if (!c.found) continue;
    const Wall& wall = s.walls[w];
    auto distance = [&](double t) { return wall.signed_distance(s.trajectory.position_at(t, start)); };
    const double t = locate_crossing(distance, c.t0, c.d0, c.t1, c.d1, 1e-12);
    plan.contacts[w] = PlannedContact{t, s.trajectory.at(t, start)};
  }
  return plan;
}

namespace {

// What plan_path reads: the trajectory, its start (the tip at θ0), the
// run's duration and each wall's point and normal.
std::vector<double> plan_key(const Scenario& s) {
  const Vec2 start = start_point(s);
  const Trajectory& tr = s.trajectory;
  std::vector<double> k = {static_cast<double>(tr.kind), tr.acceleration.x(), tr.acceleration.y(), tr.end_point.x(),
                           tr.end_point.y(), tr.duration, start.x(), start.y(), s.simulation.duration,
                           static_cast<double>(s.walls.size())};
  for (const Wall& w : s.walls) k.insert(k.end(), {w.point.x(), w.point.y(), w.normal.x(), w.normal.y()});
  return k;
}
KeyedCache<PlannedPath, 64>& plan_cache() {
  static KeyedCache<PlannedPath, 64> cache;  // made at its first use, whenever that is
  return cache;
}

}  // namespace

PlannedPath plan_path(const Scenario& s) {
  std::vector<double> key = plan_key(s);
  if (std::optional<PlannedPath> hit = plan_cache().find(key)) return *hit;
  PlannedPath plan = plan_path_uncached(s);
  plan_cache().insert(std::move(key), plan);
  return plan;
}

std::uint64_t plan_path_cache_hits() { return plan_cache().hits(); }

std::vector<Warning> predicted_warnings(const Scenario& s) { return predicted_warnings(s, plan_path(s)); }

std::vector<Warning> predicted_warnings(const Scenario& s, const PlannedPath& plan) {
  std::vector<Warning> out;
  const double r = reach(s.arm);
  const double farthest = plan.farthest, at = plan.farthest_time;
  const Vec2& point = plan.farthest_point;
  if (farthest > r) {
    Warning w = warning(WarningCode::path_outside_workspace, "distance of x_d from the base", farthest, r,
                        "the planned path leaves the arm's reach: x_d(" + fmt(at) + " s) = [" + fmt(point.x()) +
                            ", " + fmt(point.y()) + "] m is " + fmt(farthest) + " m from the base, the reach is " +
                            fmt(r) + " m");
    w.time = at;
    w.field = "trajectory";
    out.push_back(w);
  }
  return out;
}

RunMonitor::RunMonitor(const Scenario& scenario, const JointVec& torque_limit, PlannedPath plan)
    : scenario_(&scenario), plan_(std::move(plan)), torque_limit_(torque_limit) {
  const int n = scenario.arm.dof();
  link_behind_wall_.assign(scenario.walls.size(), Tally{});
  joint_limit_.assign(static_cast<std::size_t>(n), Tally{});
  torque_over_.assign(static_cast<std::size_t>(n), 0);
  torque_worst_.assign(static_cast<std::size_t>(n), 0.0);
  impact_speed_over_.assign(static_cast<std::size_t>(n), Tally{});
  impulse_over_.assign(static_cast<std::size_t>(n), Tally{});
}

bool RunMonitor::observe_impact(const ImpactEvent& ev) {
  if (scenario_ == nullptr) return false;
  bool over = false;
  auto tally = [&](std::vector<Tally>& tallies, int i, double value, double bound) {
    const double ratio = std::abs(value) / bound;
    if (!(ratio > 1.0)) return;
    Tally& t = tallies[static_cast<std::size_t>(i)];
    if (t.periods == 0) t.first_time = ev.time;
    ++t.periods;  // impacts, here
    t.worst = std::max(t.worst, ratio);
    over = true;
  };
  for (int i = 0; i < ev.theta_dot_after.size() && i < scenario_->arm.dof(); ++i) {
    const Link& l = scenario_->arm.links[static_cast<std::size_t>(i)];
    tally(impact_speed_over_, i, ev.theta_dot_after[i], l.impact_speed_limit);
    tally(impulse_over_, i, ev.joint_impulse[i], l.impulse_limit);
  }
  return over;
}

template <int N>
void RunMonitor::observe(const ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta,
                         const ControlOutputT<N>& out, double t, bool after_impact) {
  if (scenario_ == nullptr) return;
  const int n = N == Eigen::Dynamic ? data.n : N;
  // Every point of the arm but the tip (whose impacts the model handles):
  // a link crosses a wall iff one of its end points is behind it.
  for (std::size_t w = 0; w < scenario_->walls.size(); ++w) {
    const Wall& wall = scenario_->walls[w];
    double deepest = 0.0;
    int point = -1;
    for (int p = 0; p < n; ++p) {
      const double d = wall.signed_distance(data.joints.col(p));
      if (d < deepest) {
        deepest = d;
        point = p;
      }
    }
    if (point < 0) continue;
    Tally& tally = link_behind_wall_[w];
    if (tally.periods == 0) {
      tally.first_time = t;
      tally.index = std::max(0, point - 1);  // the link that ends at the point (link 0 for the base)
      tally.base = point == 0;
    }
    ++tally.periods;
    tally.worst = std::max(tally.worst, -deepest);
  }
  for (int i = 0; i < n; ++i) {
    const Link& l = scenario_->arm.links[static_cast<std::size_t>(i)];
    const double beyond = std::max(l.angle_min - theta[i], theta[i] - l.angle_max);
    if (!(beyond > 0.0)) continue;
    Tally& tally = joint_limit_[static_cast<std::size_t>(i)];
    if (tally.periods == 0) tally.first_time = t;
    ++tally.periods;
    tally.worst = std::max(tally.worst, beyond);
  }
  if (after_impact) return;
  const JointVec& limit = torque_limit_;
  for (int i = 0; i < n && i < limit.size(); ++i) {
    const double ratio = std::abs(out.tau[i]) / limit[i];
    if (ratio > 1.0) {
      if (first_torque_time_ < 0.0) first_torque_time_ = t;
      ++torque_over_[static_cast<std::size_t>(i)];
    }
    torque_worst_[static_cast<std::size_t>(i)] = std::max(torque_worst_[static_cast<std::size_t>(i)], ratio);
  }
}

#define IMPACTSIM_RUN_MONITOR_SIZE(N)                                                                          \
  template void RunMonitor::observe<N>(const ArmDataT<N>&, const ArmSizes<N>::Vec&, const ControlOutputT<N>&, \
                                       double, bool);
IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_RUN_MONITOR_SIZE)
#undef IMPACTSIM_RUN_MONITOR_SIZE

void RunMonitor::assess(Summary& sum) const {
  if (scenario_ == nullptr) return;
  const Scenario& s = *scenario_;
  const double path = plan_.length;
  // Tracking error before the first impact.
  const double tracking = s.health.tracking_error.value_or(std::max(kMinTrackingError, kTrackingErrorFraction * path));
  if (sum.max_tracking_error > tracking) {
    Warning w = warning(WarningCode::tracking_error, "max |x_d - x|", sum.max_tracking_error, tracking,
                        "the tip strayed " + fmt(sum.max_tracking_error) + " m from the planned path (threshold " +
                            fmt(tracking) + " m, health.tracking_error)");
    w.field = "health.tracking_error";
    sum.warnings.push_back(w);
  }
  // Torque over the limit, per joint.
  std::int64_t periods = 0;
  int worst = -1;
  std::string joints;
  for (std::size_t i = 0; i < torque_over_.size(); ++i) {
    if (torque_over_[i] == 0) continue;
    joints += (joints.empty() ? "" : ", ") + std::to_string(i + 1) + " (" + periods_text(torque_over_[i]) +
              ", up to " + fmt(torque_worst_[i]) + " x tauL)";
    if (worst < 0 || torque_worst_[i] > torque_worst_[static_cast<std::size_t>(worst)]) worst = static_cast<int>(i);
  }
  periods = sum.joint_limit_exceedances;
  if (worst >= 0) {
    Warning w = warning(WarningCode::torque_limit, "|tau_i| / tauL_i", torque_worst_[static_cast<std::size_t>(worst)], 1.0,
                        "the commanded torque exceeded the limit in " + periods_text(periods) +
                            " before the first impact, joint(s) " + joints);
    w.joint = worst;
    w.periods = periods;
    w.time = first_torque_time_;
    w.field = "controller.torque_limit";
    sum.warnings.push_back(w);
  }
  // A fixed κ above the bound of eq. 35 at the start.
  const ControllerConfig& c = s.controller;
  if (c.kappa_mode == KappaMode::fixed && c.term_mode[Term::impact] != TermMode::off && sum.kappa_max_initial &&
      c.kappa > *sum.kappa_max_initial) {
    Warning w = warning(WarningCode::kappa_over_bound, "kappa / kappa_max(t=0)", c.kappa / *sum.kappa_max_initial, 1.0,
                        "controller.kappa = " + fmt(c.kappa) + " is above kappa_max = " + fmt(*sum.kappa_max_initial) +
                            " of eq. 35 at t = 0: the torque limit is not respected (kappa_mode: bounded keeps it)");
    w.time = 0.0;
    w.field = "controller.kappa";
    sum.warnings.push_back(w);
  }
  // The first impact away from where the planned path meets that wall.
  if (sum.first_impact) {
    const ImpactEvent& ev = *sum.first_impact;
    const double bound = s.health.impact_offset.value_or(std::max(kMinImpactOffset, kImpactOffsetFraction * path));
    std::optional<Vec2> plan;
    if (ev.wall >= 0 && static_cast<std::size_t>(ev.wall) < plan_.contacts.size())
      if (const std::optional<PlannedContact>& c = plan_.contacts[static_cast<std::size_t>(ev.wall)]) plan = c->target.x;
    const double offset = plan ? (ev.x - *plan).norm() : std::numeric_limits<double>::infinity();
    if (offset > bound) {
      Warning w = warning(WarningCode::impact_off_plan, "|x_impact - x_planned_contact|", plan ? offset : 0.0, bound,
                          plan ? "the tip hit wall " + std::to_string(ev.wall) + " at [" + fmt(ev.x.x()) + ", " +
                                     fmt(ev.x.y()) + "] m, " + fmt(offset) + " m from where the planned path meets it ([" +
                                     fmt(plan->x()) + ", " + fmt(plan->y()) + "] m; threshold " + fmt(bound) +
                                     " m, health.impact_offset)"
                               : "the tip hit wall " + std::to_string(ev.wall) +
                                     ", which the planned path never meets");
      w.time = ev.time;
      w.wall = ev.wall;
      w.field = "health.impact_offset";
      sum.warnings.push_back(w);
    }
  }
  // Null-space speed.
  const double null_bound = s.health.null_speed.value_or(kDefaultNullSpeed);
  if (sum.max_null_speed > null_bound) {
    Warning w = warning(WarningCode::null_speed, "max |thetadot_h|", sum.max_null_speed, null_bound,
                        "the null-space speed reached " + fmt(sum.max_null_speed) + " rad/s (threshold " +
                            fmt(null_bound) + " rad/s, health.null_speed): the self-motion is not bounded");
    w.field = "health.null_speed";
    sum.warnings.push_back(w);
  }
  for (std::size_t wall = 0; wall < link_behind_wall_.size(); ++wall) {
    const Tally& t = link_behind_wall_[wall];
    if (t.periods == 0) continue;
    const std::string who = t.base ? "the arm's base is behind wall " + std::to_string(wall) + ": link 1 crosses it"
                                   : "link " + std::to_string(t.index + 1) + " crosses wall " + std::to_string(wall);
    Warning w = warning(WarningCode::link_crosses_wall, "depth behind the wall", t.worst, 0.0,
                        who + " at t = " + fmt(t.first_time) + " s (" + periods_text(t.periods) + ", up to " +
                            fmt(t.worst) + " m behind it); only the tip's impacts are modelled");
    w.time = t.first_time;
    w.link = t.index;
    w.wall = static_cast<int>(wall);
    w.periods = t.periods;
    sum.warnings.push_back(w);
  }
  // The torque QP kept the limits at the task's expense: no admissible
  // command tracks the path there.
  if (sum.task_over_limit_periods > 0) {
    Warning w = warning(WarningCode::task_over_limit, "periods with the task alone over tauL",
                        static_cast<double>(sum.task_over_limit_periods), 0.0,
                        "the task acceleration alone needed more than controller.torque_limit in " +
                            periods_text(sum.task_over_limit_periods) +
                            ": no admissible command had it, and the torque QP kept the limits and commanded the "
                            "admissible acceleration nearest to it (max |x_d - x| before the impact " +
                            fmt(sum.max_tracking_error) + " m)");
    w.periods = sum.task_over_limit_periods;
    w.field = "controller.torque_limit";
    sum.warnings.push_back(w);
  }
  // A QP solve stopped short (box_qp.hpp): its answer is feasible and
  // clipped to the limits, but maybe not the nearest admissible one.
  if (sum.qp_not_converged_periods > 0) {
    Warning w = warning(WarningCode::qp_not_converged, "periods with a QP solve stopped short",
                        static_cast<double>(sum.qp_not_converged_periods), 0.0,
                        "a QP solve stopped before its optimality conditions held in " +
                            periods_text(sum.qp_not_converged_periods) +
                            " (its iteration cap, a failed factorization or dependent constraints): the torque "
                            "commanded there is "
                            "admissible and clipped to controller.torque_limit, but may not be the nearest "
                            "admissible one to the command");
    w.periods = sum.qp_not_converged_periods;
    w.field = "controller.torque_qp";
    sum.warnings.push_back(w);
  }
  // Impacts over the arm's impact bounds, per bound: one warning naming the
  // worst joint and listing every joint over it.
  struct ImpactBound {
    const std::vector<Tally>* tallies;
    WarningCode code;
    const char* field;
    const char* quantity;
    const char* what;
  };
  for (const ImpactBound& b :
       {ImpactBound{&impact_speed_over_, WarningCode::impact_speed_limit, "impact_speed_limit",
                    "|thetadot+_i| / impact_speed_limit_i", "the joint speed just after an impact"},
        ImpactBound{&impulse_over_, WarningCode::impulse_limit, "impulse_limit", "|(J^T n F)_i| / impulse_limit_i",
                    "the impulsive joint torque"}}) {
    int worst = -1;
    std::string joints;
    for (std::size_t i = 0; i < b.tallies->size(); ++i) {
      const Tally& t = (*b.tallies)[i];
      if (t.periods == 0) continue;
      joints += (joints.empty() ? "" : ", ") + std::to_string(i + 1) + " (" + std::to_string(t.periods) +
                (t.periods == 1 ? " impact" : " impacts") + ", up to " + fmt(t.worst) + " x the bound)";
      if (worst < 0 || t.worst > (*b.tallies)[static_cast<std::size_t>(worst)].worst) worst = static_cast<int>(i);
    }
    if (worst < 0) continue;
    const Tally& t = (*b.tallies)[static_cast<std::size_t>(worst)];
    const std::string field = "arm.links[" + std::to_string(worst) + "]." + b.field;
    Warning w = warning(b.code, b.quantity, t.worst, 1.0,
                        std::string(b.what) + " exceeded arm.links[i]." + b.field + " at joint(s) " + joints +
                            "; first at t = " + fmt(t.first_time) + " s");
    w.joint = worst;
    w.time = t.first_time;
    w.field = field;
    sum.warnings.push_back(w);
  }
  for (std::size_t j = 0; j < joint_limit_.size(); ++j) {
    const Tally& t = joint_limit_[j];
    if (t.periods == 0) continue;
    const std::string field = "arm.links[" + std::to_string(j) + "].angle_limit_deg";
    Warning w = warning(WarningCode::joint_limit, "angle beyond the limit, rad", t.worst, 0.0,
                        "joint " + std::to_string(j + 1) + " went beyond " + field + " at t = " + fmt(t.first_time) +
                            " s (" + periods_text(t.periods) + ", up to " +
                            fmt(t.worst * 180.0 / 3.14159265358979323846) + " deg)");
    w.time = t.first_time;
    w.joint = static_cast<int>(j);
    w.periods = t.periods;
    w.field = field;
    sum.warnings.push_back(w);
  }
}

}  // namespace impactsim::core
