// Everything the controller computes in one control period.
#pragma once

#include "impactsim/core/arm.hpp"
#include "impactsim/core/kappa_bound.hpp"
#include "impactsim/core/null_space_terms.hpp"
#include "impactsim/core/types.hpp"

namespace impactsim::core {

// N as in ArmDataT: ControlOutput (N = Dynamic) is what every caller reads;
// the fixed sizes are the controller's own on its fast path.
template <int N>
struct ControlOutputT {
  using Vec = typename ArmSizes<N>::Vec;

  double sigma_min = 0.0;      // smallest singular value of J
  Vec2 tracking_error = Vec2::Zero();  // e = x_d − x
  Vec thdd_min_norm;           // θ̈m, eq. 29
  Vec thetadot_null;           // θ̇h, eq. 41
  double h = 0.0;              // H(θ), eq. 28 (0 without a wall)
  Vec grad_h;                  // ∇H(θ)
  // Every null-space term's acceleration and switching product θ̇h·θ̈h
  // (eqs. 39-40), computed whether or not it was added, and the set added.
  PerTerm<Vec> term_acceleration;
  PerTerm<double> switch_product;
  TermSet added = 0;
  // The impact term's own quantities.
  Vec impact_direction;        // p = (I − J⁺J)M⁻¹∇H, so θ̈h2 = κp
  KappaBound kappa_bound;      // eqs. 33-35 as printed: with θ̈m + θ̈h1 whatever is added
  double kappa = 0.0;          // κ used this period
  Vec thdd_command;            // θ̈d, eq. 37: θ̈m plus the added terms
  Vec tau;                     // τ = M θ̈d + N (after saturation, if on)
  double tau_norm = 0.0;
  bool exceeds_norm_limit = false;   // ‖τ‖ > ‖τL‖
  int joints_over_limit = 0;         // count of |τ_i| > τL_i (before saturation)
  // The torque QP found the task acceleration alone over a limit and gave
  // up tracking to keep the limits (ControllerConfig::torque_qp).
  bool task_over_limit = false;
  // A QP solve of this period (the torque QP's, the impact-ready
  // constraints') stopped before its optimality conditions held: its answer
  // is feasible and clipped to τL, but maybe not the nearest (box_qp.hpp).
  bool qp_not_converged = false;

  // Every field of an output of another size (a field added above goes
  // here too: the fixed-size controller hands its output back with it).
  template <int M>
  void assign(const ControlOutputT<M>& o) {
    sigma_min = o.sigma_min;
    tracking_error = o.tracking_error;
    copy_sized(thdd_min_norm, o.thdd_min_norm);
    copy_sized(thetadot_null, o.thetadot_null);
    h = o.h;
    copy_sized(grad_h, o.grad_h);
    for (std::size_t t = 0; t < term_acceleration.values.size(); ++t)
      copy_sized(term_acceleration.values[t], o.term_acceleration.values[t]);
    switch_product = o.switch_product;
    added = o.added;
    copy_sized(impact_direction, o.impact_direction);
    kappa_bound = o.kappa_bound;
    kappa = o.kappa;
    copy_sized(thdd_command, o.thdd_command);
    copy_sized(tau, o.tau);
    tau_norm = o.tau_norm;
    exceeds_norm_limit = o.exceeds_norm_limit;
    joints_over_limit = o.joints_over_limit;
    task_over_limit = o.task_over_limit;
    qp_not_converged = o.qp_not_converged;
  }
};

using ControlOutput = ControlOutputT<Eigen::Dynamic>;

// eqs. 33-35 as printed, which only report: the κ bound in the impact
// term's direction against θ̈m + θ̈h1 (whatever branch is taken), on the
// period's M and N. The impact term's, and the simulator's when it asked
// for none (Controller::set_report_kappa_bound): the same bits.
template <int N>
KappaBound reported_kappa_bound(const typename ArmSizes<N>::Mat& mass, const typename ArmSizes<N>::Vec& bias,
                                const ControlOutputT<N>& out, double torque_limit_sq) {
  const typename ArmSizes<N>::Vec base_acc = out.thdd_min_norm + out.term_acceleration[Term::torque];
  return kappa_bound<N>(mass, bias, out.impact_direction, base_acc, torque_limit_sq);
}

}  // namespace impactsim::core
