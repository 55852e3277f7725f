#include "impactsim/core/warning.hpp"

namespace impactsim::core {

std::string_view to_string(WarningCode code) {
  switch (code) {
    case WarningCode::tracking_error: return "tracking_error";
    case WarningCode::torque_limit: return "torque_limit";
    case WarningCode::kappa_over_bound: return "kappa_over_bound";
    case WarningCode::impact_off_plan: return "impact_off_plan";
    case WarningCode::null_speed: return "null_speed";
    case WarningCode::link_crosses_wall: return "link_crosses_wall";
    case WarningCode::joint_limit: return "joint_limit";
    case WarningCode::path_outside_workspace: return "path_outside_workspace";
    case WarningCode::angle_in_degrees: return "angle_in_degrees";
    case WarningCode::impact_speed_limit: return "impact_speed_limit";
    case WarningCode::impulse_limit: return "impulse_limit";
    case WarningCode::task_over_limit: return "task_over_limit";
    case WarningCode::qp_not_converged: return "qp_not_converged";
  }
  return "?";
}

}  // namespace impactsim::core
