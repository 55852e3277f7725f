#include "impactsim/core/controller.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <Eigen/LU>

#include "impactsim/core/box_qp.hpp"
#include "impactsim/core/impulse_floor.hpp"
#include "impactsim/core/scenario.hpp"
#include "impactsim/core/term_kernels.hpp"

namespace impactsim::core {

class Controller::Sized {
 public:
  virtual ~Sized() = default;
  // eqs. 29-37 and τ = M θ̈d + N into `out`.
  virtual void compute(const Context& c, const ArmData& data, const JointVec& theta_dot,
                       const Vec2& tip, const TaskTarget& target, ControlOutput& out) = 0;
};

namespace {

// The algorithm at size N (Eigen::Dynamic: the generic one, straight on the
// caller's workspace and output; a fixed N: on a fixed-size copy of the
// fields it reads, its output copied back).
template <int N>
class SizedController final : public Controller::Sized {
 public:
  using Vec = typename ArmSizes<N>::Vec;
  using Mat = typename ArmSizes<N>::Mat;
  using JointTask = typename ArmSizes<N>::JointTask;
  using Context = Controller::Context;

  explicit SizedController(const ArmModel& model) {
    if constexpr (N != Eigen::Dynamic) data_.emplace(model);
    const int n = model.dof();
    impact_.grad_h = Vec::Zero(n);
    impact_.inv_inertia_normal = Vec::Zero(n);
    inverse_ = JointTask::Zero(n, 2);
    projector_ = Mat::Zero(n, n);
  }

  void compute(const Context& c, const ArmData& data, const JointVec& theta_dot, const Vec2& tip,
               const TaskTarget& target, ControlOutput& out) override {
    if constexpr (N == Eigen::Dynamic) {
      run(c, data, theta_dot, tip, target, out);
    } else {
      // Every field (ArmDataT::assign), so a kernel that starts reading
      // another one cannot read a stale copy on this path.
      ArmDataT<N>& d = *data_;
      d.assign(data);
      const Vec qd = theta_dot;
      run(c, d, qd, tip, target, out_);
      out.assign(out_);
    }
  }

  // The algorithm on a workspace and output of its own size
  // (Controller::compute_sized: the simulator's loop at this size).
  void run(const Context& c, const ArmDataT<N>& data, const Vec& theta_dot, const Vec2& tip,
           const TaskTarget& target, ControlOutputT<N>& out);

 private:
  void generalized_inverse(const Context& c, const ArmDataT<N>& data, const Mat2& gram);
  void add_terms(const Context& c, const ArmDataT<N>& data, ControlOutputT<N>& out);

