// Everything the controller computes in one control period.
#pragma once

#include "impactsim/core/kappa_bound.hpp"
#include "impactsim/core/null_space_terms.hpp"
#include "impactsim/core/types.hpp"

namespace impactsim::core {

struct ControlOutput {
  double sigma_min = 0.0;      // smallest singular value of J
  Vec2 tracking_error = Vec2::Zero();  // e = x_d − x
  JointVec thdd_min_norm;      // θ̈m, eq. 29
  JointVec thetadot_null;      // θ̇h, eq. 41
  double h = 0.0;              // H(θ), eq. 28 (0 without a wall)
  JointVec grad_h;             // ∇H(θ)
  // Every null-space term's acceleration and switching product θ̇h·θ̈h
  // (eqs. 39-40), computed whether or not it was added, and the set added.
  PerTerm<JointVec> term_acceleration;
  PerTerm<double> switch_product;
  TermSet added = 0;
  // The impact term's own quantities.
  JointVec impact_direction;   // p = (I − J⁺J)M⁻¹∇H, so θ̈h2 = κp
  KappaBound kappa_bound;      // eqs. 33-35 as printed: with θ̈m + θ̈h1 whatever is added
  double kappa = 0.0;          // κ used this period
  JointVec thdd_command;       // θ̈d, eq. 37: θ̈m plus the added terms
  JointVec tau;                // τ = M θ̈d + N (after saturation, if on)
  double tau_norm = 0.0;
  bool exceeds_norm_limit = false;   // ‖τ‖ > ‖τL‖
  int joints_over_limit = 0;         // count of |τ_i| > τL_i (before saturation)
  // The torque QP found the task acceleration alone over a limit and gave
  // up tracking to keep the limits (ControllerConfig::torque_qp).
  bool task_over_limit = false;
};

}  // namespace impactsim::core
