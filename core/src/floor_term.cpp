#include <algorithm>
#include <cmath>

#include "impactsim/core/term_kernels.hpp"

namespace impactsim::core {

// θ̈h4 = kf·(I − J⁺J)·(θ_floor − θ) (not in the paper): a spring in the null
// space toward the impulse floor's pose, the pose of least impulse at the
// planned contact (impulse_floor.hpp). Each joint's difference is taken the
// short way round (in (−π, π]): a revolute joint is the same a turn away;
// for a joint with angle limits, toward the floor angle's representative
// (a whole number of turns from it) within the limits that is nearest the
// joint (review: limits wider than a turn sent a joint the long way round,
// the qp preset's impulse 15.4 → 27.5 N·s with [−400°, 400°] never reached).
// Zero without a floor or with kf = 0; the damping term damps it.
template <int N>
bool floor_term(const TermInputsT<N>& in, ControlOutputT<N>& /*out*/, typename ArmSizes<N>::Vec& acc) {
  const int n = in.data.n;
  if (in.floor_pose == nullptr || in.floor_pose->size() != n || !(in.config.floor_gain > 0.0)) {
    acc.setZero(n);
    return false;
  }
  constexpr double kTurn = 6.283185307179586476925;
  typename ArmSizes<N>::Vec difference(n);
  double previous = 0.0;  // θ_i from the absolute angles: φ_i − φ_{i−1}
  for (int i = 0; i < n; ++i) {
    const double theta = in.data.abs_angle[i] - previous;
    previous = in.data.abs_angle[i];
    // The short way round, but for a joint with limits: the way between two
    // angles within them stays within them, the way round may not.
    const Link& l = in.model.links[static_cast<std::size_t>(i)];
    const double target = (*in.floor_pose)[i];
    if (std::isfinite(l.angle_min)) {
      // Turns k with target + k·2π in [angle_min, angle_max], the one nearest θ.
      const double lo = std::ceil((l.angle_min - target) / kTurn), hi = std::floor((l.angle_max - target) / kTurn);
      const double k = lo <= hi ? std::clamp(std::round((theta - target) / kTurn), lo, hi) : 0.0;
      difference[i] = (k == 0.0 ? target : target + k * kTurn) - theta;
    } else {
      difference[i] = std::remainder(target - theta, kTurn);
    }
  }
  ordered_product(in.projector, difference, acc);
  acc *= in.config.floor_gain;
  return true;
}

IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_FLOOR_TERM_SIZE)

}  // namespace impactsim::core
