#include "impactsim/core/chain_dynamics.hpp"

#include <limits>

#include "impactsim/core/sincos.hpp"

namespace impactsim::core {

template <int N>
ChainDynamicsT<N>::ChainDynamicsT(const ArmModel& model)
    : n_(model.dof()),
      coefficient_(Mat::Zero(n_, n_)),
      moment_(Vec::Zero(n_)),
      gravity_(model.gravity),
      gravity_on_(model.gravity != Vec2::Zero()),
      mass_(Mat::Zero(n_, n_)),
      factor_(n_) {
  double outer_mass = 0.0;  // m_{>k}
  for (int k = n_ - 1; k >= 0; --k) {
    const Link& link = model.links[k];
    moment_[k] = link.mass * link.com + outer_mass * link.length;
    coefficient_(k, k) = link.inertia + link.mass * link.com * link.com + outer_mass * link.length * link.length;
    outer_mass += link.mass;
  }
  for (int l = 0; l < n_; ++l)
    for (int k = 0; k < l; ++k) coefficient_(k, l) = coefficient_(l, k) = model.links[k].length * moment_[l];
  for (int k = 0; k < n_; ++k) mass_(k, k) = coefficient_(k, k);
}

template <int N>
bool ChainDynamicsT<N>::acceleration(const Vec& theta, const Vec& theta_dot, const Vec& tau,
                                     const ArmDataT<N>& near, Vec& theta_ddot) {
  const int n = size();
  const bool rotate = near.n == n_;
  // Locals, not members: the compiler keeps them in registers (a member
  // might alias θ̈'s stores).
  Vec sin_phi(n), cos_phi(n), rate_sq(n), rhs(n);
  double phi = 0.0, omega = 0.0;
  for (int k = 0; k < n; ++k) {
    phi += theta[k];
    omega += theta_dot[k];
    rate_sq[k] = omega * omega;
    if (rotate)
      sin_cos_near(phi, near.abs_angle[k], near.axes(1, k), near.axes(0, k), sin_phi[k], cos_phi[k]);
    else
      sin_cos(phi, sin_phi[k], cos_phi[k]);
  }
  // τ_φ − g − h, h's pairs (k, l) and (l, k) from one sine of φ_k − φ_l.
  for (int k = 0; k < n; ++k) rhs[k] = tau[k] - (k + 1 < n ? tau[k + 1] : 0.0);
  if (gravity_on_)
    for (int k = 0; k < n; ++k) rhs[k] -= moment_[k] * (gravity_.x() * sin_phi[k] - gravity_.y() * cos_phi[k]);
  for (int l = 1; l < n; ++l) {
    for (int k = 0; k < l; ++k) {
      const double d = coefficient_(k, l);
      const double c = cos_phi[k] * cos_phi[l] + sin_phi[k] * sin_phi[l];  // cos(φ_k − φ_l)
      const double s = sin_phi[k] * cos_phi[l] - cos_phi[k] * sin_phi[l];  // sin(φ_k − φ_l)
      mass_(l, k) = d * c;
      const double ds = d * s;
      rhs[k] -= ds * rate_sq[l];
      rhs[l] += ds * rate_sq[k];
    }
  }
  if (!factor_.compute(mass_)) {
    theta_ddot.setConstant(n, std::numeric_limits<double>::quiet_NaN());
    return false;
  }
  factor_.solve_in_place(rhs);  // φ̈
  theta_ddot.resize(n);
  theta_ddot[0] = rhs[0];
  for (int k = 1; k < n; ++k) theta_ddot[k] = rhs[k] - rhs[k - 1];
  return true;
}

#define IMPACTSIM_CHAIN_SIZE(N) template class ChainDynamicsT<N>;
IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_CHAIN_SIZE)
#undef IMPACTSIM_CHAIN_SIZE

}  // namespace impactsim::core
