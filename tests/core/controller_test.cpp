#include "impactsim/core/controller.hpp"

#include <gtest/gtest.h>

#include <set>
#include <stdexcept>

#include <Eigen/LU>

#include "controller_fixture.hpp"
#include "impactsim/core/preset.hpp"
#include "test_arms.hpp"

namespace impactsim::core {
namespace {

using testing::degrees;
using testing::random_arm;
using testing::random_vec;
using testing::evaluate;
using testing::Evaluated;
using testing::random_target;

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
      const double scale = 1.0 + e.out.term_acceleration[Term::torque].norm() + e.out.term_acceleration[Term::impact].norm();
      EXPECT_LT((J * e.out.term_acceleration[Term::torque]).norm(), 1e-10 * scale);   // J θ̈h1 = 0
      EXPECT_LT((J * e.out.term_acceleration[Term::impact]).norm(), 1e-10 * scale);   // J θ̈h2 = 0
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
      EXPECT_TRUE(near(-P * Minv * N, e.out.term_acceleration[Term::torque]));             // eq. 30
      EXPECT_TRUE(near(P * Minv * grad, e.out.impact_direction));      // p
      EXPECT_TRUE(near(37.0 * P * Minv * grad, e.out.term_acceleration[Term::impact]));    // eq. 36
      EXPECT_TRUE(near(P * v, e.out.thetadot_null));                   // eq. 41
      EXPECT_NEAR(e.out.switch_product[Term::torque], (P * v).dot(-P * Minv * N),
                  1e-9 * (1 + std::abs(e.out.switch_product[Term::torque])));
      EXPECT_NEAR(e.out.switch_product[Term::impact], (P * v).dot(37.0 * P * Minv * grad),
                  1e-9 * (1 + std::abs(e.out.switch_product[Term::impact])));
    }
  }
}

TEST(Controller, MinimumNormAccelerationIsOrthogonalToTheNullSpace) {
  std::mt19937 rng(22);
  const ArmModel arm = random_arm(4, rng, false);
  ControllerConfig cfg;
  const Evaluated e = evaluate(arm, cfg, random_vec(4, rng, 3), random_vec(4, rng, 1),
                               random_target(rng));
  EXPECT_NEAR(e.out.thdd_min_norm.dot(e.out.term_acceleration[Term::torque]), 0.0, 1e-9);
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
        cfg.term_mode[Term::torque] = torque;
        cfg.term_mode[Term::impact] = impact;
        const Evaluated e = evaluate(arm, cfg, q, qd, target);
        const bool s1 = e.out.switch_product[Term::torque] <= 0.0;
        const bool s2 = e.out.switch_product[Term::impact] <= 0.0;
        seen.insert({s1, s2});
        const bool want_torque =
            torque == TermMode::always || (torque == TermMode::switched && s1);
        const bool want_impact =
            impact == TermMode::always || (impact == TermMode::switched && s2);
        EXPECT_EQ(contains(e.out.added, Term::torque), want_torque);
        EXPECT_EQ(contains(e.out.added, Term::impact), want_impact);
        JointVec expected = e.out.thdd_min_norm;
        if (want_torque) expected += e.out.term_acceleration[Term::torque];
        if (want_impact) expected += e.out.term_acceleration[Term::impact];
        EXPECT_EQ(e.out.thdd_command, expected);
      }
    }
  }
  EXPECT_EQ(seen.size(), 4u) << "not every branch of Section 4 was exercised";
}

TEST(Controller, StationaryStartAddsBothTerms) {
  // θ̇h = 0 makes both products 0, and "≤ 0" means the term is added.
  const Evaluated e = evaluate(ArmModel::paper(), ControllerConfig{}, degrees({178, -89, -1}),
                               JointVec::Zero(3), TaskTarget{});
  EXPECT_EQ(e.out.switch_product[Term::torque], 0.0);
  EXPECT_EQ(e.out.switch_product[Term::impact], 0.0);
  EXPECT_TRUE(contains(e.out.added, Term::torque));
  EXPECT_TRUE(contains(e.out.added, Term::impact));
}

