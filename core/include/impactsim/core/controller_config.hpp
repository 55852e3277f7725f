// The controller's settings: one struct with its defaults, serialised as it
// is (schema/ writes and reads exactly these fields). Which of them a preset
// decides is preset.hpp's business.
#pragma once

#include "impactsim/core/null_space_terms.hpp"
#include "impactsim/core/types.hpp"

namespace impactsim::core {

enum class KappaMode {
  fixed,    // κ = kappa
  // κ = min(kappa, kappa_fraction·κmax) every control period, where κmax
  // bounds ‖τ‖ ≤ ‖τL‖ (eq. 33 with the acceleration actually commanded) and
  // every |τ_i| ≤ τL_i; raised to the smallest admissible κ when κ = 0 is
  // over the limit (if kappa allows); 0 if no κ is admissible.
  bounded,
};

enum class GeneralizedInverse {
  pseudoinverse,    // J⁺ = Jᵀ(JJᵀ)⁻¹, eq. 15 (the paper's choice)
  inertia_squared,  // J⁺_{M²} = M⁻²Jᵀ(JM⁻²Jᵀ)⁻¹, eq. 13
};

// τL of every joint when ControllerConfig::torque_limit is left empty, N·m.
inline constexpr double kDefaultTorqueLimit = 1000.0;

struct ControllerConfig {
  // How each null-space term enters the command (null_space_terms.hpp).
  PerTerm<TermMode> term_mode = default_term_modes();
  // Impact term: κ of eq. 36.
  double kappa = 1.0e4;
  KappaMode kappa_mode = KappaMode::fixed;
  double kappa_fraction = 0.95;  // safety fraction of κmax in bounded mode
  Vec2 kp = Vec2(256.0, 256.0);  // task-space position gains (diagonal)
  Vec2 kv = Vec2(32.0, 32.0);    // task-space velocity gains (diagonal)
  JointVec torque_limit;         // τL per joint, N·m (empty: kDefaultTorqueLimit each)
  bool saturate = false;         // clamp τ_i to ±τL_i after computing it
  GeneralizedInverse inverse = GeneralizedInverse::pseudoinverse;
  int impact_wall = 0;  // index of the wall whose normal defines H
  // Damping term: Kd ≥ 0 of θ̈h3 = −Kd·θ̇h (not in the paper; 0 = the term is
  // never added). It lies in the null space like θ̈h1 and θ̈h2 and bounds the
  // null-space velocity that an always-on impact term would build up.
  double null_damping = 0.0;  // 1/s
  // Hold prediction (not in the paper; a zero-order-hold compensation): the
  // period's torque is computed at the state predicted for mid-period,
  // θ + θ̇·dt/2 + a·dt²/8 and θ̇ + a·dt/2, against the target at t + dt/2,
  // instead of at the period start; a is first the previous period's
  // acceleration, then (a second pass) the one the first pass's torque
  // gives at the period start. With a held torque the tip drifts from the
  // plan in proportion to dt and to how fast the state changes within the
  // period, which the null-space motion of the robust preset makes larger;
  // this cuts that drift five- to fortyfold (docs/reproduction.md, "A robust
  // preset"). Only with simulation.control_hold = zoh.
  bool hold_prediction = false;
  // Floor term: kf ≥ 0 of θ̈h4 = kf(I − J⁺J)(θ_floor − θ) (not in the paper;
  // 0 = the term is never added), toward the impulse floor's pose.
  double floor_gain = 0.0;  // 1/s²
  // Torque QP (not in the paper, after Wang & Kheddar): each period's torque
  // is admissible (−τL ≤ M a + N ≤ τL, a the joint acceleration), the task
  // first: the command a_d of eq. 37 itself when it is within the limits;
  // else, if the task acceleration θ̈m fits, θ̈m plus the null-space motion
  // nearest to a_d's that fits (a projection onto the torque polytope);
  // else the box QP min ½(a − θ̈m)ᵀ(w JᵀJ + I)(a − θ̈m), w = kQpTaskWeight
  // (Controller::torque_qp, box_qp.hpp).
  bool torque_qp = false;
  // With the torque QP and a Link::impulse_limit or impact_speed_limit: the
  // deceleration a_b > 0 of the tip toward the wall the impact-ready
  // constraints count on (Controller::impact_ready): a bound binds from the
  // gap at which braking at a_b would just bring the approach down to it.
  // Smaller: the arm slows earlier and more gently.
  double impact_braking = 10.0;  // m/s²
  // The torque QP's solves' iteration cap: 0, each method's own (box_qp.hpp),
  // not reached on any example. Not in the scenario schema: tests make a
  // solve stop early with it, to see a run say so (warning qp_not_converged).
  int qp_max_iterations = 0;
};

// The weight of the task acceleration J·a against the rest in the torque QP.
inline constexpr double kQpTaskWeight = 1.0e6;

}  // namespace impactsim::core
