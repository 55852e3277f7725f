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
// angles, n(n−1)/2 products of pairs and one n × n solve. dynamics() (arm.hpp)
// takes M and N from the same equations for the controller's workspace, in
// the joint angles; chain_dynamics_test holds the stage to it to 1e-11 on
// random arms with gravity, and recursive Newton-Euler (inverse_dynamics)
// gives back τ from the stage's θ̈.
#pragma once

#include "impactsim/core/arm.hpp"
#include "impactsim/core/cholesky.hpp"

namespace impactsim::core {

// The parts both take the equations from (dynamics() and ChainDynamicsT):
// each link's length ℓ_k, e_k and D_kk.
template <int N>
void chain_constants(const ArmModel& model, int n, typename ArmSizes<N>::Vec& length,
                     typename ArmSizes<N>::Vec& moment, typename ArmSizes<N>::Vec& diagonal) {
  double outer_mass = 0.0;  // m_{>k}
  for (int k = n - 1; k >= 0; --k) {
    const Link& link = model.links[k];
    length[k] = link.length;
    moment[k] = link.mass * link.com + outer_mass * link.length;
    diagonal[k] = link.inertia + link.mass * link.com * link.com + outer_mass * link.length * link.length;
    outer_mass += link.mass;
  }
}

// M_φ's lower triangle off its diagonal and f = h + g, from each link's
// unit vector (cos φ_k, sin φ_k) and ω_k², under gravity g (none when
// `gravity` is false).
template <int N>
void chain_terms(int n, const typename ArmSizes<N>::Vec& length, const typename ArmSizes<N>::Vec& moment,
                 const Vec2& g, bool gravity, const typename ArmSizes<N>::Task& axes,
                 const typename ArmSizes<N>::Vec& rate_sq, typename ArmSizes<N>::Mat& m_phi,
                 typename ArmSizes<N>::Vec& force) {
  for (int k = 0; k < n; ++k) force[k] = gravity ? moment[k] * (g.x() * axes(1, k) - g.y() * axes(0, k)) : 0.0;
  for (int l = 1; l < n; ++l) {
    for (int k = 0; k < l; ++k) {
      const double d = length[k] * moment[l];
      const double c = axes(0, k) * axes(0, l) + axes(1, k) * axes(1, l);  // cos(φ_k − φ_l)
      const double s = axes(1, k) * axes(0, l) - axes(0, k) * axes(1, l);  // sin(φ_k − φ_l)
      m_phi(l, k) = d * c;
      const double ds = d * s;
      force[k] += ds * rate_sq[l];
      force[l] -= ds * rate_sq[k];
    }
  }
}

template <int N>
class ChainDynamicsT {
 public:
  using Vec = typename ArmSizes<N>::Vec;
  using Mat = typename ArmSizes<N>::Mat;

  explicit ChainDynamicsT(const ArmModel& model);

  // θ̈ at (θ, θ̇) under τ. Each link's sine and cosine is rotated from
  // `near`'s (sin_cos_near: a workspace compute_all left at nearby angles),
  // or evaluated whole where its angle is farther than kNearAngle from
  // near's or near is another arm's. False, θ̈ NaN, only where M_φ is not
  // positive definite (a non-finite θ with two or more joints, or an arm
  // validation refuses); a non-finite θ̇ or τ gives a non-finite θ̈ and true
  // (the simulator's finite check ends such a run), never a finite one.
  bool acceleration(const Vec& theta, const Vec& theta_dot, const Vec& tau, const ArmDataT<N>& near,
                    Vec& theta_ddot);

 private:
  int size() const { return N == Eigen::Dynamic ? n_ : N; }

  int n_;
  Vec length_, moment_;  // ℓ, e
  Vec2 gravity_;
  bool gravity_on_;
  Mat mass_;  // the stage's M_φ, its diagonal the D_kk
  double inv_first_pivot_;  // 1 / D_00: M_φ's first pivot is constant
};

using ChainDynamics = ChainDynamicsT<Eigen::Dynamic>;

}  // namespace impactsim::core