TEST(Controller, TwoLinkArmHasNoNullSpace) {
  std::mt19937 rng(26);
  const ArmModel arm = random_arm(2, rng, true);
  const Evaluated e = evaluate(arm, ControllerConfig{}, random_vec(2, rng, 2),
                               random_vec(2, rng, 1), random_target(rng));
  EXPECT_EQ(e.out.term_acceleration[Term::torque].norm(), 0.0);
  EXPECT_EQ(e.out.term_acceleration[Term::impact].norm(), 0.0);
  EXPECT_EQ(e.out.thetadot_null.norm(), 0.0);
  EXPECT_EQ(e.out.kappa_bound.status, KappaBound::Status::unbounded);
  EXPECT_EQ(e.out.thdd_command, e.out.thdd_min_norm);
}

TEST(Controller, NoWallMeansNoImpactTerm) {
  ControllerConfig cfg;
  cfg.term_mode[Term::impact] = TermMode::always;
  const Evaluated e = evaluate(ArmModel::paper(), cfg, degrees({170, -80, 10}),
                               JointVec::Zero(3), TaskTarget{}, std::nullopt);
  EXPECT_EQ(e.out.h, 0.0);
  EXPECT_FALSE(contains(e.out.added, Term::impact));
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

TEST(Controller, TorqueQpKeepsTheLimitsAndTheTaskWhereItCan) {
  std::mt19937 rng(61);
  const ArmModel arm = ArmModel::paper();
  const JointVec q = degrees({170, -80, 10});
  TaskTarget target;  // on the path: no error, the paper's acceleration
  target.x = tip_position(arm, q);
  target.xddot = Vec2(3, -2);
  ControllerConfig plain;
  plain.term_mode[Term::impact] = TermMode::always;
  plain.kappa = 5e5;  // a command far over the limits
  ControllerConfig qp = plain;
  qp.torque_qp = true;
  const Evaluated over = evaluate(arm, plain, q, JointVec::Zero(3), target);
  ASSERT_GT(over.out.tau.cwiseAbs().maxCoeff(), 1000.0);
  const Evaluated e = evaluate(arm, qp, q, JointVec::Zero(3), target);
  EXPECT_EQ(e.out.joints_over_limit, 0);
  EXPECT_LE(e.out.tau.cwiseAbs().maxCoeff(), 1000.0);
  // The plant gets the acceleration of that torque: τ = M θ̈d + N.
  EXPECT_LT((e.data.mass * e.out.thdd_command + e.data.bias - e.out.tau).norm(), 1e-9 * 1000);
  // The task acceleration fits within the limits here, so the QP keeps it
  // exactly and gives up null-space motion instead: along the asked-for
  // null-space direction (n = 3: a line), as far as the limits allow.
  const Vec2 task = e.data.jacobian * e.out.thdd_command, wanted = e.data.jacobian * over.out.thdd_command;
  EXPECT_LT((task - wanted).norm(), 1e-9 * (1 + wanted.norm()));
  const JointVec asked = over.out.thdd_command - over.out.thdd_min_norm, got = e.out.thdd_command - e.out.thdd_min_norm;
  EXPECT_GT(got.dot(asked), 0.0);
  EXPECT_LT(got.norm(), asked.norm());
  EXPECT_NEAR(e.out.tau.cwiseAbs().cwiseQuotient(JointVec::Constant(3, 1000.0)).maxCoeff(), 1.0, 1e-9)
      << "as far as a limit";
  // Within the limits the QP changes nothing, bit for bit.
  ControllerConfig mild, mild_qp;
  mild.term_mode[Term::impact] = mild_qp.term_mode[Term::impact] = TermMode::off;
  mild_qp.torque_qp = true;
  const Evaluated a = evaluate(arm, mild, q, JointVec::Zero(3), target);
  const Evaluated b = evaluate(arm, mild_qp, q, JointVec::Zero(3), target);
  ASSERT_LT(a.out.tau.cwiseAbs().maxCoeff(), 1000.0);
  EXPECT_EQ(a.out.tau, b.out.tau);
  EXPECT_EQ(a.out.thdd_command, b.out.thdd_command);
  // Limits no task acceleration fits in: the admissible torque nearest to it.
  ControllerConfig tight = qp;
  tight.torque_limit = JointVec::Constant(3, 5.0);
  const Evaluated t = evaluate(arm, tight, q, random_vec(3, rng, 1.0), target);
  EXPECT_LE(t.out.tau.cwiseAbs().maxCoeff(), 5.0);
  EXPECT_EQ(t.out.joints_over_limit, 0);
}

// The impact-ready constraints (Controller::impact_ready): the impact that
// would end the period, predicted with Walker's model at the output's
// acceleration, keeps the impulsive joint torques and the joint speeds just
// after within their bounds, the torques within theirs; bounds the command
// keeps change nothing, bit for bit; a bound no admissible torque reaches in
// one period is approached as far as the limits allow.
TEST(Controller, ImpactReadyConstraintsKeepThePredictedImpactWithinItsBounds) {
  ArmModel arm = ArmModel::paper();
  const int n = 3;
  const JointVec q = degrees({170, -80, 10});
  const Vec2 normal(-1, 0);  // the tip approaches it moving along +x
  const double e = 0.5, h = 1e-3;
  ArmData d(arm);
  compute_all(arm, d, q, JointVec::Zero(n));
  const JointVec qd = d.jacobian.transpose() * (d.jacobian * d.jacobian.transpose()).inverse() * Vec2(0.5, 0.1);
  compute_all(arm, d, q, qd);
  TaskTarget target;
  target.x = d.joints.col(n);
  target.xdot = d.jacobian * qd;
  target.xddot = Vec2(3, -2);
  ControllerConfig cfg;
  apply_preset(Preset::qp, cfg);
  const JointVec g = d.jacobian.transpose() * normal;
  JointVec y = g;
  d.mass_factor.solve_in_place(y);
  const double c = (1 + e) / g.dot(y);
  // The impact at the period's end under `a`: F (the tip's normal speed
  // then, −nᵀ(J(θ̇ + h a) + h J̇θ̇)) and θ̇⁺.
  auto impulse = [&](const JointVec& a) { return -c * (g.dot(qd + h * a) + h * normal.dot(d.jdot_qdot)); };
  auto after = [&](const JointVec& a) -> JointVec { return qd + h * a + y * impulse(a); };
  // The wall through the tip: no gap left, so the bounds bind as they are
  // (ControllerConfig::impact_braking widens them only with a gap).
  Controller::Readiness ready_at_tip;
  ready_at_tip.wall.point = d.joints.col(n);
  ready_at_tip.wall.normal = normal;
  ready_at_tip.wall.restitution = e;
  ready_at_tip.horizon = h;
  auto run = [&](const ArmModel& model, bool ready) {
    ControlOutput out;
    Controller ctl(model, cfg, normal, DynamicsPath::fastest,
                   ready ? std::optional<Controller::Readiness>(ready_at_tip) : std::nullopt);
    ctl.compute(d, qd, d.joints.col(n), target, out);
    return out;
  };
  const ControlOutput free = run(arm, false);
  const double f_free = impulse(free.thdd_command);
  ASSERT_GT(f_free, 0.0);

  // An impulse bound 2 % under the command's: the output decelerates to it.
  ArmModel bounded = arm;
  for (int i = 0; i < n; ++i) bounded.links[static_cast<std::size_t>(i)].impulse_limit = 0.98 * f_free * std::abs(g[i]);
  const ControlOutput out = run(bounded, true);
  EXPECT_LE(impulse(out.thdd_command), 0.98 * f_free * (1 + 1e-6));
  EXPECT_LE(out.tau.cwiseAbs().maxCoeff(), 1000.0);
  EXPECT_LT((d.mass * out.thdd_command + d.bias - out.tau).norm(), 1e-9 * 1000);
  // Loose bounds: the same output as without them, bit for bit.
  ArmModel loose = arm;
  for (auto& l : loose.links) {
    l.impulse_limit = 1e3 * f_free;
    l.impact_speed_limit = 1e3;
  }
  const ControlOutput same = run(loose, true);
  EXPECT_EQ(same.tau, free.tau);
  EXPECT_EQ(same.thdd_command, free.thdd_command);
  // A speed bound on joint 3 just under the command's |θ̇⁺_3|.
  const double v3 = after(free.thdd_command)[2];
  ASSERT_GT(std::abs(v3), 0.1);
  ArmModel slow = arm;
  slow.links[2].impact_speed_limit = std::abs(v3) - 0.02;
  const ControlOutput s = run(slow, true);
  EXPECT_LE(std::abs(after(s.thdd_command)[2]), (std::abs(v3) - 0.02) * (1 + 1e-6));
  EXPECT_LE(s.tau.cwiseAbs().maxCoeff(), 1000.0);
  // Half the impulse: out of one period's reach within ±τL. The torque
  // limits hold, and the impulse comes down as far as they let it.
  ArmModel tight = arm;
  for (int i = 0; i < n; ++i) tight.links[static_cast<std::size_t>(i)].impulse_limit = 0.5 * f_free * std::abs(g[i]);
  const ControlOutput t = run(tight, true);
  EXPECT_LE(t.tau.cwiseAbs().maxCoeff(), 1000.0 * (1 + 1e-12));
  EXPECT_LT(impulse(t.thdd_command), impulse(out.thdd_command));
  EXPECT_GT(impulse(t.thdd_command), 0.5 * f_free);
  EXPECT_NEAR(t.tau.cwiseAbs().maxCoeff(), 1000.0, 1e-6) << "some joint at its limit";
  // Moving away from the wall: nothing to be ready for, even with a speed
  // bound the state breaks (|θ̇_3| is far over 0.01 rad/s).
  ArmModel any = tight;
  any.links[2].impact_speed_limit = 0.01;
  ArmData away(arm);
  compute_all(arm, away, q, -qd);
  ControlOutput a1, a2;
  TaskTarget back = target;
  back.xdot = -target.xdot;
  back.xddot = Vec2(-3, 2);
  Controller(arm, cfg, normal).compute(away, -qd, away.joints.col(n), back, a1);
  Controller(any, cfg, normal, DynamicsPath::fastest, ready_at_tip)
      .compute(away, -qd, away.joints.col(n), back, a2);
  EXPECT_EQ(a1.tau, a2.tau);
}

// The controller at its compile-time size and on the generic path: the same
// output, field by field, at random states of arms of 2…7 joints, for every
// preset's settings (the floor term on), both generalized inverses and tight
// limits (the torque QP's branches). Both sum in the same order
// (ordered_product): the same bits, unless the compiler contracts
// multiply-adds (then 1e-13).
TEST(Controller, TheFixedSizeAndTheGenericPathGiveTheSameOutput) {
#ifdef __FMA__
  constexpr double kTolerance = 1e-13;
#else
  constexpr double kTolerance = 0.0;
#endif
  auto same = [&](double x, double y) { return std::abs(x - y) <= kTolerance * (1.0 + std::abs(y)); };
  std::mt19937 rng(5);
  for (int n = kMinFixedJoints; n <= kMaxFixedJoints; ++n) {
    for (Preset p : {Preset::min_norm, Preset::baseline, Preset::proposed, Preset::robust, Preset::qp}) {
      for (auto inverse : {GeneralizedInverse::pseudoinverse, GeneralizedInverse::inertia_squared}) {
        SCOPED_TRACE(std::to_string(n) + " joints, preset " + std::string(to_string(p)) +
                     (inverse == GeneralizedInverse::pseudoinverse ? ", J+" : ", J+_M2"));
        const ArmModel arm = random_arm(n, rng, true);
        ControllerConfig cfg;
        apply_preset(p, cfg);
        cfg.inverse = inverse;
        cfg.null_damping = 3.0;
        cfg.floor_gain = 5.0;
        cfg.term_mode[Term::floor] = TermMode::switched;
        cfg.torque_limit = JointVec::Constant(n, 60.0);
        const JointVec q = random_vec(n, rng, 2.0), qd = random_vec(n, rng, 1.0), floor = random_vec(n, rng, 2.0);
        const TaskTarget target = random_target(rng);
        ArmData data(arm);
        compute_all(arm, data, q, qd);
        Controller fast(arm, cfg, Vec2(-0.8, 0.6), DynamicsPath::fastest);
        Controller generic(arm, cfg, Vec2(-0.8, 0.6), DynamicsPath::generic);
        ASSERT_TRUE(fast.fixed_size());
        ASSERT_FALSE(generic.fixed_size());
        fast.set_floor_pose(floor);
        generic.set_floor_pose(floor);
        ControlOutput a, b;
        fast.compute(data, qd, data.joints.col(n), target, a);
        generic.compute(data, qd, data.joints.col(n), target, b);
        auto same_vec = [&](const char* what, const JointVec& x, const JointVec& y) {
          ASSERT_EQ(x.size(), n) << what;
          ASSERT_EQ(y.size(), n) << what;
          for (int i = 0; i < n; ++i) EXPECT_TRUE(same(x[i], y[i])) << what << "[" << i << "]: " << x[i] << " against " << y[i];
        };
        same_vec("thdd_min_norm", a.thdd_min_norm, b.thdd_min_norm);
        same_vec("thetadot_null", a.thetadot_null, b.thetadot_null);
        same_vec("grad_h", a.grad_h, b.grad_h);
        for (const TermInfo& t : kTerms) {
          same_vec(t.name.data(), a.term_acceleration[t.term], b.term_acceleration[t.term]);
          EXPECT_TRUE(same(a.switch_product[t.term], b.switch_product[t.term])) << t.name;
        }
        same_vec("impact_direction", a.impact_direction, b.impact_direction);
        same_vec("thdd_command", a.thdd_command, b.thdd_command);
        same_vec("tau", a.tau, b.tau);
        EXPECT_EQ(a.added, b.added);
        EXPECT_EQ(a.joints_over_limit, b.joints_over_limit);
        EXPECT_EQ(a.task_over_limit, b.task_over_limit);
        EXPECT_EQ(a.qp_not_converged, b.qp_not_converged);
        EXPECT_EQ(a.exceeds_norm_limit, b.exceeds_norm_limit);
        EXPECT_EQ(a.kappa_bound.status, b.kappa_bound.status);
        for (auto [x, y] : {std::pair{a.h, b.h}, {a.kappa, b.kappa}, {a.sigma_min, b.sigma_min}, {a.tau_norm, b.tau_norm},
                            {a.kappa_bound.value, b.kappa_bound.value}, {a.kappa_bound.lower, b.kappa_bound.lower},
                            {a.kappa_bound.a, b.kappa_bound.a}, {a.kappa_bound.b, b.kappa_bound.b},
                            {a.kappa_bound.c, b.kappa_bound.c}, {a.tracking_error.x(), b.tracking_error.x()},
                            {a.tracking_error.y(), b.tracking_error.y()}})
          EXPECT_TRUE(same(x, y)) << x << " against " << y;
      }
    }
  }
}

// A QP solve cut short (qp_max_iterations, a test-only cap) sets the
// output's flag, and the next period clears it, on the generic path and on
// the fixed-size one, with the torque QP and without it: a reused output
// never carries a stale flag.
TEST(Controller, TheQpFlagIsSetByASolveCutShortAndClearedByTheNextPeriod) {
  std::mt19937 rng(5);
  const int n = 3;
  ArmModel arm = random_arm(n, rng, true);
  ControllerConfig qp;
  apply_preset(Preset::qp, qp);
  qp.torque_limit = JointVec::Constant(n, 20.0);  // below what most commands need
  ControllerConfig cut = qp;
  cut.qp_max_iterations = 1;
  ControllerConfig plain;
  apply_preset(Preset::baseline, plain);
  const Vec2 normal(-1.0, 0.0);
  // A state whose QP needs more than one step (most are one: every joint
  // at its bound, or none).
  JointVec q, qd;
  TaskTarget target;
  ArmData data(arm);
  ControlOutput generic;
  bool found = false;
  for (int trial = 0; trial < 500 && !found; ++trial) {
    q = random_vec(n, rng, 2.0);
    qd = random_vec(n, rng, 1.0);
    target = random_target(rng);
    compute_all(arm, data, q, qd);
    Controller(arm, cut, normal).compute(data, qd, data.joints.col(n), target, generic);
    found = generic.qp_not_converged;
  }
  ASSERT_TRUE(found) << "no state of 500 needed more than one QP step";
  Controller(arm, qp, normal).compute(data, qd, data.joints.col(n), target, generic);
  EXPECT_FALSE(generic.qp_not_converged) << "its own cap";
  generic.qp_not_converged = true;
  Controller(arm, plain, normal).compute(data, qd, data.joints.col(n), target, generic);
  EXPECT_FALSE(generic.qp_not_converged) << "no QP";
  ArmDataT<3> fixed(arm);
  fixed.assign(data);
  const ArmSizes<3>::Vec qdv = qd;
  ControlOutputT<3> out;
  Controller(arm, cut, normal).compute_sized<3>(fixed, qdv, fixed.joints.col(n), target, out);
  EXPECT_TRUE(out.qp_not_converged) << "cut at one step, fixed size";
  Controller(arm, qp, normal).compute_sized<3>(fixed, qdv, fixed.joints.col(n), target, out);
  EXPECT_FALSE(out.qp_not_converged) << "its own cap, fixed size";
  out.qp_not_converged = true;
  Controller(arm, plain, normal).compute_sized<3>(fixed, qdv, fixed.joints.col(n), target, out);
  EXPECT_FALSE(out.qp_not_converged) << "no QP, fixed size";
}

// compute_sized<N> on a workspace and output of the controller's own size
// (the simulator's loop) gives compute()'s output to the bit, with and
// without the torque QP (whose part runs on generic copies), saturation
// and the impact-ready constraints; at another size it refuses.
TEST(Controller, ComputeSizedIsComputeOnTheLoopsOwnWorkspace) {
  std::mt19937 rng(11);
  int readiness_binds = 0;  // cases whose impact-ready constraints changed τ
  for (int n = kMinFixedJoints; n <= kMaxFixedJoints; ++n) {
    for (Preset p : {Preset::baseline, Preset::proposed, Preset::robust, Preset::qp}) {
      for (bool tight : {false, true}) {
        SCOPED_TRACE(std::to_string(n) + " joints, preset " + std::string(to_string(p)) + (tight ? ", tight limits" : ""));
        ArmModel arm = random_arm(n, rng, true);
        for (Link& l : arm.links) l.impulse_limit = 5.0;  // impact readiness, with the torque QP on
        ControllerConfig cfg;
        apply_preset(p, cfg);
        cfg.torque_limit = JointVec::Constant(n, tight ? 20.0 : 2000.0);
        cfg.saturate = tight;
        const JointVec q = random_vec(n, rng, 2.0), qd = random_vec(n, rng, 1.0);
        const TaskTarget target = random_target(rng);
        ArmData data(arm);
        compute_all(arm, data, q, qd);
        Wall wall;
        wall.point = data.joints.col(n) + Vec2(0.05, 0.0);
        Controller c(arm, cfg, wall.normal, DynamicsPath::fastest, Controller::Readiness{wall, 1e-3});
        ASSERT_EQ(c.size(), n);
        ControlOutput generic;
        c.compute(data, qd, data.joints.col(n), target, generic);
        ControlOutput unready;
        Controller(arm, cfg, wall.normal).compute(data, qd, data.joints.col(n), target, unready);
        if (unready.tau != generic.tau) ++readiness_binds;
        testing::at_size(n, [&](auto size) {
          constexpr int N = decltype(size)::value;
          ASSERT_NE(N, Eigen::Dynamic) << n << " joints have a fixed size";
          ArmDataT<N> fixed(arm);
          fixed.assign(data);
          const typename ArmSizes<N>::Vec qdv = qd;
          ControlOutputT<N> out;
          c.compute_sized<N>(fixed, qdv, fixed.joints.col(n), target, out);
          ControlOutput sized;
          sized.assign(out);
          EXPECT_EQ(sized.thdd_min_norm, generic.thdd_min_norm);
          EXPECT_EQ(sized.thetadot_null, generic.thetadot_null);
          EXPECT_EQ(sized.grad_h, generic.grad_h);
          for (const TermInfo& t : kTerms) {
            EXPECT_EQ(sized.term_acceleration[t.term], generic.term_acceleration[t.term]) << t.name;
            EXPECT_EQ(sized.switch_product[t.term], generic.switch_product[t.term]) << t.name;
          }
          EXPECT_EQ(sized.impact_direction, generic.impact_direction);
          EXPECT_EQ(sized.thdd_command, generic.thdd_command);
          EXPECT_EQ(sized.tau, generic.tau);
          EXPECT_EQ(sized.tau_norm, generic.tau_norm);
          EXPECT_EQ(sized.added, generic.added);
          EXPECT_EQ(sized.joints_over_limit, generic.joints_over_limit);
          EXPECT_EQ(sized.task_over_limit, generic.task_over_limit);
          EXPECT_EQ(sized.qp_not_converged, generic.qp_not_converged);
          EXPECT_EQ(sized.exceeds_norm_limit, generic.exceeds_norm_limit);
          EXPECT_EQ(sized.kappa, generic.kappa);
          EXPECT_EQ(sized.kappa_bound.value, generic.kappa_bound.value);
          EXPECT_EQ(sized.h, generic.h);
          EXPECT_EQ(sized.sigma_min, generic.sigma_min);
          EXPECT_EQ(sized.tracking_error, generic.tracking_error);
          if (tight) {
            EXPECT_LE(sized.tau.cwiseAbs().maxCoeff(), 20.0) << "saturated or kept by the QP";
          }
          // A generic controller, or one of another size, has no loop of this size.
          Controller other(arm, cfg, wall.normal, DynamicsPath::generic);
          EXPECT_THROW(other.compute_sized<N>(fixed, qdv, fixed.joints.col(n), target, out), std::logic_error);
        });
      }
    }
  }
  EXPECT_GT(readiness_binds, 0) << "no case had its impact-ready constraints bind";
}

}  // namespace
}  // namespace impactsim::core
