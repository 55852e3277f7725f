#include "impactsim/core/term_kernels.hpp"

namespace impactsim::core {

// θ̈h3 = −Kd·θ̇h (not in the paper). θ̇h·θ̈h3 = −Kd‖θ̇h‖² ≤ 0, so "switched"
// and "always" add it alike; with Kd = 0 it is zero and never added.
template <int N>
bool damping_term(const TermInputsT<N>& in, ControlOutputT<N>& out, typename ArmSizes<N>::Vec& acc) {
  acc = -in.config.null_damping * out.thetadot_null;
  return in.config.null_damping > 0.0;
}

IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_DAMPING_TERM_SIZE)

}  // namespace impactsim::core
