// What a run produces: its summary, its samples and its impacts.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "impactsim/core/impulse_floor.hpp"
#include "impactsim/core/null_space_terms.hpp"
#include "impactsim/core/sample_table.hpp"
#include "impactsim/core/types.hpp"
#include "impactsim/core/warning.hpp"

namespace impactsim::core {

enum class EndReason {
  impact,             // first impact with on_impact = stop
  duration,           // the scenario's duration was reached
  sustained_contact,  // on_impact = rebound and the tip stayed on a wall
  cancelled,          // the observer asked to stop
  failed,             // numerically bad or invalid; see Summary::failure
};
std::string_view to_string(EndReason reason);

struct Failure {
  // diverged: the integrated state is finite but no longer physical (the
  // tip "hits" a wall it is not on, or while moving away from it).
  enum class Kind { invalid_scenario, non_finite, singular, diverged };
  Kind kind = Kind::non_finite;
  std::string quantity;  // e.g. "theta", "tau", "sigma_min(J)"
  int joint = -1;        // -1 when not tied to one joint
  std::int64_t step = 0;
  double time = 0.0;
  std::string message;   // complete, human-readable
};
std::string_view to_string(Failure::Kind kind);

struct ImpactEvent {
  int wall = 0;
  std::int64_t step = 0;  // control period in which it happened
  double time = 0.0;      // located inside the period by root finding
  JointVec theta;
  JointVec theta_dot;      // just before
  JointVec delta_theta_dot;  // eq. 20
  JointVec theta_dot_after;  // θ̇⁺ = θ̇ + Δθ̇, just after
  JointVec joint_impulse;    // impulsive joint torque Jᵀn F, N·m·s
  Vec2 x = Vec2::Zero();
  Vec2 xdot = Vec2::Zero();  // just before
  double h = 0.0;            // eq. 28
  double impulse = 0.0;      // eq. 27, N·s
  double effective_mass = 0.0;  // 1/H, kg
};

// Control periods per set of terms added (the "branches" of Section 4):
// periods[s] counts the periods whose added set was s.
struct BranchHistogram {
  std::array<std::int64_t, kTermSetCount> periods{};
  // Periods in which `term` was added, whatever else was.
  std::int64_t with(Term term) const {
    std::int64_t total = 0;
    for (std::size_t set = 0; set < kTermSetCount; ++set)
      if (contains(static_cast<TermSet>(set), term)) total += periods[set];
    return total;
  }
};

struct Summary {
  EndReason end_reason = EndReason::duration;
  std::optional<Failure> failure;
  bool redundant = true;
  std::string note;           // e.g. that the arm is not redundant
  std::int64_t steps = 0;     // control periods computed
  double end_time = 0.0;
  int impact_count = 0;
  std::optional<ImpactEvent> first_impact;
  JointVec peak_abs_tau;      // per joint, before the first impact
  double peak_tau_norm = 0.0; // before the first impact
  double torque_limit_norm = 0.0;  // ‖τL‖
  // Before the first impact (the whole run if there is none), as the peaks.
  std::int64_t norm_limit_exceedances = 0;   // periods with ‖τ‖ > ‖τL‖
  std::int64_t joint_limit_exceedances = 0;  // periods with some |τ_i| > τL_i
  double max_tracking_error = 0.0;           // max ‖x_d − x‖ before the first impact, m
  double max_null_speed = 0.0;               // max ‖θ̇h‖ before the first impact, rad/s
  // After the first impact (rebound runs): the same torque statistics, so
  // that each window is one documented interval.
  JointVec peak_abs_tau_after_impact;
  std::int64_t joint_limit_exceedances_after_impact = 0;
  // Periods (the whole run) in which the torque QP found the task
  // acceleration alone over a limit and kept the limit instead of the task.
  std::int64_t task_over_limit_periods = 0;
  // Periods (the whole run) in which a QP solve stopped before its
  // optimality conditions held (ControlOutput::qp_not_converged): the
  // period start's, or in per_stage mode any RK4 stage's.
  std::int64_t qp_not_converged_periods = 0;
  std::vector<Warning> warnings;             // run health (run_health.hpp)
  BranchHistogram branches;
  // Jump metrics over every impact (after Wang & Kheddar), per joint: the
  // largest |Δθ̇_i|, |θ̇⁺_i| and |(Jᵀn F)_i|; empty without an impact.
  JointVec peak_abs_delta_theta_dot;
  JointVec peak_abs_theta_dot_after;
  JointVec peak_abs_joint_impulse;
  // Impacts in which some joint went over its impact_speed_limit or
  // impulse_limit.
  std::int64_t impact_limit_exceedances = 0;
  // The impulse floor of the scenario's planned path (impulse_floor.hpp);
  // unset when the planned path meets no wall within the arm's reach.
  std::optional<ImpulseFloor> impulse_floor;
  std::optional<double> kappa_max_initial;   // κmax at t = 0
};

struct Result {
  Summary summary;
  SampleTable samples;
  std::vector<ImpactEvent> impacts;
};

}  // namespace impactsim::core
