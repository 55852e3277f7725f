// θ̈ = M⁻¹(τ − N) of a planar chain in its absolute angles φ_i = θ_1 + … + θ_i:
// what an RK4 stage needs, and nothing else (no joint positions, no
// Jacobian, no point velocities).
//
// In the absolute angles the kinetic energy is ½ Σ_kl D_kl cos(φ_k − φ_l) ω_k ω_l
// with constants of the arm alone,
//   D_kk = I_k + m_k c_k² + m_{>k} ℓ_k²,   D_kl = ℓ_k e_l (k < l),
//   e_l  = m_l c_l + m_{>l} ℓ_l            (link l's and the outer links' first moment about joint l)
// (c_k the centre of mass's distance from joint k, m_{>k} the mass of links
// k+1…n-1), and Lagrange's equations are
//   M_φ φ̈ + h + g = τ_φ,  M_φ,kl = D_kl cos(φ_k − φ_l),
//   h_k = Σ_l D_kl sin(φ_k − φ_l) ω_l²,   g_k = e_k (g_x sin φ_k − g_y cos φ_k),
//   τ_φ,k = τ_k − τ_k+1                     (a joint's torque acts on its two links),
// then θ̈_k = φ̈_k − φ̈_k−1. M_φ's diagonal is constant and the velocity
// terms are centripetal only: a stage costs the sines and cosines of the
// angles, n(n−1)/2 products of pairs and one n × n solve. The same equations
// as dynamics() + forward_dynamics() (arm.hpp, the recursive algorithms the
// controller's workspace keeps), to round-off: chain_dynamics_test holds them
// to 1e-11 on random arms with gravity.
#pragma once

#include "impactsim/core/arm.hpp"
#include "impactsim/core/cholesky.hpp"

namespace impactsim::core {

template <int N>
class ChainDynamicsT {
 public:
  using Vec = typename ArmSizes<N>::Vec;
  using Mat = typename ArmSizes<N>::Mat;

  explicit ChainDynamicsT(const ArmModel& model);

  // θ̈ at (θ, θ̇) under τ. Each link's sine and cosine is rotated from
  // `near`'s (sin_cos_near: a workspace compute_all left at nearby angles),
  // or evaluated whole where its angle is farther than kNearAngle from
  // near's or near is another arm's. False, θ̈ NaN, where M_φ is not
  // positive definite (a non-finite state, or an arm validation refuses).
  bool acceleration(const Vec& theta, const Vec& theta_dot, const Vec& tau, const ArmDataT<N>& near,
                    Vec& theta_ddot);

 private:
  int size() const { return N == Eigen::Dynamic ? n_ : N; }

  int n_;
  Mat coefficient_;  // D (symmetric)
  Vec moment_;       // e
  Vec2 gravity_;
  bool gravity_on_;
  // The stage's M_φ (its diagonal D's) and factor.
  Mat mass_;
  CholeskyFactorT<N> factor_;
};

using ChainDynamics = ChainDynamicsT<Eigen::Dynamic>;

}  // namespace impactsim::core
