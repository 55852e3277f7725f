#include "impactsim/core/kappa_bound.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace impactsim::core {

template <int N>
KappaBound kappa_bound(const typename ArmSizes<N>::Mat& mass, const typename ArmSizes<N>::Vec& bias,
                       const typename ArmSizes<N>::Vec& direction,
                       const typename ArmSizes<N>::Vec& base_acceleration, double torque_limit_sq) {
  using Vec = typename ArmSizes<N>::Vec;
  // eq. 33: ‖M(θ̈b + κp) + N‖² ≤ ‖τL‖², expands to eq. 34.
  KappaBound bound;
  Vec mp, base_torque;
  ordered_product(mass, direction, mp);
  ordered_product(mass, base_acceleration, base_torque);
  base_torque += bias;
  bound.a = ordered_dot(mp, mp);
  bound.b = ordered_dot(mp, base_torque);
  bound.c = ordered_dot(base_torque, base_torque) - torque_limit_sq;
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

template <int N>
double bounded_kappa(const typename ArmSizes<N>::Mat& mass, const typename ArmSizes<N>::Vec& bias,
                     const typename ArmSizes<N>::Vec& direction,
                     const typename ArmSizes<N>::Vec& base_acceleration, const JointVec& torque_limit,
                     double torque_limit_sq, double kappa, double fraction) {
  using Vec = typename ArmSizes<N>::Vec;
  const KappaBound norm =
      kappa_bound<N>(mass, bias, direction, base_acceleration, torque_limit_sq);
  if (norm.status == KappaBound::Status::unbounded) return kappa;  // p = 0: κ has no effect
  // Per joint, |τ_i(κ)| ≤ τL_i with τ(κ) = a + κ b.
  Vec a, b;
  ordered_product(mass, base_acceleration, a);
  a += bias;
  ordered_product(mass, direction, b);
  double lo = 0.0, hi = std::numeric_limits<double>::infinity();
  for (int i = 0; i < a.size(); ++i) {
    const double L = torque_limit[i];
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
  if (norm.status == KappaBound::Status::finite) {
    hi = std::min(hi, norm.value);
    if (norm.lower > 0.0) lo = std::max(lo, norm.lower);
  } else {
    hi = -1.0;  // none
  }
  if (hi < lo || hi <= 0.0) return 0.0;  // no admissible κ: the impact term is left out
  const double chosen = std::min(kappa, fraction * hi);
  if (chosen >= lo) return chosen;
  // Over the limit even at κ = 0: only [lo, hi] is admissible. Take lo if the
  // requested κ allows it, else leave the impact term out.
  const double inside = lo + 1e-6 * (hi - lo);  // off the boundary, away from round-off
  return inside <= kappa ? inside : 0.0;
}

#define IMPACTSIM_KAPPA_SIZE(N)                                                                    \
  template KappaBound kappa_bound<N>(const ArmSizes<N>::Mat&, const ArmSizes<N>::Vec&,             \
                                     const ArmSizes<N>::Vec&, const ArmSizes<N>::Vec&, double);    \
  template double bounded_kappa<N>(const ArmSizes<N>::Mat&, const ArmSizes<N>::Vec&,               \
                                   const ArmSizes<N>::Vec&, const ArmSizes<N>::Vec&, const JointVec&, \
                                   double, double, double);
IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_KAPPA_SIZE)
#undef IMPACTSIM_KAPPA_SIZE

}  // namespace impactsim::core
