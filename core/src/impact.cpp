#include "impactsim/core/impact.hpp"

namespace impactsim::core {

double impact_measure(const ArmData& data, const Vec2& normal) {
  JointVec w = data.jacobian.transpose() * normal;
  JointVec y = data.mass_factor.solve(w);
  return w.dot(y);
}

template <int N>
void impact_model(const ArmModel& model, const ArmDataT<N>& data, const Vec2& normal,
                  ImpactModelT<N>& out) {
  using Vec = typename ArmSizes<N>::Vec;
  const int n = N == Eigen::Dynamic ? data.n : N;
  const Vec w = data.jacobian.transpose() * normal;  // Jᵀn
  out.inv_inertia_normal = data.mass_factor.solve(w);  // y = M⁻¹Jᵀn
  const Vec& y = out.inv_inertia_normal;
  out.h = ordered_dot(w, y);

  // Point velocities when the joints move with velocity y.
  typename ArmSizes<N>::Points joint_vel(2, n + 1);
  joint_vel.col(0).setZero();
  double omega = 0.0;
  Vec2 v = Vec2::Zero();
  // Linear momentum of links k..n, accumulated from the tip inwards below.
  typename ArmSizes<N>::Task com_momentum(2, n);
  for (int i = 0; i < n; ++i) {
    omega += y[i];
    const Vec2 base = data.joints.col(i);
    com_momentum.col(i) = model.links[i].mass * (v + omega * perp(data.coms.col(i) - base));
    v += omega * perp(data.joints.col(i + 1) - base);
    joint_vel.col(i + 1) = v;
  }
  const Vec2 tip_vel = joint_vel.col(n);
  out.grad_h.resize(n);
  Vec2 momentum = Vec2::Zero();
  for (int k = n - 1; k >= 0; --k) {
    momentum += com_momentum.col(k);
    const Vec2 v_k = joint_vel.col(k);
    out.grad_h[k] = 2.0 * normal.dot(perp(tip_vel - v_k)) + 2.0 * cross2(v_k, momentum);
  }
}

#define IMPACTSIM_IMPACT_SIZE(N) \
  template void impact_model<N>(const ArmModel&, const ArmDataT<N>&, const Vec2&, ImpactModelT<N>&);
IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_IMPACT_SIZE)
#undef IMPACTSIM_IMPACT_SIZE

double impulse_magnitude(double h, const Vec2& tip_velocity, const Wall& wall) {
  // eq. 27
  return -(1.0 + wall.restitution) * tip_velocity.dot(wall.normal) / h;
}

JointVec velocity_jump(const ImpactModel& impact, double impulse) {
  // eqs. 20 and 26: Δθ̇ = M⁻¹ Jᵀ n F̂
  return impact.inv_inertia_normal * impulse;
}

}  // namespace impactsim::core
