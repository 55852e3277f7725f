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

// The workspace's types for an arm of N joints: fixed-size when N is a
// compile-time number (the fast path of 2…7 joints), fixed-capacity
// (kMaxJoints) when N is Eigen::Dynamic. With N = Dynamic they are exactly
// JointVec, JointMat, TaskJointMat and PointList.
template <int N>
struct ArmSizes {
  static constexpr int max = N == Eigen::Dynamic ? kMaxJoints : N;
  static constexpr int points = N == Eigen::Dynamic ? Eigen::Dynamic : N + 1;
  using Vec = Eigen::Matrix<double, N, 1, Eigen::ColMajor, max, 1>;
  using Mat = Eigen::Matrix<double, N, N, Eigen::ColMajor, max, max>;
  using Task = Eigen::Matrix<double, 2, N, Eigen::ColMajor, 2, max>;
  using Points = Eigen::Matrix<double, 2, points, Eigen::ColMajor, 2, max + 1>;
  using JointTask = Eigen::Matrix<double, N, 2, Eigen::ColMajor, max, 2>;  // n × 2
};

// Workspace for one arm. Sized once; every function below reuses it.
// ArmData (N = Dynamic) is the one every part of the core reads;
// ArmDataT<2…7> is the fixed-size plant's (see plant.hpp) and the
// fixed-size controller's (controller.hpp). The functions below are one
// algorithm for both.
template <int N>
struct ArmDataT {
  using Vec = typename ArmSizes<N>::Vec;
  using Mat = typename ArmSizes<N>::Mat;
  using Task = typename ArmSizes<N>::Task;
  using Points = typename ArmSizes<N>::Points;

  explicit ArmDataT(const ArmModel& model);

  int n;
  // Kinematics (kinematics()).
  Vec abs_angle;   // φ_i = θ_1 + … + θ_i
  Points joints;   // p_0 (base) … p_n (tip)
  Task axes;       // (cos φ_i, sin φ_i): the unit vector along link i
  Task coms;       // centre of mass of each link
  Task jacobian;   // J, eq. 2
  // Velocity-dependent kinematics (velocities()).
  Vec abs_rate;     // ω_i = θ̇_1 + … + θ̇_i
  Vec2 jdot_qdot = Vec2::Zero();  // J̇θ̇
  // Dynamics (dynamics()).
  Mat mass;  // M(θ), eq. 4
  Vec bias;  // N(θ, θ̇): Coriolis, centripetal and gravity torques
  CholeskyFactorT<N> mass_factor;  // M = Uᵀ D U

  // Scratch for the recursive algorithms (every one writes it before it
  // reads it): the linear acceleration of each centre of mass.
  Task scratch_acc;

  // Every field but the scratch, from a workspace of another size for the
  // same arm (the fixed-size plant hands its results to the controller's
  // workspace).
  template <int M>
  void assign(const ArmDataT<M>& other);
};

using ArmData = ArmDataT<Eigen::Dynamic>;

// Joint and centre-of-mass positions and the tip Jacobian J(θ).
template <int N>
void kinematics(const ArmModel& model, ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta);
// The absolute rates ω_i and J̇θ̇. Needs kinematics() first.
template <int N>
void velocities(const ArmModel& model, ArmDataT<N>& data,
                const typename ArmSizes<N>::Vec& theta_dot);
// M(θ) and N(θ, θ̇) from Lagrange's equations in the absolute angles (the
// chain's constants, chain_dynamics.hpp) carried to the joint angles, plus
// the Cholesky factor of M. Needs kinematics() (the axes) and velocities()
// (the absolute rates) first.
template <int N>
void dynamics(const ArmModel& model, ArmDataT<N>& data);
// kinematics + velocities + dynamics.
template <int N>
void compute_all(const ArmModel& model, ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta,
                 const typename ArmSizes<N>::Vec& theta_dot);

// The same at a θ near that of `near` (a workspace compute_all left, not
// `data`), each link's sine and cosine rotated from near's (sin_cos_near,
// sincos.hpp, where an absolute angle is within kNearAngle of near's; the
// RK4 stages of chain_dynamics.hpp do the same): compute_all's workspace to
// round-off (its bits where every angle is farther than kNearAngle). A
// predicted state near the actual one.
template <int N>
void compute_all_near(const ArmModel& model, ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta,
                      const typename ArmSizes<N>::Vec& theta_dot, const ArmDataT<N>& near);

// Recursive Newton-Euler inverse dynamics: τ = M(θ)θ̈ + N(θ, θ̇). Needs
// kinematics() and velocities() at (θ, θ̇) first.
template <int N>
void inverse_dynamics(const ArmModel& model, ArmDataT<N>& data,
                      const typename ArmSizes<N>::Vec& theta_ddot, bool with_gravity,
                      typename ArmSizes<N>::Vec& tau);

// θ̈ = M⁻¹(τ − N). Needs dynamics() first.
template <int N>
void forward_dynamics(const ArmDataT<N>& data, const typename ArmSizes<N>::Vec& tau,
                      typename ArmSizes<N>::Vec& theta_ddot);

// The sizes compiled (explicitly instantiated in arm.cpp, and in the
// controller's files): the generic one and the fixed sizes of the fast path.
inline constexpr int kMinFixedJoints = 2;
inline constexpr int kMaxFixedJoints = 7;
// X(N) for every size compiled, the generic one first.
#define IMPACTSIM_FOR_EACH_ARM_SIZE(X) X(Eigen::Dynamic) X(2) X(3) X(4) X(5) X(6) X(7)

// Tip position only (no workspace needed): x = f(θ), eq. 1.
Vec2 tip_position(const ArmModel& model, const JointVec& theta);
// The same with the joint count N known at compile time (N = model.dof()).
template <int N>
Vec2 sized_tip_position(const ArmModel& model, const JointVec& theta);

// Smallest singular value of the 2 × n task Jacobian, from its Gram matrix J Jᵀ.
double sigma_min_of_gram(const Mat2& gram);
template <typename Jacobian>
double jacobian_sigma_min(const Jacobian& jacobian) {
  Mat2 gram;
  ordered_matrix_product(jacobian, jacobian.transpose(), gram);
  return sigma_min_of_gram(gram);
}

}  // namespace impactsim::core
