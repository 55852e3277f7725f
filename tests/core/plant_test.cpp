#include "impactsim/core/plant.hpp"

#include <gtest/gtest.h>

#include <random>
#include <string>

#include "test_arms.hpp"

namespace impactsim::core {
namespace {

// |a − b| ≤ 1e-12 · max(1, |b|), coefficient by coefficient.
template <typename A, typename B>
::testing::AssertionResult close(const char* what, const A& a, const B& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols())
    return ::testing::AssertionFailure() << what << ": size " << a.rows() << "x" << a.cols()
                                         << " against " << b.rows() << "x" << b.cols();
  for (Eigen::Index i = 0; i < a.rows(); ++i)
    for (Eigen::Index j = 0; j < a.cols(); ++j) {
      const double x = a(i, j), y = b(i, j);
      if (!(std::abs(x - y) <= 1e-12 * std::max(1.0, std::abs(y))))
        return ::testing::AssertionFailure() << what << "(" << i << "," << j << ") = " << x
                                             << " on the fixed-size path, " << y << " on the generic";
    }
  return ::testing::AssertionSuccess();
}

TEST(Plant, TheFixedSizePathIsTakenForTwoToSevenJointsAndTheGenericOneOtherwise) {
  std::mt19937 rng(1);
  for (int n = 1; n <= 9; ++n) {
    const ArmModel arm = testing::random_arm(n, rng, true);
    EXPECT_EQ(plant_size(arm, DynamicsPath::fastest), n >= kMinFixedJoints && n <= kMaxFixedJoints ? n : Eigen::Dynamic)
        << n << " joints";
    EXPECT_EQ(plant_size(arm, DynamicsPath::generic), Eigen::Dynamic) << n << " joints";
  }
}

TEST(Plant, BothPathsGiveTheSameWorkspaceAndAccelerationAtEverySize) {
  std::mt19937 rng(7);
  for (int n = 1; n <= 9; ++n) {
    for (int trial = 0; trial < 20; ++trial) {
      SCOPED_TRACE(std::to_string(n) + " joints, trial " + std::to_string(trial));
      const ArmModel arm = testing::random_arm(n, rng, trial % 2 == 0);
      const JointVec q = testing::random_vec(n, rng, 3.0), qd = testing::random_vec(n, rng, 4.0),
                     tau = testing::random_vec(n, rng, 200.0);
      PlantT<Eigen::Dynamic> generic(arm);
      ArmData b(arm);
      generic.compute_all(q, qd, b);
      testing::at_size(n, [&](auto size) {
        constexpr int N = decltype(size)::value;
        using Vec = typename ArmSizes<N>::Vec;
        PlantT<N> fast(arm);
        ArmDataT<N> a(arm);
        const Vec qv = q, qdv = qd, tauv = tau;
        // A workspace left at another state first: every field is rewritten.
        fast.compute_all(Vec::Constant(n, 0.4), Vec::Constant(n, -1.0), a);
        fast.compute_all(qv, qdv, a);
        EXPECT_EQ(a.n, n);
        EXPECT_TRUE(close("abs_angle", a.abs_angle, b.abs_angle));
        EXPECT_TRUE(close("joints", a.joints, b.joints));
        EXPECT_TRUE(close("coms", a.coms, b.coms));
        EXPECT_TRUE(close("jacobian", a.jacobian, b.jacobian));
        EXPECT_TRUE(close("abs_rate", a.abs_rate, b.abs_rate));
        EXPECT_TRUE(close("jdot_qdot", a.jdot_qdot, b.jdot_qdot));
        EXPECT_TRUE(close("mass", a.mass, b.mass));
        EXPECT_TRUE(close("bias", a.bias, b.bias));
        ASSERT_TRUE(a.mass_factor.ok());
        EXPECT_TRUE(close("M^-1 tau", a.mass_factor.solve(tauv), b.mass_factor.solve(tau)));
        // The fixed-size workspace copied into one sized for another arm
        // (the controller's QPs and the impact model read such a copy):
        // every field takes this arm's size and the same values.
        if constexpr (N != Eigen::Dynamic) {
          ArmData other(testing::random_arm(9, rng, true));
          other.assign(a);
          EXPECT_EQ(other.n, n);
          EXPECT_EQ(other.joints, a.joints);
          EXPECT_EQ(other.abs_angle, a.abs_angle);
          EXPECT_EQ(other.axes, a.axes);  // the *_near functions' reference
          EXPECT_EQ(other.jacobian, a.jacobian);
          EXPECT_EQ(other.mass, a.mass);
          EXPECT_EQ(other.bias, a.bias);
          EXPECT_EQ(other.mass_factor.solve(tau), JointVec(a.mass_factor.solve(tauv)));
        }
        // θ̈ = M⁻¹(τ − N) and the tip, at the plant's size: arm.hpp's.
        JointVec a0(n);
        b.mass_factor.solve_in_place(a0 = tau - b.bias);
        Vec acc_fast(n);
        JointVec acc_generic(n);
        fast.forward_dynamics(a, tauv, acc_fast);
        generic.forward_dynamics(b, tau, acc_generic);
        EXPECT_TRUE(close("forward_dynamics, fixed size", acc_fast, a0));
        EXPECT_TRUE(close("forward_dynamics, generic", acc_generic, a0));
        EXPECT_TRUE(close("tip, fixed size", fast.tip(q), tip_position(arm, q)));
        EXPECT_TRUE(close("tip, generic", generic.tip(q), b.joints.col(n)));
        // The same bits as the workspace's tip, on either path: the simulator
        // takes the wall check's tip from the period-end workspace and the
        // root finder's from tip(), and they must agree exactly.
        EXPECT_EQ(fast.tip(q), a.joints.col(n));
        EXPECT_EQ(generic.tip(q), b.joints.col(n));
        EXPECT_EQ(tip_position(arm, q), b.joints.col(n));
        // One RK4 step under a held τ, on both paths.
        Vec th_fast, thd_fast;
        JointVec th_generic, thd_generic;
        fast.rk4(qv, qdv, Vec(a0), tauv, 1e-3, a, th_fast, thd_fast);
        generic.rk4(q, qd, a0, tau, 1e-3, b, th_generic, thd_generic);
        EXPECT_TRUE(close("rk4 theta", th_fast, th_generic));
        EXPECT_TRUE(close("rk4 theta_dot", thd_fast, thd_generic));
        // And it is a high-order step: two half steps land where the whole
        // step does, to a millionth of the step's own change of θ̇.
        JointVec th_mid, thd_mid, th_half, thd_half, a_mid(n);
        generic.rk4(q, qd, a0, tau, 5e-4, b, th_mid, thd_mid);
        ArmData mid(arm);
        generic.compute_all(th_mid, thd_mid, mid);
        mid.mass_factor.solve_in_place(a_mid = tau - mid.bias);
        generic.rk4(th_mid, thd_mid, a_mid, tau, 5e-4, mid, th_half, thd_half);
        EXPECT_LT((thd_half - thd_generic).norm(), 1e-6 * (thd_generic - qd).norm());
      });
    }
  }
}

// The plant's step against the textbook's: rk4_step with every stage's θ̈
// from the workspace of arm.hpp (compute_all, forward_dynamics), every sine
// evaluated whole (the equations both share are checked against recursive
// Newton-Euler and the Lagrangian in chain_dynamics_test and arm_test).
// The plant's stages take θ̈ in the absolute angles (chain_dynamics.hpp),
// their sines and cosines rotated from a workspace's: the same step to
// round-off, from a workspace near the step or far from it (where every
// stage evaluates its sines whole).
TEST(Plant, TheStepIsTheTextbookRk4StepToRoundOff) {
  std::mt19937 rng(21);
  for (int n = 1; n <= 9; ++n) {
    for (int trial = 0; trial < 10; ++trial) {
      SCOPED_TRACE(std::to_string(n) + " joints, trial " + std::to_string(trial));
      const ArmModel arm = testing::random_arm(n, rng, trial % 2 == 0);
      const JointVec q = testing::random_vec(n, rng, 3.0), qd = testing::random_vec(n, rng, 4.0),
                     tau = testing::random_vec(n, rng, 200.0);
      PlantT<Eigen::Dynamic> plant(arm);
      ArmData start(arm), stage(arm);
      plant.compute_all(q, qd, start);
      JointVec a0(n);
      plant.forward_dynamics(start, tau, a0);
      auto textbook = [&](double h, JointVec& th, JointVec& thd) {
        rk4_step(
            q, qd, a0, h,
            [&](const JointVec& th_s, const JointVec& thd_s, double, JointVec& acc) {
              compute_all(arm, stage, th_s, thd_s);
              forward_dynamics(stage, tau, acc);
            },
            th, thd);
      };
      JointVec th, thd, th_ref, thd_ref;
      plant.rk4(q, qd, a0, tau, 1e-3, start, th, thd);
      textbook(1e-3, th_ref, thd_ref);
      EXPECT_LT((th - th_ref).norm(), 1e-15 * (1.0 + th_ref.norm()));
      EXPECT_LT((thd - thd_ref).norm(), 1e-13 * (1.0 + thd_ref.norm()));
      ArmData far(arm);
      plant.compute_all(q + JointVec::Constant(n, 1.0), qd, far);
      plant.rk4(q, qd, a0, tau, 1e-3, far, th, thd);
      EXPECT_LT((th - th_ref).norm(), 1e-15 * (1.0 + th_ref.norm()));
      EXPECT_LT((thd - thd_ref).norm(), 1e-13 * (1.0 + thd_ref.norm()));
    }
  }
}

}  // namespace
}  // namespace impactsim::core
