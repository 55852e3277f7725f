#include "impactsim/core/term_kernels.hpp"

namespace impactsim::core {

namespace {
// |∂H/∂θ_i| ≤ this · H (per radian) counts as a stationary point of H.
constexpr double kStationaryGradient = 1e-12;
}  // namespace

// eqs. 32, 36: θ̈h2 = κp, p = (I − J⁺J)M⁻¹∇H, with κ fixed or bounded
// (eqs. 33-35). Needs out.h and out.grad_h (eq. 28) and, for eq. 34 as
// printed, the torque term's acceleration.
template <int N>
bool impact_term(const TermInputsT<N>& in, ControlOutputT<N>& out, typename ArmSizes<N>::Vec& acc) {
  using Vec = typename ArmSizes<N>::Vec;
  const int n = in.data.n;
  // At a stationary point of H (the paper's θ0 is one) the computed gradient
  // is round-off; treat it as zero rather than let κ amplify noise.
  if (!in.normal || out.grad_h.cwiseAbs().maxCoeff() <= kStationaryGradient * out.h) {
    out.impact_direction.setZero(n);
  } else {
    const Vec inv_mass_grad = in.data.mass_factor.solve(out.grad_h);
    ordered_product(in.projector, inv_mass_grad, out.impact_direction);
  }

  // eqs. 33-35 as printed: with θ̈m + θ̈h1 whatever branch is taken
  // (reported; reported_kappa_bound() is the same).
  if (in.report_kappa_bound) {
    out.kappa_bound = reported_kappa_bound<N>(in.data.mass, in.data.bias, out, in.torque_limit_sq);
  } else {
    out.kappa_bound = KappaBound{};
  }
  out.kappa = in.config.kappa;
  if (in.config.kappa_mode == KappaMode::bounded) {
    // The bound that holds by construction: against the command actually
    // built so far (θ̈m and the terms added before this one).
    out.kappa = bounded_kappa<N>(in.data.mass, in.data.bias, out.impact_direction, in.committed,
                              in.config.torque_limit, in.torque_limit_sq, in.config.kappa,
                              in.config.kappa_fraction);
  }
  acc = out.kappa * out.impact_direction;
  return in.normal.has_value();
}

IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_IMPACT_TERM_SIZE)

}  // namespace impactsim::core
