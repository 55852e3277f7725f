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

struct Scenario;

class Controller {
 public:
  // `normal` is the wall normal that defines H; nullopt when there is no wall
  // (H = 0, no impact term). `path` as the plant's: for 2…7 joints the
  // controller runs at its compile-time size unless `generic` is asked for.
  // Both sum in the same order (ordered_product): the same output, bit for
  // bit without multiply-add contraction (controller_test).
  //
  // With the torque QP on, `readiness` (the impact wall, the control period
  // and ControllerConfig::impact_braking) adds the impact-ready
  // constraints: see impact_ready() below. Without it, or without any
  // Link::impact_speed_limit / impulse_limit, there are none.
  struct Readiness {
    Wall wall;
    double horizon = 0.0;  // s: the prediction is for the end of the period
  };
  Controller(const ArmModel& model, const ControllerConfig& config,
             std::optional<Vec2> normal, DynamicsPath path = DynamicsPath::fastest,
             std::optional<Readiness> readiness = std::nullopt);
  ~Controller();
  Controller(Controller&&) noexcept;
  Controller& operator=(Controller&&) noexcept;

  // Needs compute_all(model, data, θ, θ̇) first.
  void compute(const ArmData& data, const JointVec& theta_dot, const Vec2& tip,
               const TaskTarget& target, ControlOutput& out);
  // The same on a workspace and output of the controller's own size N
  // (size(); the simulator's loop at that size): nothing copied on the way
  // but, with the torque QP on, to and from the generic workspace the QPs
  // run on. The same output as compute() to the bit. Throws
  // std::logic_error for another N.
  template <int N>
  void compute_sized(const ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta_dot, const Vec2& tip,
                     const TaskTarget& target, ControlOutputT<N>& out);

  const ControllerConfig& config() const { return config_; }
  // The impulse floor's pose, for the floor term (none: the term is zero).
  void set_floor_pose(const JointVec& theta) { floor_pose_ = theta; }
  // Whether compute() fills ControlOutput::kappa_bound, eqs. 33-35 as
  // printed, which only reports (the bounded κ rule computes its own):
  // true unless set. The simulator turns it off in the periods that record
  // no sample at their start and computes the bound itself when one comes
  // after all (a stopped run's impact, a run's last period), from the same
  // inputs, to the same bits
  // (kappa_bound() with the period's M and N, ControlOutput::impact_direction
  // and θ̈m + θ̈h1): a summaries-only run skips it in most periods.
  void set_report_kappa_bound(bool report) { report_kappa_bound_ = report; }
  // ‖τL‖², the bound's right-hand side.
  double torque_limit_sq() const { return torque_limit_sq_; }
  // True when it runs at a compile-time size.
  bool fixed_size() const { return size_ != Eigen::Dynamic; }
  // That size (the arm's joint count), or Eigen::Dynamic on the generic path.
  int size() const { return size_; }

  // What one period's algorithm needs besides the workspace.
  struct Context {
    const ArmModel& model;
    const ControllerConfig& config;
    const std::optional<Vec2>& normal;
    double torque_limit_sq;
    const JointVec* floor_pose;
    bool report_kappa_bound;
  };
  // eqs. 29-37 and τ = M θ̈d + N at one size (controller.cpp).
  class Sized;