  std::optional<ArmDataT<N>> data_;  // the fixed size's copy (none when N = Dynamic)
  ControlOutputT<N> out_;            // its output (unused when N = Dynamic)
  ImpactModelT<N> impact_;
  JointTask inverse_;  // generalized inverse of J
  Mat projector_;      // I − J⁺J
};

// J_W⁺ = W⁻¹Jᵀ(JW⁻¹Jᵀ)⁻¹ and the null-space projector I − J_W⁺J; `gram`
// is J Jᵀ.
template <int N>
void SizedController<N>::generalized_inverse(const Context& c, const ArmDataT<N>& data, const Mat2& gram) {
  const int n = data.n;
  const auto& J = data.jacobian;
  if (c.config.inverse == GeneralizedInverse::pseudoinverse) {
    inverse_.noalias() = J.transpose() * gram.inverse();
  } else {
    JointTask weighted = J.transpose();
    data.mass_factor.solve_in_place(weighted);  // M⁻¹Jᵀ
    data.mass_factor.solve_in_place(weighted);  // M⁻²Jᵀ
    Mat2 jwj;
    ordered_matrix_product(J, weighted, jwj);
    inverse_.noalias() = weighted * jwj.inverse();
  }
  if (c.model.redundant()) {
    projector_.setIdentity(n, n);
    projector_.noalias() -= inverse_.lazyProduct(J);
  } else {
    projector_.setZero(n, n);  // n = 2: no null space
  }
}

// Every term of the list, in evaluation order, each added by its mode and
// switching rule (eqs. 38-40); then eq. 37 sums θ̈m and the added terms in
// list order.
template <int N>
void SizedController<N>::add_terms(const Context& c, const ArmDataT<N>& data, ControlOutputT<N>& out) {
  // Without redundancy every term is identically zero: never "added".
  const bool redundant = c.model.redundant();
  Vec committed = out.thdd_min_norm;
  out.added = 0;
  // Once for every kernel: `committed` is read through it as it grows.
  const TermInputsT<N> in{c.model, data, c.config, projector_, c.normal,
                          c.torque_limit_sq, committed, c.floor_pose, c.report_kappa_bound};
  for (const TermStepT<N>& step : kEvaluationOrderT<N>) {
    Vec& acc = out.term_acceleration[step.term];
    const bool can_add = step.kernel(in, out, acc);
    out.switch_product[step.term] = ordered_dot(out.thetadot_null, acc);
    if (redundant && can_add &&
        switched_on(c.config.term_mode[step.term], out.switch_product[step.term])) {
      out.added |= term_bit(step.term);
      committed += acc;
    }
  }
  // eq. 37
  out.thdd_command = out.thdd_min_norm;
  for (const TermInfo& t : kTerms)
    if (contains(out.added, t.term)) out.thdd_command += out.term_acceleration[t.term];
}

// eqs. 29, 28, 41 and 37, then eq. 4: τ = M θ̈d + N (the rest of τ's rules
// are Controller::finish_torque's, on the generic workspace).
template <int N>
void SizedController<N>::run(const Context& c, const ArmDataT<N>& data, const Vec& theta_dot,
                             const Vec2& tip, const TaskTarget& target, ControlOutputT<N>& out) {
  const int n = data.n;
  const auto& J = data.jacobian;
  Mat2 gram;  // J Jᵀ: σmin(J) and the pseudoinverse's
  ordered_matrix_product(J, J.transpose(), gram);
  out.sigma_min = sigma_min_of_gram(gram);
  generalized_inverse(c, data, gram);

  // eq. 29: θ̈m = J⁺(ẍd + Kv ė + Kp e − J̇θ̇)
  out.tracking_error = target.x - tip;
  Vec2 tip_rate;
  ordered_product(J, theta_dot, tip_rate);
  const Vec2 error_rate = target.xdot - tip_rate;
  const Vec2 task_acc = target.xddot + c.config.kv.cwiseProduct(error_rate) +
                        c.config.kp.cwiseProduct(out.tracking_error) - data.jdot_qdot;
  out.thdd_min_norm.noalias() = inverse_ * task_acc;

  // eq. 28 and ∇H, reported whatever terms are on.
  if (c.normal) {
    impact_model(c.model, data, *c.normal, impact_);
    out.h = impact_.h;
    out.grad_h = impact_.grad_h;
  } else {
    out.h = 0.0;
    out.grad_h.setZero(n);
  }

  // eq. 41
  ordered_product(projector_, theta_dot, out.thetadot_null);

  add_terms(c, data, out);
  ordered_product(data.mass, out.thdd_command, out.tau);
  out.tau += data.bias;
}

}  // namespace

Controller::Controller(const ArmModel& model, const ControllerConfig& config,
                       std::optional<Vec2> normal, DynamicsPath path, std::optional<Readiness> readiness)
    : model_(&model), config_(config), normal_(normal) {
  const int n = model.dof();
  if (config_.torque_limit.size() != n) config_.torque_limit = JointVec::Constant(n, kDefaultTorqueLimit);
  torque_limit_sq_ = config_.torque_limit.squaredNorm();
  if (readiness && config_.torque_qp && normal_) {
    speed_bound_.resize(n);
    impulse_bound_.resize(n);
    bool any = false;
    for (int i = 0; i < n; ++i) {
      const Link& l = model.links[static_cast<std::size_t>(i)];
      speed_bound_[i] = l.impact_speed_limit;
      impulse_bound_[i] = l.impulse_limit;
      any = any || std::isfinite(l.impulse_limit) || std::isfinite(l.impact_speed_limit);
    }
    // Room in the QP (box_qp.hpp's capacity): n + r variables, 2n + 2r rows.
    speed_rows_ = n <= kReadinessSpeedJoints;
    if (any && 2 * n + 2 <= 2 * kMaxJoints) readiness_ = readiness;
  }
  const bool fixed = path == DynamicsPath::fastest;
  size_ = fixed && n >= kMinFixedJoints && n <= kMaxFixedJoints ? n : Eigen::Dynamic;
  // The QPs run on the generic workspace: a fixed-size loop copies there.
  if (size_ != Eigen::Dynamic && (config_.torque_qp || readiness_)) {
    qp_data_ = std::make_unique<ArmData>(model);
    qp_out_ = std::make_unique<ControlOutput>();
  }
  switch (fixed ? n : 0) {
#define IMPACTSIM_CONTROLLER_SIZE(N)                               \
  case N:                                                          \
    sized_ = std::make_unique<SizedController<N>>(model);          \
    break;
    IMPACTSIM_CONTROLLER_SIZE(2)
    IMPACTSIM_CONTROLLER_SIZE(3)
    IMPACTSIM_CONTROLLER_SIZE(4)
    IMPACTSIM_CONTROLLER_SIZE(5)
    IMPACTSIM_CONTROLLER_SIZE(6)
    IMPACTSIM_CONTROLLER_SIZE(7)
#undef IMPACTSIM_CONTROLLER_SIZE
    default:
      sized_ = std::make_unique<SizedController<Eigen::Dynamic>>(model);
  }
  static_assert(kMinFixedJoints == 2 && kMaxFixedJoints == 7, "a case for every fixed size above");
}

Controller::~Controller() = default;
Controller::Controller(Controller&&) noexcept = default;
Controller& Controller::operator=(Controller&&) noexcept = default;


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
bool Controller::box_qp(const ArmData& data, ControlOutput& out) {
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
  return solve_box_qp(qp_metric_, task_torque, -config_.torque_limit, config_.torque_limit, out.tau,
                      config_.qp_max_iterations)
      .converged;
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
    const bool box_converged = box_qp(data, out);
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
    // The box QP's answer stands unless the projection below replaces it
    // (from a start checked feasible, whatever the box QP stopped at).
    if (!box_converged && !(task_fits && model_->redundant())) out.qp_not_converged = true;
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
    if (!project_onto_polytope(qp_constraints_, qp_bounds_, qp_target_, qp_z_, config_.qp_max_iterations).converged)
      out.qp_not_converged = true;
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

void Controller::impact_ready(const ArmData& data, const JointVec& theta_dot, ControlOutput& out) {
  const int n = data.n;
  const double h = readiness_->horizon;
  const JointVec g = data.jacobian.transpose() * *normal_;  // Jᵀn
  JointVec y = g;
  data.mass_factor.solve_in_place(y);  // M⁻¹Jᵀn
  const double H = g.dot(y);
  if (!(H > 0.0)) return;
  const double c = (1.0 + readiness_->wall.restitution) / H;  // F = c·vn'
  // The approach speed at the period's end, vn' = −nᵀ(ẋ + h ẍ) with
  // ẍ = J θ̈ + J̇θ̇: −gᵀθ̇ − h·drift − h gᵀθ̈. If the command does not move the
  // tip into the wall by then, there is no impact to be ready for.
  const double drift = normal_->dot(data.jdot_qdot);
  if (!(-g.dot(theta_dot + h * out.thdd_command) - h * drift > 0.0)) return;
  // 2·a_b·d, d the gap to the wall one period after this period's end:
  // then an impact anywhere in the next period, between this end's speed
  // and the next end's, keeps the bound too (with d at this period's end,
  // an impact early in a period would meet a bound still widened by its
  // start's gap: ~1 % over on the paper scenario).
  const double gap = readiness_->wall.signed_distance(data.joints.col(n)) + 2.0 * g.dot(theta_dot) * h;
  const double room = 2.0 * config_.impact_braking * std::max(0.0, gap);
  // The rows, each divided by its (widened) bound: row·θ̈ ≤ bound.
  ready_rows_.resize(1 + 2 * n, n);
  ready_bounds_.resize(1 + 2 * n);
  int r = 0;
  double f_max = std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i)
    if (std::isfinite(impulse_bound_[i]) && g[i] != 0.0) f_max = std::min(f_max, impulse_bound_[i] / std::abs(g[i]));
  if (std::isfinite(f_max)) {
    // c·(−gᵀ)(θ̇ + hθ̈) ≤ √(F_max² + c²·2a_b·d)
    const double f = std::sqrt(f_max * f_max + c * c * room);
    ready_rows_.row(r) = (-c * h / f) * g.transpose();
    ready_bounds_[r] = 1.0 + c * (g.dot(theta_dot) + h * drift) / f;
    ++r;
  }
  if (speed_rows_) {
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(speed_bound_[i])) continue;
      // θ̇⁺ = θ̇' + y·c·vn' = P θ̇' − c y h·drift, P = I − c y gᵀ: row i.
      JointVec p = (-c * y[i]) * g;
      p[i] += 1.0;
      const double s = std::sqrt(speed_bound_[i] * speed_bound_[i] + c * c * y[i] * y[i] * room);
      const double now = p.dot(theta_dot) - c * y[i] * h * drift;
      ready_rows_.row(r) = (h / s) * p.transpose();
      ready_bounds_[r] = 1.0 - now / s;
      ready_rows_.row(r + 1) = -ready_rows_.row(r);
      ready_bounds_[r + 1] = 1.0 + now / s;
      r += 2;
    }
  }
  if (r == 0) return;
  // The command as it is keeps them all (to round-off): nothing to do.
  const JointVec a0 = out.thdd_command;
  double worst = 0.0;
  for (int k = 0; k < r; ++k) worst = std::max(worst, ready_rows_.row(k).dot(a0) - ready_bounds_[k]);
  if (worst <= 1e-12) return;

  // θ̈ = a0 + Bᵀu, LLᵀ = w JᵀJ + I, B = L⁻¹: the metric becomes ‖u‖²; the
  // slack s = kReadinessWeight·σ. Variables (u, s): a projection of 0.
  qp_metric_.noalias() = kQpTaskWeight * data.jacobian.transpose() * data.jacobian;
  qp_metric_.diagonal().array() += 1.0;
  const Eigen::LLT<JointMat> llt(qp_metric_);
  qp_basis_.setIdentity(n, n);
  llt.matrixL().solveInPlace(qp_basis_);  // B = L⁻¹
  const int vars = n + r;
  qp_constraints_.setZero(2 * n + 2 * r, vars);
  qp_bounds_.resize(2 * n + 2 * r);
  // Torque rows: ±M(a0 + Bᵀu) + N within ±τL.
  qp_constraints_.topLeftCorner(n, n).noalias() = data.mass * qp_basis_.transpose();
  qp_constraints_.block(n, 0, n, n) = -qp_constraints_.topLeftCorner(n, n);
  qp_tau_.noalias() = data.mass * a0;
  qp_tau_ += data.bias;
  qp_bounds_.head(n) = config_.torque_limit - qp_tau_;
  qp_bounds_.segment(n, n) = config_.torque_limit + qp_tau_;
  // Readiness rows: row·(a0 + Bᵀu) − s/kReadinessWeight ≤ bound; and s ≥ 0.
  JointVec start = JointVec::Zero(vars);
  for (int k = 0; k < r; ++k) {
    qp_constraints_.block(2 * n + k, 0, 1, n).noalias() = ready_rows_.row(k) * qp_basis_.transpose();
    qp_constraints_(2 * n + k, n + k) = -1.0 / kReadinessWeight;
    const double slack = ready_bounds_[k] - ready_rows_.row(k).dot(a0);
    qp_bounds_[2 * n + k] = slack;
    qp_constraints_(2 * n + r + k, n + k) = -1.0;
    qp_bounds_[2 * n + r + k] = 0.0;
    start[n + k] = kReadinessWeight * std::max(0.0, -slack);  // a0 with the slack it needs: feasible
  }
  qp_z_ = start;
  if (!project_onto_polytope(qp_constraints_, qp_bounds_, JointVec::Zero(vars), qp_z_, config_.qp_max_iterations)
           .converged)
    out.qp_not_converged = true;
  out.thdd_command = a0;
  out.thdd_command.noalias() += qp_basis_.transpose() * qp_z_.head(n);
  out.tau.noalias() = data.mass * out.thdd_command;
  out.tau += data.bias;
  out.tau = out.tau.cwiseMax(-config_.torque_limit).cwiseMin(config_.torque_limit);
  out.thdd_command = out.tau - data.bias;
  data.mass_factor.solve_in_place(out.thdd_command);
}

