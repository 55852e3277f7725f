#include "impactsim/core/controller.hpp"

#include <gtest/gtest.h>

#include <set>

#include <Eigen/LU>

#include "test_arms.hpp"

namespace impactsim::core {
namespace {

using testing::degrees;
using testing::random_arm;
using testing::random_vec;

struct Evaluated {
  ArmData data;
  ControlOutput out;
};

Evaluated evaluate(const ArmModel& arm, const ControllerConfig& cfg, const JointVec& q,
                   const JointVec& qd, const TaskTarget& target,
                   std::optional<Vec2> normal = Vec2(-1, 0)) {
  Evaluated e{ArmData(arm), {}};
  compute_all(arm, e.data, q, qd);
  Controller c(arm, cfg, normal);
  c.compute(e.data, qd, e.data.joints.col(arm.dof()), target, e.out);
  return e;
}

TaskTarget random_target(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-2, 2);
  TaskTarget t;
  t.x = Vec2(u(rng), u(rng));
  t.xdot = Vec2(u(rng), u(rng));
  t.xddot = Vec2(u(rng), u(rng));
  return t;
}

TEST(Controller, HomogeneousAccelerationsLieInTheNullSpace) {
  std::mt19937 rng(21);
  for (auto inverse : {GeneralizedInverse::pseudoinverse, GeneralizedInverse::inertia_squared}) {
    for (int n = 3; n <= 7; ++n) {
      const ArmModel arm = random_arm(n, rng, true);
      ControllerConfig cfg;
      cfg.inverse = inverse;
      const JointVec q = random_vec(n, rng, 3.0), qd = random_vec(n, rng, 2.0);
      const TaskTarget target = random_target(rng);
      const Evaluated e = evaluate(arm, cfg, q, qd, target);
      const TaskJointMat& J = e.data.jacobian;
      const double scale = 1.0 + e.out.thdd_torque.norm() + e.out.thdd_impact.norm();
      EXPECT_LT((J * e.out.thdd_torque).norm(), 1e-10 * scale);   // J θ̈h1 = 0
      EXPECT_LT((J * e.out.thdd_impact).norm(), 1e-10 * scale);   // J θ̈h2 = 0
      EXPECT_LT((J * e.out.thetadot_null).norm(), 1e-10 * (1 + qd.norm()));
      // eq. 29: J θ̈m reproduces the commanded task acceleration exactly.
      const Vec2 error = target.x - Vec2(e.data.joints.col(n));
      const Vec2 error_rate = target.xdot - J * qd;
      const Vec2 wanted = target.xddot + cfg.kv.cwiseProduct(error_rate) +
                          cfg.kp.cwiseProduct(error) - e.data.jdot_qdot;
      EXPECT_LT((J * e.out.thdd_min_norm - wanted).norm(), 1e-9 * (1 + wanted.norm()));
      // So does the whole command, whatever terms were added.
      EXPECT_LT((J * e.out.thdd_command - wanted).norm(), 1e-8 * (1 + wanted.norm() + scale));
      // τ = M θ̈d + N
      const JointVec tau = e.data.mass * e.out.thdd_command + e.data.bias;
      EXPECT_LT((tau - e.out.tau).norm(), 1e-10 * (1 + tau.norm()));
    }
  }
}

TEST(Controller, EveryTermMatchesItsEquationComputedIndependently) {
  // Dense Eigen algebra on plain matrices, independent of the controller's
  // fixed-size path: eqs. 13/15 (inverse), 29, 30, 32/36, 41.
  std::mt19937 rng(27);
  for (auto inverse : {GeneralizedInverse::pseudoinverse, GeneralizedInverse::inertia_squared}) {
    for (int n = 3; n <= 6; ++n) {
      const ArmModel arm = random_arm(n, rng, true);
      ControllerConfig cfg;
      cfg.inverse = inverse;
      cfg.kappa = 37.0;
      const JointVec q = random_vec(n, rng, 3.0), qd = random_vec(n, rng, 2.0);
      const TaskTarget target = random_target(rng);
      const Vec2 normal(0.6, -0.8);
      const Evaluated e = evaluate(arm, cfg, q, qd, target, normal);
      const Eigen::MatrixXd M = e.data.mass, J = e.data.jacobian;
      const Eigen::VectorXd N = e.data.bias, v = qd;
      const Eigen::MatrixXd Minv = M.inverse();
      const Eigen::MatrixXd W = inverse == GeneralizedInverse::pseudoinverse
                                    ? Eigen::MatrixXd::Identity(n, n)
                                    : Eigen::MatrixXd(Minv * Minv);
      const Eigen::MatrixXd Jplus = W * J.transpose() * (J * W * J.transpose()).inverse();
      const Eigen::MatrixXd P = Eigen::MatrixXd::Identity(n, n) - Jplus * J;
      const Eigen::Vector2d x = e.data.joints.col(n);
      const Eigen::Vector2d u = target.xddot + cfg.kv.cwiseProduct(target.xdot - J * v) +
                                cfg.kp.cwiseProduct(target.x - x) - e.data.jdot_qdot;
      ImpactModel im;
      impact_model(arm, e.data, normal, im);
      const Eigen::VectorXd grad = im.grad_h;
      auto near = [](const Eigen::VectorXd& a, const JointVec& b) {
        return (a - Eigen::VectorXd(b)).norm() <= 1e-9 * (1.0 + a.norm());
      };
      EXPECT_TRUE(near(Jplus * u, e.out.thdd_min_norm));               // eq. 29
      EXPECT_TRUE(near(-P * Minv * N, e.out.thdd_torque));             // eq. 30
      EXPECT_TRUE(near(P * Minv * grad, e.out.impact_direction));      // p
      EXPECT_TRUE(near(37.0 * P * Minv * grad, e.out.thdd_impact));    // eq. 36
      EXPECT_TRUE(near(P * v, e.out.thetadot_null));                   // eq. 41
      EXPECT_NEAR(e.out.torque_switch_product, (P * v).dot(-P * Minv * N),
                  1e-9 * (1 + std::abs(e.out.torque_switch_product)));
      EXPECT_NEAR(e.out.impact_switch_product, (P * v).dot(37.0 * P * Minv * grad),
                  1e-9 * (1 + std::abs(e.out.impact_switch_product)));
    }
  }
}

TEST(Controller, MinimumNormAccelerationIsOrthogonalToTheNullSpace) {
  std::mt19937 rng(22);
  const ArmModel arm = random_arm(4, rng, false);
  ControllerConfig cfg;
  const Evaluated e = evaluate(arm, cfg, random_vec(4, rng, 3), random_vec(4, rng, 1),
                               random_target(rng));
  EXPECT_NEAR(e.out.thdd_min_norm.dot(e.out.thdd_torque), 0.0, 1e-9);
  EXPECT_NEAR(e.out.thdd_min_norm.dot(e.out.impact_direction), 0.0, 1e-9);
}

TEST(Controller, SwitchingTruthTable) {
  // Collect states until every sign combination of (θ̇h·θ̈h1, θ̇h·θ̈h2) has
  // been seen, and check each mode's decision on each.
  std::mt19937 rng(23);
  const ArmModel arm = ArmModel::paper();
  std::set<std::pair<bool, bool>> seen;
  for (int trial = 0; trial < 2000 && seen.size() < 4; ++trial) {
    const JointVec q = random_vec(3, rng, 3.0), qd = random_vec(3, rng, 2.0);
    const TaskTarget target = random_target(rng);
    for (TermMode torque : {TermMode::off, TermMode::switched, TermMode::always}) {
      for (TermMode impact : {TermMode::off, TermMode::switched, TermMode::always}) {
        ControllerConfig cfg;
        cfg.torque_term = torque;
        cfg.impact_term = impact;
        const Evaluated e = evaluate(arm, cfg, q, qd, target);
        const bool s1 = e.out.torque_switch_product <= 0.0;
        const bool s2 = e.out.impact_switch_product <= 0.0;
        seen.insert({s1, s2});
        const bool want_torque =
            torque == TermMode::always || (torque == TermMode::switched && s1);
        const bool want_impact =
            impact == TermMode::always || (impact == TermMode::switched && s2);
        EXPECT_EQ(e.out.torque_added, want_torque);
        EXPECT_EQ(e.out.impact_added, want_impact);
        JointVec expected = e.out.thdd_min_norm;
        if (want_torque) expected += e.out.thdd_torque;
        if (want_impact) expected += e.out.thdd_impact;
        EXPECT_EQ(e.out.thdd_command, expected);
      }
    }
  }
  EXPECT_EQ(seen.size(), 4u) << "not every branch of Section 4 was exercised";
}

TEST(Controller, PresetsSetTheTwoSwitches) {
  ControllerConfig cfg;
  apply_preset(Preset::min_norm, cfg);
  EXPECT_EQ(cfg.torque_term, TermMode::off);
  EXPECT_EQ(cfg.impact_term, TermMode::off);
  apply_preset(Preset::baseline, cfg);
  EXPECT_EQ(cfg.torque_term, TermMode::switched);
  EXPECT_EQ(cfg.impact_term, TermMode::off);
  apply_preset(Preset::proposed, cfg);
  EXPECT_EQ(cfg.torque_term, TermMode::switched);
  EXPECT_EQ(cfg.impact_term, TermMode::switched);
}

TEST(Controller, StationaryStartAddsBothTerms) {
  // θ̇h = 0 makes both products 0, and "≤ 0" means the term is added.
  const Evaluated e = evaluate(ArmModel::paper(), ControllerConfig{}, degrees({178, -89, -1}),
                               JointVec::Zero(3), TaskTarget{});
  EXPECT_EQ(e.out.torque_switch_product, 0.0);
  EXPECT_EQ(e.out.impact_switch_product, 0.0);
  EXPECT_TRUE(e.out.torque_added);
  EXPECT_TRUE(e.out.impact_added);
}

TEST(Controller, KappaBoundIsTight) {
  std::mt19937 rng(24);
  int checked = 0;
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 3 + trial % 4;
    const ArmModel arm = random_arm(n, rng, true);
    const JointVec q = random_vec(n, rng, 3.0), qd = random_vec(n, rng, 1.0);
    const TaskTarget target = random_target(rng);
    ControllerConfig cfg;
    cfg.torque_limit = JointVec::Constant(n, 3000.0);
    const Evaluated probe = evaluate(arm, cfg, q, qd, target);
    const auto kmax = probe.out.kappa_bound.max();
    if (!kmax) continue;
    cfg.kappa = *kmax;
    cfg.torque_term = TermMode::always;
    cfg.impact_term = TermMode::always;
    const Evaluated e = evaluate(arm, cfg, q, qd, target);
    EXPECT_NEAR(e.out.tau_norm, cfg.torque_limit.norm(), 1e-8 * cfg.torque_limit.norm());
    ++checked;
  }
  EXPECT_GT(checked, 10);
}

