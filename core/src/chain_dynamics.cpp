#include "impactsim/core/chain_dynamics.hpp"

#include <limits>

#include "impactsim/core/sincos.hpp"

namespace impactsim::core {

template <int N>
ChainDynamicsT<N>::ChainDynamicsT(const ArmModel& model)
    : n_(model.dof()),
      length_(Vec::Zero(n_)),
      moment_(Vec::Zero(n_)),
      gravity_(model.gravity),
      gravity_on_(model.gravity != Vec2::Zero()),
      mass_(Mat::Zero(n_, n_)) {
  Vec diagonal(n_);
  chain_constants<N>(model, n_, length_, moment_, diagonal);
  for (int k = 0; k < n_; ++k) mass_(k, k) = diagonal[k];
  inv_first_pivot_ = n_ > 0 && diagonal[0] > 0.0 ? 1.0 / diagonal[0] : 0.0;  // else compute() refuses M_φ
}

template <int N>
bool ChainDynamicsT<N>::acceleration(const Vec& theta, const Vec& theta_dot, const Vec& tau,
                                     const ArmDataT<N>& near, Vec& theta_ddot) {
  const int n = size();
  const bool rotate = near.n == n_;
  // Locals, not members: the compiler keeps them in registers (a member
  // might alias θ̈'s stores).
  typename ArmSizes<N>::Task axes(2, n);
  Vec rate_sq(n), force(n);
  double phi = 0.0, omega = 0.0;
  for (int k = 0; k < n; ++k) {
    phi += theta[k];
    omega += theta_dot[k];
    rate_sq[k] = omega * omega;
    if (rotate)
      sin_cos_near(phi, near.abs_angle[k], near.axes(1, k), near.axes(0, k), axes(1, k), axes(0, k));
    else
      sin_cos(phi, axes(1, k), axes(0, k));
  }
  chain_terms<N>(n, length_, moment_, gravity_, gravity_on_, axes, rate_sq, mass_, force);
  // The factor on the stack: only this solve needs it.
  CholeskyFactorT<N> factor(n);
  if (!factor.compute(mass_, &inv_first_pivot_)) {
    theta_ddot.setConstant(n, std::numeric_limits<double>::quiet_NaN());
    return false;
  }
  // τ_φ − f, then φ̈ = M_φ⁻¹(τ_φ − f) and θ̈ its differences.
  for (int k = 0; k < n; ++k) force[k] = tau[k] - (k + 1 < n ? tau[k + 1] : 0.0) - force[k];
  factor.solve_in_place(force);
  theta_ddot.resize(n);
  theta_ddot[0] = force[0];
  for (int k = 1; k < n; ++k) theta_ddot[k] = force[k] - force[k - 1];
  return true;
}

#define IMPACTSIM_CHAIN_SIZE(N) template class ChainDynamicsT<N>;
IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_CHAIN_SIZE)
#undef IMPACTSIM_CHAIN_SIZE

}  // namespace impactsim::core
