#include "impactsim/core/chain_dynamics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "impactsim/core/sincos.hpp"
#include "test_arms.hpp"

namespace impactsim::core {
namespace {

// θ̈ = M⁻¹(τ − N) by compute_all and forward_dynamics (arm.hpp): the
// reference.
JointVec arm_acceleration(const ArmModel& arm, const JointVec& q, const JointVec& qd, const JointVec& tau) {
  ArmData data(arm);
  compute_all(arm, data, q, qd);
  JointVec acc(arm.dof());
  forward_dynamics(data, tau, acc);
  return acc;
}

double relative(const JointVec& a, const JointVec& b) { return (a - b).norm() / (1.0 + b.norm()); }

// τ = M θ̈ + N by recursive Newton-Euler (inverse_dynamics: no mass matrix,
// no absolute angles), the independent check.
JointVec newton_euler_torque(const ArmModel& arm, const JointVec& q, const JointVec& qd, const JointVec& acc) {
  ArmData data(arm);
  kinematics(arm, data, q);
  velocities(arm, data, qd);
  JointVec tau;
  inverse_dynamics(arm, data, acc, true, tau);
  return tau;
}

// The absolute-angle equations are arm.hpp's, and recursive Newton-Euler
// gives back the torque from their θ̈: on random arms of 1
// to kMaxJoints links, with and without gravity, at random states and
// torques, from a workspace at another state (every angle evaluated whole)
// and from one within kNearAngle (every angle rotated).
TEST(ChainDynamics, IsTheArmsAccelerationAndNewtonEulersOnRandomArms) {
  std::mt19937 rng(11);
  for (int n : {1, 2, 3, 4, 5, 7, 8, 12, 20, kMaxJoints}) {
    for (int trial = 0; trial < 20; ++trial) {
      SCOPED_TRACE(std::to_string(n) + " joints, trial " + std::to_string(trial));
      const ArmModel arm = testing::random_arm(n, rng, trial % 2 == 0);
      const JointVec q = testing::random_vec(n, rng, 3.0), qd = testing::random_vec(n, rng, 4.0),
                     tau = testing::random_vec(n, rng, 200.0);
      const JointVec expected = arm_acceleration(arm, q, qd, tau);
      ChainDynamics chain(arm);
      ArmData far(arm), near(arm);
      compute_all(arm, far, q + JointVec::Constant(n, 1.0), qd);
      compute_all(arm, near, q + testing::random_vec(n, rng, 0.9 * kNearAngle / n), qd);
      JointVec from_far, from_near;
      ASSERT_TRUE(chain.acceleration(q, qd, tau, far, from_far));
      ASSERT_TRUE(chain.acceleration(q, qd, tau, near, from_near));
      EXPECT_LT(relative(from_far, expected), 1e-11);
      EXPECT_LT(relative(from_near, expected), 1e-11);
      // A residual: to round-off of M θ̈ and N, not of τ (M is ill-conditioned on long arms).
      ArmData at(arm);
      compute_all(arm, at, q, qd);
      const double scale = 1.0 + tau.norm() + at.mass.norm() * from_near.norm() + at.bias.norm();
      EXPECT_LT((newton_euler_torque(arm, q, qd, from_near) - tau).norm(), 1e-13 * scale);
    }
  }
}

// Each term on its own, on the paper's arm (three 1 m, 10 kg rods): a
// torque alone at the shoulder, and at the elbow, of the straight arm at
// rest; the centripetal terms alone; gravity alone on the straight
// horizontal arm, and along it.
TEST(ChainDynamics, EachTermAloneMatchesTheArmsOnThePaperArm) {
  ArmModel arm = ArmModel::paper();
  ChainDynamics chain(arm);
  const ArmData fresh(arm);
  const JointVec zero = JointVec::Zero(3);
  JointVec acc;
  JointVec tau(3);
  tau << 30.0, 0.0, 0.0;
  ASSERT_TRUE(chain.acceleration(zero, zero, tau, fresh, acc));
  EXPECT_LT(relative(acc, arm_acceleration(arm, zero, zero, tau)), 1e-13);
  tau << 0.0, 30.0, 0.0;  // τ_φ = (−30, 30, 0): both links it acts between
  ASSERT_TRUE(chain.acceleration(zero, zero, tau, fresh, acc));
  EXPECT_LT(relative(acc, arm_acceleration(arm, zero, zero, tau)), 1e-13);
  EXPECT_LT(acc[0], 0.0);  // the upper arm turns back as the forearm is driven
  JointVec q(3), qd(3);
  q << 0.4, 1.1, -0.7;
  qd << 1.5, -2.0, 0.8;
  ASSERT_TRUE(chain.acceleration(q, qd, zero, fresh, acc));
  EXPECT_LT(relative(acc, arm_acceleration(arm, q, qd, zero)), 1e-13);
  EXPECT_GT(acc.norm(), 1.0);  // the centripetal terms are not zero here
  arm.gravity = Vec2(0.0, -9.81);
  ChainDynamics heavy(arm);
  ASSERT_TRUE(heavy.acceleration(zero, zero, zero, fresh, acc));
  EXPECT_LT(relative(acc, arm_acceleration(arm, zero, zero, zero)), 1e-13);
  EXPECT_LT(acc[0], -1.0);  // the straight arm falls
  // Gravity along the straight arm exerts no torque.
  arm.gravity = Vec2(-9.81, 0.0);
  ChainDynamics along(arm);
  ASSERT_TRUE(along.acceleration(zero, zero, zero, fresh, acc));
  EXPECT_LT(acc.norm(), 1e-15);
}

// Every fixed size gives the generic size's θ̈ to round-off.
TEST(ChainDynamics, EveryFixedSizeAgreesWithTheGenericOne) {
  std::mt19937 rng(12);
  for (int n = kMinFixedJoints; n <= kMaxFixedJoints; ++n) {
    for (int trial = 0; trial < 20; ++trial) {
      SCOPED_TRACE(std::to_string(n) + " joints, trial " + std::to_string(trial));
      const ArmModel arm = testing::random_arm(n, rng, trial % 2 == 0);
      const JointVec q = testing::random_vec(n, rng, 3.0), qd = testing::random_vec(n, rng, 4.0),
                     tau = testing::random_vec(n, rng, 200.0);
      const JointVec q_near = q + testing::random_vec(n, rng, 0.9 * kNearAngle / n);
      ArmData near(arm);
      compute_all(arm, near, q_near, qd);
      ChainDynamics generic(arm);
      JointVec expected;
      ASSERT_TRUE(generic.acceleration(q, qd, tau, near, expected));
      testing::at_size(n, [&](auto size) {
        constexpr int N = decltype(size)::value;
        using Vec = typename ArmSizes<N>::Vec;
        ArmDataT<N> near_fixed(arm);
        compute_all(arm, near_fixed, Vec(q_near), Vec(qd));
        ChainDynamicsT<N> fixed(arm);
        Vec acc;
        ASSERT_TRUE(fixed.acceleration(Vec(q), Vec(qd), Vec(tau), near_fixed, acc));
        EXPECT_LT(relative(JointVec(acc), expected), 1e-13);
      });
    }
  }
}

// The sines and cosines are the reference's rotated, not evaluated whole:
// from a reference whose axes point the other way (every link turned by π),
// θ̈ is that of the arm turned by π, whose gravity terms change sign. A
// reference of another arm's size, or one never computed (every φ = 0),
// still gives the right θ̈.
TEST(ChainDynamics, RotatesFromTheReferencesAxesAndFallsBackWhereItCannot) {
  std::mt19937 rng(13);
  for (int n : {2, 3, 6, 9}) {
    SCOPED_TRACE(std::to_string(n) + " joints");
    const ArmModel arm = testing::random_arm(n, rng, true);
    const JointVec q = testing::random_vec(n, rng, 0.9 * kNearAngle / n), qd = testing::random_vec(n, rng, 2.0),
                   tau = testing::random_vec(n, rng, 50.0);
    ChainDynamics chain(arm);
    ArmData fresh(arm);
    JointVec acc;
    ASSERT_TRUE(chain.acceleration(q, qd, tau, fresh, acc));
    EXPECT_LT(relative(acc, arm_acceleration(arm, q, qd, tau)), 1e-11);
    ArmData flipped = fresh;
    flipped.axes = -fresh.axes;
    ASSERT_TRUE(chain.acceleration(q, qd, tau, flipped, acc));
    JointVec turned = q;
    turned[0] += 3.14159265358979323846;
    EXPECT_LT(relative(acc, arm_acceleration(arm, turned, qd, tau)), 1e-11);
    const ArmData other(testing::random_arm(n + 1, rng, true));
    ASSERT_TRUE(chain.acceleration(q, qd, tau, other, acc));
    EXPECT_LT(relative(acc, arm_acceleration(arm, q, qd, tau)), 1e-11);
  }
}

// A non-finite angle gives a NaN θ̈ and false; a non-finite rate a
// non-finite θ̈: never a finite number.
TEST(ChainDynamics, ANonFiniteStateIsRefused) {
  const ArmModel arm = ArmModel::paper();
  ChainDynamics chain(arm);
  const ArmData fresh(arm);
  JointVec q = JointVec::Zero(3), acc;
  q[1] = std::nan("");
  EXPECT_FALSE(chain.acceleration(q, JointVec::Zero(3), JointVec::Zero(3), fresh, acc));
  EXPECT_TRUE(std::isnan(acc[0]));
  q[1] = 0.0;
  JointVec qd = JointVec::Zero(3);
  qd[2] = std::numeric_limits<double>::infinity();
  chain.acceleration(q, qd, JointVec::Zero(3), fresh, acc);
  EXPECT_FALSE(acc.allFinite());
}

// Arms the validation accepts beyond test_arms' (centres of mass at the
// joint, behind it and beyond the link's end, no centroidal inertia, gravity
// in any direction, masses over six decades): the stage's θ̈ and the
// workspace's M⁻¹(τ − N) both give τ back by recursive Newton-Euler, which
// shares no code with them.
TEST(ChainDynamics, OddArmsTheValidationAcceptsGiveNewtonEulersTorque) {
  std::mt19937 rng(14);
  std::uniform_real_distribution<double> len(0.2, 1.5), log_mass(-3.0, 3.0), frac(-1.0, 2.0),
      angle(-3.14159, 3.14159);
  for (int n : {1, 2, 3, 5, 8}) {
    for (int trial = 0; trial < 40; ++trial) {
      SCOPED_TRACE(std::to_string(n) + " joints, trial " + std::to_string(trial));
      ArmModel arm;
      for (int i = 0; i < n; ++i) {
        Link l;
        l.length = len(rng);
        l.mass = std::pow(10.0, log_mass(rng));
        switch ((trial + i) % 4) {
          case 0: l.com = 0.0; break;                  // at the joint (needs I > 0)
          case 1: l.com = -0.5 * l.length; break;      // behind it
          case 2: l.com = 1.7 * l.length; break;       // beyond the link's end
          default: l.com = frac(rng) * l.length;
        }
        l.inertia = (trial + i) % 4 == 0 || trial % 3 != 0 ? 0.1 * l.mass * l.length * l.length : 0.0;
        arm.links.push_back(l);
      }
      const double g = angle(rng);
      arm.gravity = trial % 5 == 0 ? Vec2::Zero() : Vec2(9.81 * std::cos(g), 9.81 * std::sin(g));
      const JointVec q = testing::random_vec(n, rng, 3.0), qd = testing::random_vec(n, rng, 4.0),
                     tau = testing::random_vec(n, rng, 200.0);
      ArmData at(arm), near(arm);
      compute_all(arm, at, q, qd);
      ASSERT_TRUE(at.mass_factor.ok());
      compute_all(arm, near, q + testing::random_vec(n, rng, 0.9 * kNearAngle / n), qd);
      ChainDynamics chain(arm);
      JointVec stage, workspace(n);
      ASSERT_TRUE(chain.acceleration(q, qd, tau, near, stage));
      forward_dynamics(at, tau, workspace);
      for (const JointVec* acc : {&stage, &workspace}) {
        const double scale = 1.0 + tau.norm() + at.mass.norm() * acc->norm() + at.bias.norm();
        EXPECT_LT((newton_euler_torque(arm, q, qd, *acc) - tau).norm(), 1e-13 * scale)
            << (acc == &stage ? "the stage" : "the workspace");
      }
    }
  }
}

}  // namespace
}  // namespace impactsim::core
