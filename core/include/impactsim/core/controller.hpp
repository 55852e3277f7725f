// The paper's controller (Section 4 of Chung et al., eqs. 29-41): redundancy
// resolved at the torque level as a minimum-norm acceleration plus two
// null-space ("homogeneous") accelerations, each switched by the stability
// condition θ̇h·θ̈h ≤ 0.
#pragma once

#include <optional>
#include <string_view>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/impact.hpp"
#include "impactsim/core/trajectory.hpp"

namespace impactsim::core {

// How one homogeneous acceleration term enters the command.
enum class TermMode {
  off,       // never added
  switched,  // added iff θ̇h·θ̈h ≤ 0 (eqs. 39/40)
  always,    // always added (eq. 37 without switching)
};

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

enum class Preset {
  min_norm,  // both terms off: θ̈d = θ̈m
  baseline,  // torque term switched, impact term off: Chung et al. [9]
  proposed,  // both switched: the paper's algorithm
  // Not the paper's: torque term switched, impact term always on with κ
  // bounded every period (fraction 0.5 of the eq. 35 / per-joint bound),
  // null-space damping 50 1/s and hold prediction. See README "A robust preset".
  robust,
};

// τL of every joint when ControllerConfig::torque_limit is left empty, N·m.
inline constexpr double kDefaultTorqueLimit = 1000.0;

struct ControllerConfig {
  TermMode torque_term = TermMode::switched;
  TermMode impact_term = TermMode::switched;
  double kappa = 1.0e4;
  KappaMode kappa_mode = KappaMode::fixed;
  double kappa_fraction = 0.95;  // safety fraction of κmax in bounded mode
  Vec2 kp = Vec2(256.0, 256.0);  // task-space position gains (diagonal)
  Vec2 kv = Vec2(32.0, 32.0);    // task-space velocity gains (diagonal)
  JointVec torque_limit;         // τL per joint, N·m (empty: kDefaultTorqueLimit each)
  bool saturate = false;         // clamp τ_i to ±τL_i after computing it
  GeneralizedInverse inverse = GeneralizedInverse::pseudoinverse;
  int impact_wall = 0;  // index of the wall whose normal defines H
  // Null-space damping Kd ≥ 0 (not in the paper; 0 = off): adds
  // θ̈h3 = −Kd·θ̇h, which lies in the null space like θ̈h1 and θ̈h2 and bounds
  // the null-space velocity that an always-on impact term would build up.
  double null_damping = 0.0;  // 1/s
  // Hold prediction (not in the paper; a zero-order-hold compensation): the
  // period's torque is computed at the state predicted for mid-period,
  // θ + θ̇·dt/2 + a·dt²/8 and θ̇ + a·dt/2, against the target at t + dt/2,
  // instead of at the period start; a is first the previous period's
  // acceleration, then (a second pass) the one the first pass's torque
  // gives at the period start. With a held torque the tip drifts from the plan in proportion to
  // dt and to how fast the state changes within the period, which the
  // null-space motion of the robust preset makes larger; this cuts that
  // drift five- to fortyfold (README "A robust preset"). Only with
  // simulation.control_hold = zoh.
  bool hold_prediction = false;
};

// The preset's terms (and, for robust, its κ mode, fraction, damping and
// hold prediction);
// everything else is left as it is.
void apply_preset(Preset preset, ControllerConfig& config);
std::string_view to_string(Preset preset);
std::string_view to_string(TermMode mode);

// The κ bound of eqs. 33-35: A κ² + 2Bκ + C ≤ 0.
struct KappaBound {
  enum class Status {
    finite,     // κmax = value > 0
    unbounded,  // A = 0: the impact direction p vanishes, any κ is admissible
    none,       // no κ > 0 keeps ‖τ‖ ≤ ‖τL‖
  };
  Status status = Status::none;
  double value = 0.0;  // κmax, the larger root (eq. 35)
  // The smaller root. When C > 0 (over the limit even at κ = 0) the
  // admissible set is [lower, value], not (0, value].
  double lower = 0.0;
  double a = 0.0, b = 0.0, c = 0.0;
  std::optional<double> max() const {
    return status == Status::finite ? std::optional<double>(value) : std::nullopt;
  }
};

// Everything the controller computes in one control period.
struct ControlOutput {
  double sigma_min = 0.0;      // smallest singular value of J
  Vec2 tracking_error = Vec2::Zero();  // e = x_d − x
  JointVec thdd_min_norm;      // θ̈m, eq. 29
  JointVec thdd_torque;        // θ̈h1, eq. 30
  JointVec impact_direction;   // p = (I − J⁺J)M⁻¹∇H
  JointVec thdd_impact;        // θ̈h2 = κ p, eq. 36
  JointVec thdd_damping;       // θ̈h3 = −Kd θ̇h (zero unless null_damping > 0)
  JointVec thetadot_null;      // θ̇h, eq. 41
  double h = 0.0;              // H(θ), eq. 28 (0 without a wall)
  JointVec grad_h;             // ∇H(θ)
  double torque_switch_product = 0.0;  // θ̇h·θ̈h1, eq. 39
  double impact_switch_product = 0.0;  // θ̇h·θ̈h2, eq. 40
  KappaBound kappa_bound;
  double kappa = 0.0;          // κ used this period
  bool torque_added = false;
  bool impact_added = false;
  JointVec thdd_command;       // θ̈d, eq. 37 with the switches
  JointVec tau;                // τ = M θ̈d + N (after saturation, if on)
  double tau_norm = 0.0;
  bool exceeds_norm_limit = false;   // ‖τ‖ > ‖τL‖
  int joints_over_limit = 0;         // count of |τ_i| > τL_i (before saturation)
};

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

 private:
  const ArmModel* model_;
  ControllerConfig config_;
  std::optional<Vec2> normal_;
  double torque_limit_sq_;
  ImpactModel impact_;
  JointTaskMat inverse_;  // generalized inverse of J
  JointMat projector_;    // I − J⁺J
};

// eqs. 33-35 for a given direction p, base acceleration θ̈m + θ̈h1 and N.
KappaBound kappa_bound(const JointMat& mass, const JointVec& bias, const JointVec& direction,
                       const JointVec& base_acceleration, double torque_limit_sq);

}  // namespace impactsim::core
