// Planar serial arm of revolute joints: model, workspace, kinematics and
// dynamics (eqs. 1-4 of Chung et al.).
//
// Joint angles are relative: θ_i is measured from link i-1 (θ_1 from the base
// x axis). Model/data split as in Pinocchio: ArmModel is immutable, ArmData
// is the workspace the functions below fill in and reuse.
#pragma once

#include <limits>
#include <vector>

#include "impactsim/core/cholesky.hpp"
#include "impactsim/core/types.hpp"

namespace impactsim::core {

struct Link {
  double length = 1.0;
  double mass = 10.0;
  double com = 0.5;             // centre of mass distance from the link's joint, m
  double inertia = 10.0 / 12.0;  // centroidal moment of inertia, kg·m²
  // The joint's (relative) angle range, rad. Not enforced: the run-health
  // monitor counts and warns about periods outside it.
  double angle_min = -std::numeric_limits<double>::infinity();
  double angle_max = std::numeric_limits<double>::infinity();
  // Bounds on what an impact does to the joint (after Wang & Kheddar): its
  // speed just after the impact, |θ̇⁺_i| (rad/s), and its impulsive torque,
  // |(Jᵀn F)_i| (N·m·s). Not enforced: impacts over them are counted and
  // warned about. Infinite: no bound.
  double impact_speed_limit = std::numeric_limits<double>::infinity();
  double impulse_limit = std::numeric_limits<double>::infinity();
  // A thin uniform rod: com = l/2, inertia = m·l²/12.
  static Link rod(double length, double mass);
};

struct ArmModel {
  std::vector<Link> links;
  Vec2 gravity = Vec2::Zero();  // m/s², acceleration of gravity in the base frame

  int dof() const { return static_cast<int>(links.size()); }
  // A planar arm with 2-D tip task is redundant only with 3 or more joints.
  bool redundant() const { return dof() > 2; }
  // The paper's arm: 3 thin rods of 1 m and 10 kg, no gravity.
  static ArmModel paper();
};

// Workspace for one arm. Sized once; every function below reuses it.
struct ArmData {
  explicit ArmData(const ArmModel& model);

  int n;
  // Kinematics (kinematics()).
  JointVec abs_angle;     // φ_i = θ_1 + … + θ_i
  PointList joints;       // p_0 (base) … p_n (tip)
  TaskJointMat coms;      // centre of mass of each link
  TaskJointMat jacobian;  // J, eq. 2
  // Velocity-dependent kinematics (velocities()).
  JointVec abs_rate;       // ω_i = θ̇_1 + … + θ̇_i
  PointList joint_vel;     // velocity of p_0 … p_n
  TaskJointMat com_vel;    // velocity of each centre of mass
  Vec2 jdot_qdot = Vec2::Zero();  // J̇θ̇
  // Dynamics (dynamics()).
  JointMat mass;  // M(θ), eq. 4
  JointVec bias;  // N(θ, θ̇): Coriolis, centripetal and gravity torques
  CholeskyFactor mass_factor;  // M = L Lᵀ

  // Scratch for the recursive algorithms.
  TaskJointMat scratch_acc;  // linear acceleration of each centre of mass
  TaskJointMat scratch_force;
};

// Joint and centre-of-mass positions and the tip Jacobian J(θ).
void kinematics(const ArmModel& model, ArmData& data, const JointVec& theta);
// Joint and centre-of-mass velocities and J̇θ̇. Needs kinematics() first.
void velocities(const ArmModel& model, ArmData& data, const JointVec& theta_dot);
// M(θ) by the composite-rigid-body recursion and N(θ, θ̇) by recursive
// Newton-Euler with θ̈ = 0, plus the Cholesky factor of M. Needs kinematics()
// and velocities() first.
void dynamics(const ArmModel& model, ArmData& data);
// kinematics + velocities + dynamics.
void compute_all(const ArmModel& model, ArmData& data, const JointVec& theta,
                 const JointVec& theta_dot);

// Recursive Newton-Euler inverse dynamics: τ = M(θ)θ̈ + N(θ, θ̇). Needs
// kinematics() and velocities() at (θ, θ̇) first.
void inverse_dynamics(const ArmModel& model, ArmData& data, const JointVec& theta_ddot,
                      bool with_gravity, JointVec& tau);

// θ̈ = M⁻¹(τ − N). Needs dynamics() first.
void forward_dynamics(const ArmData& data, const JointVec& tau, JointVec& theta_ddot);

// Tip position only (no workspace needed): x = f(θ), eq. 1.
Vec2 tip_position(const ArmModel& model, const JointVec& theta);

// Smallest singular value of the 2 × n task Jacobian.
double jacobian_sigma_min(const TaskJointMat& jacobian);

}  // namespace impactsim::core
