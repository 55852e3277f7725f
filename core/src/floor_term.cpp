#include <cmath>

#include "impactsim/core/term_kernels.hpp"

namespace impactsim::core {

// θ̈h4 = kf·(I − J⁺J)·(θ_floor − θ) (not in the paper): a spring in the null
// space toward the impulse floor's pose, the pose of least impulse at the
// planned contact (impulse_floor.hpp). Each joint's difference is taken the
// short way round (in (−π, π]): a revolute joint is the same a turn away;
// but for a joint with angle limits, whose floor angle is within them.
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
    // The short way round, but for a joint with limits: both poses lie
    // within them, and the way round may leave them.
    const Link& l = in.model.links[static_cast<std::size_t>(i)];
    difference[i] = std::isfinite(l.angle_min) ? (*in.floor_pose)[i] - theta
                                               : std::remainder((*in.floor_pose)[i] - theta, kTurn);
  }
  ordered_product(in.projector, difference, acc);
  acc *= in.config.floor_gain;
  return true;
}

IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_FLOOR_TERM_SIZE)

}  // namespace impactsim::core