// After τ = M θ̈d + N: the torque QP or saturation if asked for, and the limits.
void Controller::finish_torque(const ArmData& data, const JointVec& theta_dot, ControlOutput& out) {
  out.task_over_limit = false;
  out.qp_not_converged = false;
  if (config_.torque_qp) torque_qp(data, out);
  if (readiness_) impact_ready(data, theta_dot, out);
  out.joints_over_limit = 0;
  for (int i = 0; i < data.n; ++i) {
    if (std::abs(out.tau[i]) > config_.torque_limit[i]) ++out.joints_over_limit;
  }
  // ‖τ‖² once (Eigen's norm() is the root of its squaredNorm(): the same bits).
  double tau_sq = out.tau.squaredNorm();
  out.exceeds_norm_limit = tau_sq > torque_limit_sq_;
  if (config_.saturate) {
    out.tau = out.tau.cwiseMax(-config_.torque_limit).cwiseMin(config_.torque_limit);
    tau_sq = out.tau.squaredNorm();
  }
  out.tau_norm = std::sqrt(tau_sq);
}

void Controller::compute(const ArmData& data, const JointVec& theta_dot, const Vec2& tip,
                         const TaskTarget& target, ControlOutput& out) {
  const Context c{*model_, config_, normal_, torque_limit_sq_, floor_pose_ ? &*floor_pose_ : nullptr,
                  report_kappa_bound_};
  sized_->compute(c, data, theta_dot, tip, target, out);
  finish_torque(data, theta_dot, out);
}