 private:
  // After the sized part, on the generic workspace: the torque QP (if on)
  // and its impact-ready constraints, the limits counted, saturation (if on).
  void finish_torque(const ArmData& data, const JointVec& theta_dot, ControlOutput& out);
  // The impact-ready constraints (issue 16, part 3, after Wang & Kheddar):
  // at every period in which the tip approaches the impact wall, the impact
  // predicted at the end of the period (θ̇' = θ̇ + h θ̈, Walker's model at the
  // current pose) must keep the impulsive joint torques |(Jᵀn F)_i| within
  // Link::impulse_limit and the joint speeds just after, |θ̇⁺_i|, within
  // Link::impact_speed_limit, each bound widened by what braking at
  // a_b = ControllerConfig::impact_braking over the gap left, d, could still
  // take off: F ≤ √(F_max² + c²·2a_b·d) with F = c·vn (c = (1+e)/H), and
  // |θ̇⁺_i| ≤ √(s_i² + (c·y_i)²·2a_b·d) (y = M⁻¹Jᵀn). At the wall (d = 0)
  // they are the bounds themselves; far from it they do not bind, so the
  // arm is slowed only as the wall nears. All are linear in θ̈. If the
  // torque QP's command breaks one, the QP
  //   min ½(θ̈ − θ̈0)ᵀ(w JᵀJ + I)(θ̈ − θ̈0) + ½ρ‖σ‖²
  //   s.t. −τL ≤ M θ̈ + N ≤ τL, (each bound's row)/bound ≤ 1 + σ, σ ≥ 0
  // gives the admissible acceleration nearest to the command θ̈0 (the task
  // weighted w) that keeps them, or, where none does (the state already too
  // fast), breaks them least (ρ = kReadinessWeight²): the task yields, the
  // torque limits never do.
  void impact_ready(const ArmData& data, const JointVec& theta_dot, ControlOutput& out);
  // The torque QP: τ within ±τL nearest to the command (ControllerConfig::torque_qp).
  void torque_qp(const ArmData& data, ControlOutput& out);
  void null_space_basis(const ArmData& data);
  // The box QP into out.tau; whether it converged (box_qp.hpp).
  bool box_qp(const ArmData& data, ControlOutput& out);

  const ArmModel* model_;
  ControllerConfig config_;
  std::optional<Vec2> normal_;
  double torque_limit_sq_;
  std::optional<JointVec> floor_pose_;
  bool report_kappa_bound_ = true;
  // Impact readiness (none unless the torque QP is on and some bound is
  // finite); the bounds per joint, +inf for none; the speed rows only for
  // arms of up to kReadinessSpeedJoints joints (the QP's fixed capacity).
  std::optional<Readiness> readiness_;
  JointVec speed_bound_, impulse_bound_;
  bool speed_rows_ = false;
  std::unique_ptr<Sized> sized_;
  int size_ = Eigen::Dynamic;
  // compute_sized's generic copies for the QPs (a fixed size with the torque QP on).
  std::unique_ptr<ArmData> qp_data_;
  std::unique_ptr<ControlOutput> qp_out_;
  // Scratch of the torque QP.
  JointMat qp_inverse_mass_, qp_metric_, qp_basis_;
  JointVec qp_tau_, qp_target_, qp_z_, qp_start_;
  ConstraintMat qp_constraints_, ready_rows_;
  ConstraintVec qp_bounds_, ready_bounds_;
  Eigen::HouseholderQR<JointTaskMat> qp_qr_;
};

// The relative weight of the impact-ready constraints' slack (see
// Controller::impact_ready), √ρ: a slack of 1e-5 of a bound costs as much as
// 1 m/s² off the task's tip acceleration (weighted w = kQpTaskWeight).
inline constexpr double kReadinessWeight = 1.0e8;
// Up to this many joints the impact-ready QP has room for the joint-speed
// rows (2 per joint) besides the torque rows and the impulse row; arms of
// 11…31 joints keep only the impulsive-torque bound, and 32-joint arms have
// no impact-ready constraints (box_qp.hpp's capacity): their bounds are only
// counted and warned about.
inline constexpr int kReadinessSpeedJoints = 10;

// The controller a scenario's run uses: its config, the impact wall's
// normal, the impulse floor's pose (when the floor term is on), the
// impact-ready constraints (when the torque QP is on). The one place that
// builds it, so that simulate and eval (evaluate_state) run the same one.
Controller scenario_controller(const Scenario& scenario, DynamicsPath path = DynamicsPath::fastest);

}  // namespace impactsim::core
