#include "impactsim/core/term_kernels.hpp"

namespace impactsim::core {

// eq. 30: θ̈h1 = −(I − J⁺J)M⁻¹N
template <int N>
bool torque_term(const TermInputsT<N>& in, ControlOutputT<N>& /*out*/, typename ArmSizes<N>::Vec& acc) {
  const typename ArmSizes<N>::Vec inv_mass_bias = in.data.mass_factor.solve(in.data.bias);
  ordered_product(in.projector, inv_mass_bias, acc);
  acc = -acc;
  return true;
}

IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_TORQUE_TERM_SIZE)

}  // namespace impactsim::core
