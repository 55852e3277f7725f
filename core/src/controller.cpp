#include "impactsim/core/controller.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/LU>

namespace impactsim::core {

namespace {
// |∂H/∂θ_i| ≤ this · H (per radian) counts as a stationary point of H.
constexpr double kStationaryGradient = 1e-12;
}  // namespace

void apply_preset(Preset preset, ControllerConfig& config) {
  switch (preset) {
    case Preset::min_norm:
      config.torque_term = TermMode::off;
      config.impact_term = TermMode::off;
      break;
    case Preset::baseline:
      config.torque_term = TermMode::switched;
      config.impact_term = TermMode::off;
      break;
    case Preset::proposed:
      config.torque_term = TermMode::switched;
      config.impact_term = TermMode::switched;
      break;
    case Preset::robust:
      config.torque_term = TermMode::switched;
      config.impact_term = TermMode::always;
      config.kappa_mode = KappaMode::bounded;
      config.kappa_fraction = 0.5;
      config.null_damping = 50.0;
      config.hold_prediction = true;
      break;
  }
}

std::string_view to_string(Preset preset) {
  switch (preset) {
    case Preset::min_norm: return "min_norm";
    case Preset::baseline: return "baseline";
    case Preset::proposed: return "proposed";
    case Preset::robust: return "robust";
  }
  return "?";
}

std::string_view to_string(TermMode mode) {
  switch (mode) {
    case TermMode::off: return "off";
    case TermMode::switched: return "switched";
    case TermMode::always: return "always";
  }
  return "?";
}

KappaBound kappa_bound(const JointMat& mass, const JointVec& bias, const JointVec& direction,
                       const JointVec& base_acceleration, double torque_limit_sq) {
  // eq. 33: ‖M(θ̈b + κp) + N‖² ≤ ‖τL‖², θ̈b = θ̈m + θ̈h1, expands to eq. 34.
  KappaBound bound;
  const JointVec mp = mass.lazyProduct(direction);
  const JointVec base_torque = mass.lazyProduct(base_acceleration) + bias;
  bound.a = mp.squaredNorm();
  bound.b = mp.dot(base_torque);
  bound.c = base_torque.squaredNorm() - torque_limit_sq;
  if (!(bound.a > 0.0)) {
    bound.status = KappaBound::Status::unbounded;
    return bound;
  }
  const double discriminant = bound.b * bound.b - bound.a * bound.c;
  if (discriminant < 0.0) {
    bound.status = KappaBound::Status::none;
    return bound;
  }
  // eq. 35, the larger root.
  bound.value = (-bound.b + std::sqrt(discriminant)) / bound.a;
  bound.lower = (-bound.b - std::sqrt(discriminant)) / bound.a;
  bound.status = bound.value > 0.0 ? KappaBound::Status::finite : KappaBound::Status::none;
  return bound;
}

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

void Controller::compute(const ArmData& data, const JointVec& theta_dot, const Vec2& tip,
                         const TaskTarget& target, ControlOutput& out) {
  const int n = data.n;
  const TaskJointMat& J = data.jacobian;
  out.sigma_min = jacobian_sigma_min(J);

  // Generalized inverse J_W⁺ = W⁻¹Jᵀ(JW⁻¹Jᵀ)⁻¹ and null-space projector.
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

  // eq. 29: θ̈m = J⁺(ẍd + Kv ė + Kp e − J̇θ̇)
  out.tracking_error = target.x - tip;
  const Vec2 error_rate = target.xdot - J * theta_dot;
  const Vec2 task_acc = target.xddot + config_.kv.cwiseProduct(error_rate) +
                        config_.kp.cwiseProduct(out.tracking_error) - data.jdot_qdot;
  out.thdd_min_norm.noalias() = inverse_ * task_acc;

  // eq. 30: θ̈h1 = −(I − J⁺J)M⁻¹N
  const JointVec inv_mass_bias = data.mass_factor.solve(data.bias);
  out.thdd_torque.noalias() = -projector_.lazyProduct(inv_mass_bias);

  // eqs. 28, 32, 36: p = (I − J⁺J)M⁻¹∇H
  if (normal_) {
    impact_model(*model_, data, *normal_, impact_);
    out.h = impact_.h;
    out.grad_h = impact_.grad_h;
    // At a stationary point of H (the paper's θ0 is one) the computed
    // gradient is round-off; treat it as zero rather than let κ amplify noise.
    if (impact_.grad_h.cwiseAbs().maxCoeff() <= kStationaryGradient * impact_.h) {
      out.impact_direction.setZero(n);
    } else {
      const JointVec inv_mass_grad = data.mass_factor.solve(impact_.grad_h);
      out.impact_direction.noalias() = projector_.lazyProduct(inv_mass_grad);
    }
  } else {
    out.h = 0.0;
    out.grad_h.setZero(n);
    out.impact_direction.setZero(n);
  }

  // eq. 41
  out.thetadot_null.noalias() = projector_.lazyProduct(theta_dot);

  // eq. 41 and the switching product of the torque term (eq. 39), which does
  // not depend on κ.
  out.torque_switch_product = out.thetadot_null.dot(out.thdd_torque);
  auto added = [](TermMode mode, double product) {
    return mode == TermMode::always || (mode == TermMode::switched && product <= 0.0);
  };
  // Without redundancy both terms are identically zero: never "added".
  const bool redundant = model_->redundant();
  out.torque_added = redundant && added(config_.torque_term, out.torque_switch_product);
  out.thdd_damping = -config_.null_damping * out.thetadot_null;

  // eqs. 33-35 as printed: with θ̈m + θ̈h1 whatever branch is taken (reported).
  const JointVec base_acc = out.thdd_min_norm + out.thdd_torque;
  out.kappa_bound =
      kappa_bound(data.mass, data.bias, out.impact_direction, base_acc, torque_limit_sq_);
  out.kappa = config_.kappa;
  if (config_.kappa_mode == KappaMode::bounded) {
    // The bound that holds by construction: the acceleration actually
    // commanded besides the impact term (torque term as decided, damping),
    // the norm limit of eq. 33 and, per joint, |τ_i| ≤ τL_i.
    JointVec actual_base = out.thdd_min_norm + out.thdd_damping;
    if (out.torque_added) actual_base += out.thdd_torque;
    const KappaBound norm = kappa_bound(data.mass, data.bias, out.impact_direction, actual_base,
                                        torque_limit_sq_);
    const JointVec a = data.mass.lazyProduct(actual_base) + data.bias;  // τ(κ) = a + κ b
    const JointVec b = data.mass.lazyProduct(out.impact_direction);
    double lo = 0.0, hi = std::numeric_limits<double>::infinity();
    for (int i = 0; i < n; ++i) {
      const double L = config_.torque_limit[i];
      if (b[i] > 0.0) {
        hi = std::min(hi, (L - a[i]) / b[i]);
        lo = std::max(lo, (-L - a[i]) / b[i]);
      } else if (b[i] < 0.0) {
        hi = std::min(hi, (-L - a[i]) / b[i]);
        lo = std::max(lo, (L - a[i]) / b[i]);
      } else if (std::abs(a[i]) > L) {
        hi = -1.0;  // over the limit whatever κ
      }
    }
    switch (norm.status) {
      case KappaBound::Status::finite:
        hi = std::min(hi, norm.value);
        if (norm.lower > 0.0) lo = std::max(lo, norm.lower);
        break;
      case KappaBound::Status::unbounded: break;  // p = 0: κ has no effect
      case KappaBound::Status::none: hi = -1.0; break;
    }
    if (norm.status == KappaBound::Status::unbounded) {
      out.kappa = config_.kappa;
    } else if (hi < lo || hi <= 0.0) {
      out.kappa = 0.0;  // no admissible κ: the impact term is left out
    } else {
      out.kappa = std::min(config_.kappa, config_.kappa_fraction * hi);
      // Over the limit even at κ = 0: only [lo, hi] is admissible. Take lo if
      // the requested κ allows it, else leave the impact term out.
      const double inside = lo + 1e-6 * (hi - lo);  // off the boundary, away from round-off
      if (out.kappa < lo) out.kappa = inside <= config_.kappa ? inside : 0.0;
    }
  }
  out.thdd_impact = out.kappa * out.impact_direction;

  // eq. 40
  out.impact_switch_product = out.thetadot_null.dot(out.thdd_impact);
  out.impact_added =
      redundant && normal_.has_value() && added(config_.impact_term, out.impact_switch_product);

  // eq. 37, plus the optional null-space damping.
  out.thdd_command = out.thdd_min_norm;
  if (out.torque_added) out.thdd_command += out.thdd_torque;
  if (out.impact_added) out.thdd_command += out.thdd_impact;
  if (config_.null_damping > 0.0) out.thdd_command += out.thdd_damping;

  // eq. 4: τ = M θ̈d + N
  out.tau.noalias() = data.mass.lazyProduct(out.thdd_command);
  out.tau += data.bias;
  out.joints_over_limit = 0;
  for (int i = 0; i < n; ++i) {
    if (std::abs(out.tau[i]) > config_.torque_limit[i]) ++out.joints_over_limit;
  }
  out.exceeds_norm_limit = out.tau.squaredNorm() > torque_limit_sq_;
  if (config_.saturate) {
    out.tau = out.tau.cwiseMax(-config_.torque_limit).cwiseMin(config_.torque_limit);
  }
  out.tau_norm = out.tau.norm();
}

}  // namespace impactsim::core
