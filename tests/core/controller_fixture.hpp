// The controller evaluated once at a given state, for the controller's and
// the term kernels' tests.
#pragma once

#include <optional>
#include <random>

#include "impactsim/core/controller.hpp"

namespace impactsim::core::testing {

struct Evaluated {
  ArmData data;
  ControlOutput out;
};

inline Evaluated evaluate(const ArmModel& arm, const ControllerConfig& cfg, const JointVec& q,
                   const JointVec& qd, const TaskTarget& target,
                   std::optional<Vec2> normal = Vec2(-1, 0),
                   DynamicsPath path = DynamicsPath::fastest) {
  Evaluated e{ArmData(arm), {}};
  compute_all(arm, e.data, q, qd);
  Controller c(arm, cfg, normal, path);
  c.compute(e.data, qd, e.data.joints.col(arm.dof()), target, e.out);
  return e;
}

inline TaskTarget random_target(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-2, 2);
  TaskTarget t;
  t.x = Vec2(u(rng), u(rng));
  t.xdot = Vec2(u(rng), u(rng));
  t.xddot = Vec2(u(rng), u(rng));
  return t;
}

}  // namespace impactsim::core::testing