template <int N>
void Controller::compute_sized(const ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta_dot,
                               const Vec2& tip, const TaskTarget& target, ControlOutputT<N>& out) {
  if constexpr (N == Eigen::Dynamic) {
    compute(data, theta_dot, tip, target, out);
  } else {
    if (size_ != N)
      throw std::logic_error("Controller::compute_sized<" + std::to_string(N) + "> on a controller of size " +
                             std::to_string(size_));
    const Context c{*model_, config_, normal_, torque_limit_sq_, floor_pose_ ? &*floor_pose_ : nullptr,
                    report_kappa_bound_};
    static_cast<SizedController<N>&>(*sized_).run(c, data, theta_dot, tip, target, out);
    if (qp_data_) {
      // The torque QP and the impact-ready constraints on the generic
      // workspace, and the output back.
      qp_data_->assign(data);
      qp_out_->assign(out);
      const JointVec qd = theta_dot;
      finish_torque(*qp_data_, qd, *qp_out_);
      out.assign(*qp_out_);
      return;
    }
    out.task_over_limit = false;
    out.qp_not_converged = false;
    out.joints_over_limit = 0;
    for (int i = 0; i < N; ++i) {
      if (std::abs(out.tau[i]) > config_.torque_limit[i]) ++out.joints_over_limit;
    }
    // ‖τ‖² and the saturation on a JointVec, as finish_torque's: the same
    // bits on both paths (Eigen's reductions sum in an order of their size).
    JointVec tau = out.tau;
    double tau_sq = tau.squaredNorm();
    out.exceeds_norm_limit = tau_sq > torque_limit_sq_;
    if (config_.saturate) {
      tau = tau.cwiseMax(-config_.torque_limit).cwiseMin(config_.torque_limit);
      tau_sq = tau.squaredNorm();
      out.tau = tau;
    }
    out.tau_norm = std::sqrt(tau_sq);
  }
}

