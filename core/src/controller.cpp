#include "impactsim/core/controller.hpp"

#include <cmath>

#include <Eigen/LU>

#include "impactsim/core/box_qp.hpp"
#include "impactsim/core/term_kernels.hpp"

namespace impactsim::core {

Controller::Controller(const ArmModel& model, const ControllerConfig& config,
                       std::optional<Vec2> normal)
    : model_(&model), config_(config), normal_(normal) {
  const int n = model.dof();
  if (config_.torque_limit.size() != n) config_.torque_limit = JointVec::Constant(n, kDefaultTorqueLimit);
  torque_limit_sq_ = config_.torque_limit.squaredNorm();
  impact_.grad_h = JointVec::Zero(n);
  impact_.inv_inertia_normal = JointVec::Zero(n);
  inverse_ = JointTaskMat::Zero(n, 2);
  projector_ = JointMat::Zero(n, n);
}

// J_W⁺ = W⁻¹Jᵀ(JW⁻¹Jᵀ)⁻¹ and the null-space projector I − J_W⁺J.
void Controller::generalized_inverse(const ArmData& data) {
  const int n = data.n;
  const TaskJointMat& J = data.jacobian;
  if (config_.inverse == GeneralizedInverse::pseudoinverse) {
    const Mat2 jjt = J * J.transpose();
    inverse_.noalias() = J.transpose() * jjt.inverse();
  } else {
    JointTaskMat weighted = J.transpose();
    data.mass_factor.solve_in_place(weighted);  // M⁻¹Jᵀ
    data.mass_factor.solve_in_place(weighted);  // M⁻²Jᵀ
    const Mat2 jwj = J * weighted;
    inverse_.noalias() = weighted * jwj.inverse();
  }
  if (model_->redundant()) {
    projector_.setIdentity(n, n);
    projector_.noalias() -= inverse_.lazyProduct(J);
  } else {
    projector_.setZero(n, n);  // n = 2: no null space
  }
}

// Every term of the list, in evaluation order, each added by its mode and
// switching rule (eqs. 38-40); then eq. 37 sums θ̈m and the added terms in
// list order.
void Controller::add_terms(const ArmData& data, ControlOutput& out) {
  // Without redundancy every term is identically zero: never "added".
  const bool redundant = model_->redundant();
  JointVec committed = out.thdd_min_norm;
  out.added = 0;
  for (const TermStep& step : kEvaluationOrder) {
    const TermInputs in{*model_, data, config_, projector_, normal_, torque_limit_sq_, committed,
                        floor_pose_ ? &*floor_pose_ : nullptr};
    JointVec& acc = out.term_acceleration[step.term];
    const bool can_add = step.kernel(in, out, acc);
    out.switch_product[step.term] = out.thetadot_null.dot(acc);
    if (redundant && can_add &&
        switched_on(config_.term_mode[step.term], out.switch_product[step.term])) {
      out.added |= term_bit(step.term);
      committed += acc;
    }
  }
  // eq. 37
  out.thdd_command = out.thdd_min_norm;
  for (const TermInfo& t : kTerms)
    if (contains(out.added, t.term)) out.thdd_command += out.term_acceleration[t.term];
}

// The torque QP, with the task first:
// - the command a_d within ±τL: a_d itself;
// - else, if the task alone (θ̈m) fits: a = θ̈m + Z z, Z an orthonormal basis
//   of the null space of J, with z the projection of Zᵀ(a_d − θ̈m) onto
//   {z : −τL ≤ M(θ̈m + Z z) + N ≤ τL} (z = 0 is in it): the null-space
//   motion nearest to the one asked for that the limits allow;
// - else the task cannot be kept: the box QP in τ = M a + N,
//   min ½(τ − τm)ᵀ M⁻¹(w JᵀJ + I)M⁻¹(τ − τm) over ±τL, the admissible torque
//   whose acceleration is nearest to θ̈m, the task weighted w = kQpTaskWeight.
// Then τ is clipped to ±τL (round-off) and θ̈d = M⁻¹(τ − N), the
// acceleration the plant will have.
// Z: an orthonormal basis of J's null space, the last n − 2 columns of Q in
// Jᵀ = QR (into the right columns of qp_basis_).
void Controller::null_space_basis(const ArmData& data) {
  qp_basis_.setIdentity(data.n, data.n);
  qp_qr_.compute(data.jacobian.transpose());
  qp_qr_.householderQ().applyThisOnTheLeft(qp_basis_);
}

// The box QP in τ: min ½(τ − τm)ᵀ M⁻¹(w JᵀJ + I)M⁻¹(τ − τm) over ±τL (τm in
// qp_tau_), into out.tau.
void Controller::box_qp(const ArmData& data, ControlOutput& out) {
  const int n = data.n;
  qp_inverse_mass_.setIdentity(n, n);
  for (int c = 0; c < n; ++c) {  // M⁻¹, column by column
    qp_z_ = qp_inverse_mass_.col(c);
    data.mass_factor.solve_in_place(qp_z_);
    qp_inverse_mass_.col(c) = qp_z_;
  }
  qp_metric_.noalias() = kQpTaskWeight * data.jacobian.transpose() * data.jacobian;
  qp_metric_.diagonal().array() += 1.0;
  qp_basis_.noalias() = qp_inverse_mass_ * qp_metric_;
  qp_metric_.noalias() = qp_basis_ * qp_inverse_mass_;
  const JointVec task_torque = qp_tau_;
  solve_box_qp(qp_metric_, task_torque, -config_.torque_limit, config_.torque_limit, out.tau);
}

void Controller::torque_qp(const ArmData& data, ControlOutput& out) {
  const int n = data.n;
  const JointVec& limit = config_.torque_limit;
  auto within = [&](const JointVec& tau) {
    for (int i = 0; i < n; ++i)
      if (!(std::abs(tau[i]) <= limit[i])) return false;
    return true;
  };
  out.task_over_limit = false;
  if (within(out.tau)) return;
  qp_tau_.noalias() = data.mass.lazyProduct(out.thdd_min_norm);
  qp_tau_ += data.bias;  // τm
  const TaskJointMat& J = data.jacobian;
  const int m = n - 2;
  bool task_fits = within(qp_tau_);
  if (!task_fits) {
    // τm over a limit: the box QP's torque nearest to the task's. If its
    // acceleration, moved back onto the task exactly (its null-space part
    // kept), is within the limits (to round-off), the task does fit after
    // all, with null-space motion: start the projection from there.
    box_qp(data, out);
    if (model_->redundant()) {
      null_space_basis(data);
      qp_z_ = out.tau - data.bias;
      data.mass_factor.solve_in_place(qp_z_);  // a*
      qp_target_.noalias() = qp_basis_.rightCols(m).transpose() * (qp_z_ - out.thdd_min_norm);
      qp_z_ = out.thdd_min_norm;
      qp_z_.noalias() += qp_basis_.rightCols(m) * qp_target_;
      JointVec tau = data.mass * qp_z_ + data.bias;
      task_fits = true;
      for (int i = 0; i < n; ++i) task_fits = task_fits && std::abs(tau[i]) <= limit[i] * (1.0 + 1e-9);
      if (task_fits) qp_start_ = qp_target_;  // z of the task-exact start
    }
  } else if (model_->redundant()) {
    null_space_basis(data);
    qp_start_.setZero(m);
  }
  if (task_fits && model_->redundant()) {
    qp_constraints_.resize(2 * n, m);
    qp_bounds_.resize(2 * n);
    qp_constraints_.topRows(n).noalias() = data.mass * qp_basis_.rightCols(m);
    qp_constraints_.bottomRows(n) = -qp_constraints_.topRows(n);
    // The constraints on z around θ̈m: −τL ≤ τm + M Z z ≤ τL.
    qp_tau_.noalias() = data.mass.lazyProduct(out.thdd_min_norm);
    qp_tau_ += data.bias;
    qp_bounds_.head(n) = limit - qp_tau_;
    qp_bounds_.tail(n) = limit + qp_tau_;
    qp_target_.noalias() = qp_basis_.rightCols(m).transpose() * (out.thdd_command - out.thdd_min_norm);
    qp_z_ = qp_start_;
    project_onto_polytope(qp_constraints_, qp_bounds_, qp_target_, qp_z_);
    out.thdd_command = out.thdd_min_norm;
    out.thdd_command.noalias() += qp_basis_.rightCols(m) * qp_z_;
    out.tau.noalias() = data.mass.lazyProduct(out.thdd_command);
    out.tau += data.bias;
  }
  out.tau = out.tau.cwiseMax(-limit).cwiseMin(limit);
  out.thdd_command = out.tau - data.bias;
  data.mass_factor.solve_in_place(out.thdd_command);
  // The task given up: only where the admissible torque's task acceleration
  // measurably differs from θ̈m's (τm over a limit alone does not mean that:
  // null-space motion may bring it back within).
  const Vec2 wanted = J * out.thdd_min_norm, got = J * out.thdd_command;
  out.task_over_limit = (got - wanted).norm() > 1e-6 * (1.0 + wanted.norm());
}

// eq. 4: τ = M θ̈d + N, the torque QP or saturation if asked for, and the limits.
void Controller::torque(const ArmData& data, ControlOutput& out) {
  out.tau.noalias() = data.mass.lazyProduct(out.thdd_command);
  out.tau += data.bias;
  out.task_over_limit = false;
  if (config_.torque_qp) torque_qp(data, out);
  out.joints_over_limit = 0;
  for (int i = 0; i < data.n; ++i) {
    if (std::abs(out.tau[i]) > config_.torque_limit[i]) ++out.joints_over_limit;
  }
  out.exceeds_norm_limit = out.tau.squaredNorm() > torque_limit_sq_;
  if (config_.saturate) {
    out.tau = out.tau.cwiseMax(-config_.torque_limit).cwiseMin(config_.torque_limit);
  }
  out.tau_norm = out.tau.norm();
}

void Controller::compute(const ArmData& data, const JointVec& theta_dot, const Vec2& tip,
                         const TaskTarget& target, ControlOutput& out) {
  const int n = data.n;
  const TaskJointMat& J = data.jacobian;
  out.sigma_min = jacobian_sigma_min(J);
  generalized_inverse(data);

  // eq. 29: θ̈m = J⁺(ẍd + Kv ė + Kp e − J̇θ̇)
  out.tracking_error = target.x - tip;
  const Vec2 error_rate = target.xdot - J * theta_dot;
  const Vec2 task_acc = target.xddot + config_.kv.cwiseProduct(error_rate) +
                        config_.kp.cwiseProduct(out.tracking_error) - data.jdot_qdot;
  out.thdd_min_norm.noalias() = inverse_ * task_acc;

  // eq. 28 and ∇H, reported whatever terms are on.
  if (normal_) {
    impact_model(*model_, data, *normal_, impact_);
    out.h = impact_.h;
    out.grad_h = impact_.grad_h;
  } else {
    out.h = 0.0;
    out.grad_h.setZero(n);
  }

  // eq. 41
  out.thetadot_null.noalias() = projector_.lazyProduct(theta_dot);

  add_terms(data, out);
  torque(data, out);
}

}  // namespace impactsim::core