TEST(Controller, BoundedKappaKeepsEveryJointWithinItsLimit) {
  // Bounded mode: whenever the impact term gets a κ > 0, the commanded torque
  // is within ‖τL‖ and every |τ_i| ≤ τL_i, by construction; κ never exceeds
  // the requested value and, where no κ is admissible, it is 0.
  std::mt19937 rng(25);
  int positive = 0, zero = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const ArmModel arm = random_arm(3, rng, true);
    ControllerConfig cfg;
    cfg.kappa_mode = KappaMode::bounded;
    cfg.kappa = 1e6;
    cfg.kappa_fraction = 0.9;
    cfg.torque_term = trial % 2 ? TermMode::always : TermMode::switched;
    cfg.impact_term = TermMode::always;
    cfg.null_damping = trial % 3 == 0 ? 10.0 : 0.0;
    cfg.torque_limit = JointVec::Constant(3, 3000.0);
    const Evaluated e = evaluate(arm, cfg, random_vec(3, rng, 3), random_vec(3, rng, 0.5),
                                 random_target(rng));
    EXPECT_LE(e.out.kappa, 1e6);
    if (e.out.kappa_bound.status == KappaBound::Status::unbounded) continue;
    if (e.out.kappa > 0.0) {
      ++positive;
      EXPECT_LE(e.out.tau_norm, cfg.torque_limit.norm() * (1 + 1e-9));
      EXPECT_LE(e.out.tau.cwiseAbs().maxCoeff(), 3000.0 * (1 + 1e-9));
      EXPECT_EQ(e.out.joints_over_limit, 0);
    } else {
      ++zero;
    }
  }
  EXPECT_GT(positive, 20);
  EXPECT_GT(zero, 0);
}

