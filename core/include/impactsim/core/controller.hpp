// The paper's controller (Section 4 of Chung et al., eqs. 29-41): redundancy
// resolved at the torque level as a minimum-norm acceleration plus null-space
// ("homogeneous") accelerations, each switched by the stability condition
// θ̇h·θ̈h ≤ 0. The terms are the list of null_space_terms.hpp, computed by
// the kernels of term_kernels.hpp.
#pragma once

#include <memory>
#include <optional>

#include <Eigen/QR>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/box_qp.hpp"
#include "impactsim/core/control_output.hpp"
#include "impactsim/core/controller_config.hpp"
#include "impactsim/core/impact.hpp"
#include "impactsim/core/plant.hpp"
#include "impactsim/core/trajectory.hpp"

namespace impactsim::core {

class Controller {
 public:
  // `normal` is the wall normal that defines H; nullopt when there is no wall
  // (H = 0, no impact term). `path` as the plant's: for 2…7 joints the
  // controller runs at its compile-time size unless `generic` is asked for.
  // Both sum in the same order (ordered_product): the same output, bit for
  // bit without multiply-add contraction (controller_test).
  Controller(const ArmModel& model, const ControllerConfig& config,
             std::optional<Vec2> normal, DynamicsPath path = DynamicsPath::fastest);
  ~Controller();
  Controller(Controller&&) noexcept;
  Controller& operator=(Controller&&) noexcept;

  // Needs compute_all(model, data, θ, θ̇) first.
  void compute(const ArmData& data, const JointVec& theta_dot, const Vec2& tip,
               const TaskTarget& target, ControlOutput& out);

  const ControllerConfig& config() const { return config_; }
  // The impulse floor's pose, for the floor term (none: the term is zero).
  void set_floor_pose(const JointVec& theta) { floor_pose_ = theta; }
  // True when it runs at a compile-time size.
  bool fixed_size() const;

  // What one period's algorithm needs besides the workspace.
  struct Context {
    const ArmModel& model;
    const ControllerConfig& config;
    const std::optional<Vec2>& normal;
    double torque_limit_sq;
    const JointVec* floor_pose;
  };
  // eqs. 29-37 and τ = M θ̈d + N at one size (controller.cpp).
  class Sized;

 private:
  // After the sized part, on the generic workspace: the torque QP (if on),
  // the limits counted, saturation (if on).
  void finish_torque(const ArmData& data, ControlOutput& out);
  // The torque QP: τ within ±τL nearest to the command (ControllerConfig::torque_qp).
  void torque_qp(const ArmData& data, ControlOutput& out);
  void null_space_basis(const ArmData& data);
  void box_qp(const ArmData& data, ControlOutput& out);

  const ArmModel* model_;
  ControllerConfig config_;
  std::optional<Vec2> normal_;
  double torque_limit_sq_;
  std::optional<JointVec> floor_pose_;
  std::unique_ptr<Sized> sized_;
  // Scratch of the torque QP.
  JointMat qp_inverse_mass_, qp_metric_, qp_basis_;
  JointVec qp_tau_, qp_target_, qp_z_, qp_start_;
  ConstraintMat qp_constraints_;
  ConstraintVec qp_bounds_;
  Eigen::HouseholderQR<JointTaskMat> qp_qr_;
};

}  // namespace impactsim::core
