// Run health: what a run's end reason does not say. A monitor the simulator
// feeds every control period (links behind walls, joints beyond their
// limits, torque over the limit per joint) and the assessment of the finished
// run against its thresholds (tracking error, κ over its bound, the impact
// away from the planned contact, null-space speed); and what can be
// predicted from the scenario alone (a path beyond the arm's reach).
#pragma once

#include <optional>
#include <vector>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/control_output.hpp"
#include "impactsim/core/result.hpp"
#include "impactsim/core/scenario.hpp"

namespace impactsim::core {

// Defaults of HealthThresholds, relative to the planned path's length L.
inline constexpr double kTrackingErrorFraction = 0.02;  // of L, at least kMinTrackingError
inline constexpr double kMinTrackingError = 1.0e-3;     // m
inline constexpr double kImpactOffsetFraction = 0.05;   // of L, at least kMinImpactOffset
inline constexpr double kMinImpactOffset = 1.0e-2;      // m
inline constexpr double kDefaultNullSpeed = 20.0;       // rad/s

// Length of the planned path x_d(t) over [0, duration], m.
double planned_path_length(const Scenario& scenario);
// Where the planned path first meets `wall` (it starts in front of it), if it does.
std::optional<Vec2> planned_contact(const Scenario& scenario, int wall);
// The same with when, and the planned target (x_d, ẋ_d, ẍ_d) there.
struct PlannedContact {
  double time = 0.0;
  TaskTarget target;
};
std::optional<PlannedContact> planned_contact_target(const Scenario& scenario, int wall);
// Warnings the scenario predicts before any step: the planned path beyond
// the arm's reach (the farthest point and the reach named).
std::vector<Warning> predicted_warnings(const Scenario& scenario);

class RunMonitor {
 public:
  RunMonitor() = default;
  // `torque_limit`: τL per joint as the controller uses it (defaults applied).
  RunMonitor(const Scenario& scenario, const JointVec& torque_limit);
  // One control period at its start: the actual state (data after
  // compute_all), its command, and whether the tip has hit a wall already.
  void observe(const ArmData& data, const JointVec& theta, const ControlOutput& out, double t,
               bool after_impact);
  // One impact's jump metrics against the arm's impact bounds
  // (Link::impact_speed_limit, Link::impulse_limit). True if some joint is
  // over one.
  bool observe_impact(const ImpactEvent& event);
  // The finished run's warnings, appended to summary.warnings.
  void assess(Summary& summary) const;

 private:
  struct Tally {
    std::int64_t periods = 0;
    double first_time = 0.0, worst = 0.0;
    int index = -1;  // joint or link of the worst
    int wall = -1;
    bool base = false;  // the point behind the wall is the base
  };
  const Scenario* scenario_ = nullptr;
  JointVec torque_limit_;
  std::vector<Tally> link_behind_wall_;  // per wall
  std::vector<Tally> joint_limit_;       // per joint
  std::vector<std::int64_t> torque_over_;  // periods per joint, before the first impact
  std::vector<double> torque_worst_;       // worst |τ_i| / τL_i
  double first_torque_time_ = -1.0;
  // Per joint: impacts over the bound, the worst ratio to it, the first time.
  std::vector<Tally> impact_speed_over_, impulse_over_;
};

}  // namespace impactsim::core
