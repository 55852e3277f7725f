#include "impactsim/core/evaluate_state.hpp"

#include "impactsim/core/controller.hpp"
#include "impactsim/core/validation.hpp"

namespace impactsim::core {

std::optional<StateEvaluation> evaluate_state(const Scenario& scenario, const StateQuery& query) {
  const ArmModel& model = scenario.arm;
  const int n = model.dof();
  if (!validate(scenario).empty() || query.theta.size() != n ||
      (query.theta_dot.size() != 0 && query.theta_dot.size() != n))
    return std::nullopt;
  ArmData data(model);
  const JointVec theta_dot = query.theta_dot.size() == n ? query.theta_dot : JointVec::Zero(n);
  compute_all(model, data, query.theta, theta_dot);
  // The run's controller, floor pose and impact readiness included.
  Controller controller = scenario_controller(scenario);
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
