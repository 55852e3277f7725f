// Walker's impulsive contact model (Section 3 of Chung et al., eqs. 20-28).
#pragma once

#include "impactsim/core/arm.hpp"

namespace impactsim::core {

// A planar wall: the line through `point` with unit `normal` pointing into
// free space. The tip is free while (x − point)·normal > 0.
struct Wall {
  Vec2 point = Vec2(1.0, 0.0);
  Vec2 normal = Vec2(-1.0, 0.0);
  double restitution = 0.9;  // e ∈ [0, 1]

  double signed_distance(const Vec2& x) const { return normal.dot(x - point); }
};

// Quantities of the impact model at one configuration, for one normal.
// N as in ArmDataT (ImpactModel: N = Dynamic).
template <int N>
struct ImpactModelT {
  using Vec = typename ArmSizes<N>::Vec;
  double h = 0.0;          // eq. 28: H = nᵀ J M⁻¹ Jᵀ n
  Vec grad_h;              // ∇H(θ), analytic
  Vec inv_inertia_normal;  // M⁻¹ Jᵀ n: joint velocity change per unit impulse
};
using ImpactModel = ImpactModelT<Eigen::Dynamic>;

// eq. 28: H(θ) = nᵀ J M⁻¹ Jᵀ n. Needs kinematics() and dynamics().
double impact_measure(const ArmData& data, const Vec2& normal);

// H and its analytic gradient. Needs kinematics() and dynamics(); does not
// modify data.
//
// With y = M⁻¹Jᵀn fixed, H = 2 nᵀ J y − yᵀ M y, and the derivative of either
// term with respect to θ_k is a rigid rotation of links k..n about joint k:
//   ∂(J y)/∂θ_k     = ẑ × (v_tip − v_k)
//   ∂(yᵀMy)/∂θ_k    = −2 (v_k × P_k)
// where v are the point velocities and P_k the linear momentum of links k..n
// when the joints move with velocity y. Hence
//   ∂H/∂θ_k = 2 nᵀ ẑ×(v_tip − v_k) + 2 v_k × P_k.
// For every size of arm.hpp.
template <int N>
void impact_model(const ArmModel& model, const ArmDataT<N>& data, const Vec2& normal,
                  ImpactModelT<N>& out);

// eq. 27: magnitude of the impulse for pre-impact tip velocity ẋ; positive
// when the tip approaches the wall (ẋ·n < 0). Units N·s.
double impulse_magnitude(double h, const Vec2& tip_velocity, const Wall& wall);

// eqs. 20/22/26: Δθ̇ = M⁻¹ Jᵀ n F̂.
JointVec velocity_jump(const ImpactModel& impact, double impulse);

}  // namespace impactsim::core