TEST(Controller, NullSpaceDampingIsInTheNullSpaceAndOpposesTheNullVelocity) {
  std::mt19937 rng(28);
  const ArmModel arm = random_arm(4, rng, false);
  ControllerConfig cfg;
  cfg.null_damping = 7.0;
  const JointVec qd = random_vec(4, rng, 1.0);
  const Evaluated e = evaluate(arm, cfg, random_vec(4, rng, 3), qd, random_target(rng));
  EXPECT_LT((e.data.jacobian * e.out.thdd_damping).norm(), 1e-10);
  EXPECT_LT((e.out.thdd_damping + 7.0 * e.out.thetadot_null).norm(), 1e-12);
  EXPECT_LT(e.out.thdd_damping.dot(e.out.thetadot_null), 0.0);
  ControllerConfig none;
  const Evaluated plain = evaluate(arm, none, random_vec(4, rng, 3), qd, random_target(rng));
  EXPECT_EQ(plain.out.thdd_damping.norm(), 0.0);
}

TEST(Controller, RobustPresetSetsItsIngredients) {
  ControllerConfig cfg;
  apply_preset(Preset::robust, cfg);
  EXPECT_EQ(cfg.torque_term, TermMode::switched);
  EXPECT_EQ(cfg.impact_term, TermMode::always);
  EXPECT_EQ(cfg.kappa_mode, KappaMode::bounded);
  EXPECT_EQ(cfg.kappa_fraction, 0.5);
  EXPECT_EQ(cfg.null_damping, 50.0);
  EXPECT_EQ(to_string(Preset::robust), "robust");
}

