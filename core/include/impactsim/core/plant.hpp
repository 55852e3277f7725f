// The arm's dynamics as the simulator evaluates them: the workspace the
// controller reads at a control instant, and the integrator's step under a
// zero-order hold, whose stages need only θ̈ = M⁻¹(τ − N).
//
// Two paths, chosen once per run: a compile-time-sized one for arms of
// kMinFixedJoints…kMaxFixedJoints joints (fixed-size Eigen types, loops the
// compiler unrolls) and the generic fixed-capacity one for every other arm.
// Both run the same algorithms of arm.hpp; they differ only in how the
// compiler orders the floating-point operations (tests hold them to 1e-12).
#pragma once

#include <memory>

#include "impactsim/core/arm.hpp"

namespace impactsim::core {

enum class DynamicsPath {
  fastest,  // fixed-size where the arm's size has one, generic otherwise
  generic,  // always the fixed-capacity path (the reference)
};

class Plant {
 public:
  virtual ~Plant() = default;
  // kinematics + velocities + dynamics at (θ, θ̇), into `data`.
  virtual void compute_all(const JointVec& theta, const JointVec& theta_dot, ArmData& data) = 0;
  // One classical RK4 step of length h from (θ, θ̇), whose θ̈ is a0, with τ
  // held over the step: the simulator's integrator under a zero-order hold.
  virtual void rk4(const JointVec& theta, const JointVec& theta_dot, const JointVec& a0,
                   const JointVec& tau, double h, JointVec& theta_out, JointVec& theta_dot_out) = 0;
  // θ̈ = M⁻¹(τ − N) from `data` (as compute_all left it), and the tip's
  // position at θ (eq. 1): arm.hpp's forward_dynamics and tip_position, at
  // the plant's size.
  virtual void forward_dynamics(const ArmData& data, const JointVec& tau, JointVec& theta_ddot) = 0;
  virtual Vec2 tip(const JointVec& theta) const = 0;
  // True on the compile-time-sized path.
  virtual bool fixed_size() const = 0;

  // The plant of `model` on `path`. `model` must outlive it.
  static std::unique_ptr<Plant> make(const ArmModel& model, DynamicsPath path);
};

}  // namespace impactsim::core
