// The κ bound of eqs. 33-35 and the bounded-κ rule of KappaMode::bounded.
#pragma once

#include <optional>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/types.hpp"

namespace impactsim::core {

// eqs. 33-35: A κ² + 2Bκ + C ≤ 0.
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

// eqs. 33-35 for a given direction p, base acceleration θ̈b and bias N:
// ‖M(θ̈b + κp) + N‖² ≤ ‖τL‖².
// For every size of arm.hpp (N = Dynamic: JointMat and JointVec).
template <int N>
KappaBound kappa_bound(const typename ArmSizes<N>::Mat& mass, const typename ArmSizes<N>::Vec& bias,
                       const typename ArmSizes<N>::Vec& direction,
                       const typename ArmSizes<N>::Vec& base_acceleration, double torque_limit_sq);
inline KappaBound kappa_bound(const JointMat& mass, const JointVec& bias, const JointVec& direction,
                              const JointVec& base_acceleration, double torque_limit_sq) {
  return kappa_bound<Eigen::Dynamic>(mass, bias, direction, base_acceleration, torque_limit_sq);
}

// KappaMode::bounded: the κ to use with τ(κ) = M(θ̈b + κp) + N, given the
// requested κ and fraction: min(kappa, fraction·κ_hi) where κ_hi bounds both
// the norm (eq. 33) and every |τ_i| ≤ τL_i; the smallest admissible κ when
// κ = 0 is already over the limit (if kappa allows); 0 if none is admissible.
template <int N>
double bounded_kappa(const typename ArmSizes<N>::Mat& mass, const typename ArmSizes<N>::Vec& bias,
                     const typename ArmSizes<N>::Vec& direction,
                     const typename ArmSizes<N>::Vec& base_acceleration, const JointVec& torque_limit,
                     double torque_limit_sq, double kappa, double fraction);
inline double bounded_kappa(const JointMat& mass, const JointVec& bias, const JointVec& direction,
                            const JointVec& base_acceleration, const JointVec& torque_limit,
                            double torque_limit_sq, double kappa, double fraction) {
  return bounded_kappa<Eigen::Dynamic>(mass, bias, direction, base_acceleration, torque_limit,
                                       torque_limit_sq, kappa, fraction);
}

}  // namespace impactsim::core