TEST(Controller, PaperKappaBound) {
  // Section 5: θ = [178°, −89°, −1°], θ̇ = 0, τL = 1000 N·m each, ẍd = [3, −2],
  // e = ė = 0. The paper prints 18112; eq. 33 as written (‖τL‖² = 3·10⁶)
  // gives ≈ 10431 (NOTES.md), and ‖τL‖² = 9·10⁶ = (Σ τL)² gives ≈ 18146.
  const ArmModel arm = ArmModel::paper();
  const JointVec q = degrees({178, -89, -1});
  ArmData data(arm);
  compute_all(arm, data, q, JointVec::Zero(3));
  TaskTarget target;
  target.x = data.joints.col(3);
  target.xddot = Vec2(3, -2);
  ControllerConfig cfg;
  const Evaluated e = evaluate(arm, cfg, q, JointVec::Zero(3), target);
  ASSERT_TRUE(e.out.kappa_bound.max());
  EXPECT_NEAR(*e.out.kappa_bound.max(), 10431.0, 0.005 * 10431.0);
  cfg.torque_limit = JointVec::Constant(3, 1000.0 * std::sqrt(3.0));
  const Evaluated e9 = evaluate(arm, cfg, q, JointVec::Zero(3), target);
  ASSERT_TRUE(e9.out.kappa_bound.max());
  EXPECT_NEAR(*e9.out.kappa_bound.max(), 18146.0, 0.005 * 18146.0);
  EXPECT_NEAR(*e9.out.kappa_bound.max(), 18112.0, 0.01 * 18112.0);
  std::printf("kappa_max(paper pose): %.1f with |tauL|^2 = 3e6, %.1f with 9e6 (paper: 18112)\n",
              *e.out.kappa_bound.max(), *e9.out.kappa_bound.max());
}

TEST(Controller, TwoLinkArmHasNoNullSpace) {
  std::mt19937 rng(26);
  const ArmModel arm = random_arm(2, rng, true);
  const Evaluated e = evaluate(arm, ControllerConfig{}, random_vec(2, rng, 2),
                               random_vec(2, rng, 1), random_target(rng));
  EXPECT_EQ(e.out.thdd_torque.norm(), 0.0);
  EXPECT_EQ(e.out.thdd_impact.norm(), 0.0);
  EXPECT_EQ(e.out.thetadot_null.norm(), 0.0);
  EXPECT_EQ(e.out.kappa_bound.status, KappaBound::Status::unbounded);
  EXPECT_EQ(e.out.thdd_command, e.out.thdd_min_norm);
}

TEST(Controller, NoWallMeansNoImpactTerm) {
  ControllerConfig cfg;
  cfg.impact_term = TermMode::always;
  const Evaluated e = evaluate(ArmModel::paper(), cfg, degrees({170, -80, 10}),
                               JointVec::Zero(3), TaskTarget{}, std::nullopt);
  EXPECT_EQ(e.out.h, 0.0);
  EXPECT_FALSE(e.out.impact_added);
}

TEST(Controller, SaturationClampsEachJoint) {
  ControllerConfig cfg;
  cfg.torque_limit = JointVec::Constant(3, 5.0);
  cfg.saturate = true;
  TaskTarget target;
  target.xddot = Vec2(30, -20);
  const Evaluated e = evaluate(ArmModel::paper(), cfg, degrees({170, -80, 10}),
                               JointVec::Zero(3), target);
  EXPECT_GT(e.out.joints_over_limit, 0);
  EXPECT_LE(e.out.tau.cwiseAbs().maxCoeff(), 5.0);
}

}  // namespace
}  // namespace impactsim::core