#define IMPACTSIM_CONTROLLER_COMPUTE_SIZED(N)                                                              \
  template void Controller::compute_sized<N>(const ArmDataT<N>&, const ArmSizes<N>::Vec&, const Vec2&, \
                                             const TaskTarget&, ControlOutputT<N>&);
IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_CONTROLLER_COMPUTE_SIZED)
#undef IMPACTSIM_CONTROLLER_COMPUTE_SIZED

Controller scenario_controller(const Scenario& s, DynamicsPath path) {
  std::optional<Vec2> normal;
  std::optional<Controller::Readiness> readiness;
  const auto wall = static_cast<std::size_t>(s.controller.impact_wall);
  if (wall < s.walls.size()) {
    normal = s.walls[wall].normal;
    readiness = Controller::Readiness{s.walls[wall], s.simulation.dt};
  }
  Controller c(s.arm, s.controller, normal, path, readiness);
  // The floor term pulls toward the impulse floor's pose (cached; the
  // summary reports the same floor).
  if (s.controller.term_mode[Term::floor] != TermMode::off && s.controller.floor_gain > 0.0)
    if (const std::optional<ImpulseFloor> f = impulse_floor(s)) c.set_floor_pose(f->maximum.theta);
  return c;
}

}  // namespace impactsim::core
