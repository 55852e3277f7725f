// A run-health warning.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace impactsim::core {

// Run health: something about a run that its end reason does not say (the
// run went on; its numbers may not mean what they seem). The codes mirror
// v1::WarningCode.
enum class WarningCode {
  tracking_error,          // max ‖x_d − x‖ before the first impact over its threshold
  torque_limit,            // periods with some |τ_i| > τL_i
  kappa_over_bound,        // fixed κ above κmax (eq. 35) at t = 0
  impact_off_plan,         // first impact away from where the planned path meets the wall
  null_speed,              // max ‖θ̇h‖ before the first impact over its threshold
  link_crosses_wall,       // a point of the arm other than the tip behind a wall
  joint_limit,             // a joint beyond its angle limit
  path_outside_workspace,  // the planned path leaves the arm's reach
  angle_in_degrees,        // a radians field holds an angle beyond 2π
  impact_speed_limit,      // an impact left some |θ̇⁺_i| over arm.links[i].impact_speed_limit
  impulse_limit,           // an impact's |(Jᵀn F)_i| over arm.links[i].impulse_limit
  task_over_limit,         // the torque QP gave up tracking: the task alone was over τL
  qp_not_converged,        // a QP solve stopped before its optimality conditions held
};
std::string_view to_string(WarningCode code);

struct Warning {
  WarningCode code = WarningCode::tracking_error;
  std::string quantity;   // what was measured
  double value = 0.0;     // its worst value
  double threshold = 0.0; // the bound it is over
  std::optional<double> time;  // s, first time it held
  int joint = -1, link = -1, wall = -1;  // -1: not tied to one
  std::int64_t periods = 0;   // control periods in which it held (0: not counted)
  std::string field;          // the scenario field it concerns, if one does
  std::string message;        // complete, human-readable
};

}  // namespace impactsim::core
