// The paper's controller (Section 4 of Chung et al., eqs. 29-41): redundancy
// resolved at the torque level as a minimum-norm acceleration plus null-space
// ("homogeneous") accelerations, each switched by the stability condition
// θ̇h·θ̈h ≤ 0. The terms are the list of null_space_terms.hpp, computed by
// the kernels of term_kernels.hpp.
#pragma once

#include <optional>

#include <Eigen/QR>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/box_qp.hpp"
#include "impactsim/core/control_output.hpp"
#include "impactsim/core/controller_config.hpp"
#include "impactsim/core/impact.hpp"
#include "impactsim/core/trajectory.hpp"

namespace impactsim::core {

class Controller {
 public:
  // `normal` is the wall normal that defines H; nullopt when there is no wall
  // (H = 0, no impact term).
  Controller(const ArmModel& model, const ControllerConfig& config,
             std::optional<Vec2> normal);

  // Needs compute_all(model, data, θ, θ̇) first.
  void compute(const ArmData& data, const JointVec& theta_dot, const Vec2& tip,
               const TaskTarget& target, ControlOutput& out);

  const ControllerConfig& config() const { return config_; }
  // The impulse floor's pose, for the floor term (none: the term is zero).
  void set_floor_pose(const JointVec& theta) { floor_pose_ = theta; }

 private:
  void generalized_inverse(const ArmData& data);
  void add_terms(const ArmData& data, ControlOutput& out);
  void torque(const ArmData& data, ControlOutput& out);
  // The torque QP: τ within ±τL nearest to the command (ControllerConfig::torque_qp).
  void torque_qp(const ArmData& data, ControlOutput& out);
  void null_space_basis(const ArmData& data);
  void box_qp(const ArmData& data, ControlOutput& out);

  const ArmModel* model_;
  ControllerConfig config_;
  std::optional<Vec2> normal_;
  double torque_limit_sq_;
  ImpactModel impact_;
  JointTaskMat inverse_;  // generalized inverse of J
  JointMat projector_;    // I − J⁺J
  std::optional<JointVec> floor_pose_;
  // Scratch of the torque QP.
  JointMat qp_inverse_mass_, qp_metric_, qp_basis_;
  JointVec qp_tau_, qp_target_, qp_z_, qp_start_;
  ConstraintMat qp_constraints_;
  ConstraintVec qp_bounds_;
  Eigen::HouseholderQR<JointTaskMat> qp_qr_;
};

}  // namespace impactsim::core
