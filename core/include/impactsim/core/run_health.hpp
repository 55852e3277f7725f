// Run health: what a run's end reason does not say. A monitor the simulator
// feeds every control period (links behind walls, joints beyond their
// limits, torque over the limit per joint) and the assessment of the finished
// run against its thresholds (tracking error, κ over its bound, the impact
// away from the planned contact, null-space speed); and what can be
// predicted from the scenario alone (a path beyond the arm's reach).
#pragma once

#include <cstdint>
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

// Where the planned path first meets a wall, when, and the planned target
// (x_d, ẋ_d, ẍ_d) there.
struct PlannedContact {
  double time = 0.0;
  TaskTarget target;
};
// The planned path x_d(t) sampled once, at kPathSamples + 1 instants of
// [0, duration]: every planned-path figure of a run's health and of its
// impulse floor comes from one of these (a run computes it once).
struct PlannedPath {
  double length = 0.0;        // m, the sampled polyline's
  double farthest = 0.0;      // m from the base, at the farthest sample
  double farthest_time = 0.0;
  Vec2 farthest_point = Vec2::Zero();
  // Per wall: where the path first meets it (it starts in front of it), if it does.
  std::vector<std::optional<PlannedContact>> contacts;
};
// Cached (the last 64 distinct trajectories, starts, durations and walls:
// a sweep over anything else plans once); plan_path_uncached computes it,
// the same bits.
PlannedPath plan_path(const Scenario& scenario);
PlannedPath plan_path_uncached(const Scenario& scenario);
// plan_path's lookups that found their plan cached, since the start (for
// the tests: a hit and an equal recomputation look alike otherwise).
std::uint64_t plan_path_cache_hits();

// Warnings the scenario predicts before any step: the planned path beyond
// the arm's reach (the farthest point and the reach named).
std::vector<Warning> predicted_warnings(const Scenario& scenario);
std::vector<Warning> predicted_warnings(const Scenario& scenario, const PlannedPath& plan);

class RunMonitor {
 public:
  RunMonitor() = default;
  // `torque_limit`: τL per joint as the controller uses it (defaults
  // applied); `plan`: the scenario's (plan_path), kept. `scenario` must
  // outlive the monitor.
  RunMonitor(const Scenario& scenario, const JointVec& torque_limit, PlannedPath plan);
  const PlannedPath& plan() const { return plan_; }
  // One control period at its start: the actual state (data after
  // compute_all), its command, and whether the tip has hit a wall already.
  // At the simulator's size N (run_health.cpp compiles every size).
  template <int N>
  void observe(const ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta, const ControlOutputT<N>& out,
               double t, bool after_impact);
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
  PlannedPath plan_;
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
