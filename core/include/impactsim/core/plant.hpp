// The arm's dynamics as the simulator evaluates them: the workspace the
// controller reads at a control instant, and the integrator's step under a
// zero-order hold, whose stages need only θ̈ = M⁻¹(τ − N).
//
// Two paths, chosen once per run (the simulator is compiled at each size):
// a compile-time-sized one for arms of kMinFixedJoints…kMaxFixedJoints
// joints (fixed-size Eigen types, loops the compiler unrolls) and the
// generic fixed-capacity one (N = Eigen::Dynamic) for every other arm. Both
// run the same algorithms (arm.hpp's for the workspace, chain_dynamics.hpp's
// for the stages); they differ only in how the compiler
// orders the floating-point operations, and so, for an angle within
// round-off of kNearAngle from its reference, in whether sin_cos_near
// rotates or evaluates it whole (an ulp either way; tests hold the paths
// to 1e-12).
#pragma once

#include "impactsim/core/arm.hpp"
#include "impactsim/core/chain_dynamics.hpp"
#include "impactsim/core/rk4.hpp"

namespace impactsim::core {

enum class DynamicsPath {
  fastest,  // fixed-size where the arm's size has one, generic otherwise
  generic,  // always the fixed-capacity path (the reference)
};

// The size a run of `model` on `path` is compiled at: its joint count on the
// fixed-size path, Eigen::Dynamic otherwise.
inline int plant_size(const ArmModel& model, DynamicsPath path) {
  const int n = model.dof();
  return path == DynamicsPath::fastest && n >= kMinFixedJoints && n <= kMaxFixedJoints ? n : Eigen::Dynamic;
}

// The plant at size N. `model` must outlive it.
template <int N>
class PlantT {
 public:
  using Vec = typename ArmSizes<N>::Vec;
  using Data = ArmDataT<N>;

  explicit PlantT(const ArmModel& model) : model_(model), chain_(model) {}

  // kinematics + velocities + dynamics at (θ, θ̇), into `data`.
  void compute_all(const Vec& theta, const Vec& theta_dot, Data& data) const {
    core::compute_all(model_, data, theta, theta_dot);
  }
  // The same near another workspace's angles (compute_all_near): not the
  // tip's bits (tip() is compute_all's).
  void compute_all_near(const Vec& theta, const Vec& theta_dot, const Data& near, Data& data) const {
    core::compute_all_near(model_, data, theta, theta_dot, near);
  }
  // One classical RK4 step of length h from (θ, θ̇), whose θ̈ is a0, with τ
  // held over the step: the simulator's integrator under a zero-order hold
  // (its stages' θ̈ in the absolute angles, chain_dynamics.hpp: the same
  // θ̈ as compute_all + forward_dynamics to round-off, for a third of their
  // instructions). `near` is a workspace at angles near θ's (the
  // simulator's, at the step's start or at its end): every stage's sines
  // and cosines are rotated from near's, each evaluated whole where a
  // stage's angle is farther than kNearAngle from near's. The step is the
  // textbook RK4 step to round-off, whichever workspace `near` is; only its
  // last bits depend on it.
  void rk4(const Vec& theta, const Vec& theta_dot, const Vec& a0, const Vec& tau, double h, const Data& near,
           Vec& theta_out, Vec& theta_dot_out) {
    rk4_step(
        theta, theta_dot, a0, h,
        [this, &tau, &near](const Vec& th, const Vec& thd, double, Vec& acc) {
          chain_.acceleration(th, thd, tau, near, acc);
        },
        theta_out, theta_dot_out);
  }
  // θ̈ = M⁻¹(τ − N) from `data` (as compute_all left it).
  void forward_dynamics(const Data& data, const Vec& tau, Vec& theta_ddot) const {
    core::forward_dynamics(data, tau, theta_ddot);
  }
  // The tip at θ (eq. 1): the same bits as compute_all's joints.col(n).
  Vec2 tip(const JointVec& theta) const { return sized_tip_position<N>(model_, theta); }

  const ArmModel& model() const { return model_; }

 private:
  const ArmModel& model_;
  ChainDynamicsT<N> chain_;  // the RK4 stages' θ̈, in the absolute angles
};

}  // namespace impactsim::core
