#include "impactsim/core/arm.hpp"
#include "impactsim/core/sincos.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "test_arms.hpp"

namespace impactsim::core {
namespace {

using testing::random_arm;
using testing::random_vec;

// ---- A second, independent formulation: Jacobians and the Lagrangian. ----

// Centre-of-mass positions directly from the angles.
Eigen::Matrix2Xd com_positions(const ArmModel& arm, const JointVec& q) {
  const int n = arm.dof();
  Eigen::Matrix2Xd c(2, n);
  Vec2 p = Vec2::Zero();
  double phi = 0.0;
  for (int i = 0; i < n; ++i) {
    phi += q[i];
    const Vec2 u(std::cos(phi), std::sin(phi));
    c.col(i) = p + arm.links[i].com * u;
    p += arm.links[i].length * u;
  }
  return c;
}

// M = Σ m_i Jv_iᵀ Jv_i + I_i Jω_iᵀ Jω_i with explicit link Jacobians.
Eigen::MatrixXd mass_by_jacobians(const ArmModel& arm, const JointVec& q) {
  const int n = arm.dof();
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n, n);
  const Eigen::Matrix2Xd c = com_positions(arm, q);
  Eigen::Matrix2Xd joints(2, n);  // p_0..p_{n-1}
  Vec2 p = Vec2::Zero();
  double phi = 0.0;
  for (int i = 0; i < n; ++i) {
    joints.col(i) = p;
    phi += q[i];
    p += arm.links[i].length * Vec2(std::cos(phi), std::sin(phi));
  }
  for (int i = 0; i < n; ++i) {
    Eigen::MatrixXd jv = Eigen::MatrixXd::Zero(2, n);
    Eigen::RowVectorXd jw = Eigen::RowVectorXd::Zero(n);
    for (int j = 0; j <= i; ++j) {
      const Vec2 r = c.col(i) - joints.col(j);
      jv(0, j) = -r.y();
      jv(1, j) = r.x();
      jw(j) = 1.0;
    }
    m += arm.links[i].mass * jv.transpose() * jv + arm.links[i].inertia * jw.transpose() * jw;
  }
  return m;
}

double potential_energy(const ArmModel& arm, const JointVec& q) {
  const Eigen::Matrix2Xd c = com_positions(arm, q);
  double u = 0.0;
  for (int i = 0; i < arm.dof(); ++i) u -= arm.links[i].mass * arm.gravity.dot(c.col(i));
  return u;
}

// ∂M/∂θ_k by central differences of the Jacobian formulation.
std::vector<Eigen::MatrixXd> mass_derivatives(const ArmModel& arm, const JointVec& q) {
  const double h = 1e-6;
  std::vector<Eigen::MatrixXd> dm;
  for (int k = 0; k < arm.dof(); ++k) {
    JointVec qp = q, qm = q;
    qp[k] += h;
    qm[k] -= h;
    dm.push_back((mass_by_jacobians(arm, qp) - mass_by_jacobians(arm, qm)) / (2 * h));
  }
  return dm;
}

// Christoffel-symbol Coriolis matrix C(θ, θ̇), for which Ṁ − 2C is skew.
Eigen::MatrixXd coriolis_matrix(const std::vector<Eigen::MatrixXd>& dm, const JointVec& qd) {
  const int n = static_cast<int>(dm.size());
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(n, n);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        c(k, j) += 0.5 * (dm[i](k, j) + dm[j](k, i) - dm[k](i, j)) * qd[i];
  return c;
}

Eigen::VectorXd gravity_by_potential(const ArmModel& arm, const JointVec& q) {
  const double h = 1e-6;
  Eigen::VectorXd g(arm.dof());
  for (int k = 0; k < arm.dof(); ++k) {
    JointVec qp = q, qm = q;
    qp[k] += h;
    qm[k] -= h;
    g[k] = (potential_energy(arm, qp) - potential_energy(arm, qm)) / (2 * h);
  }
  return g;
}

class RandomArms : public ::testing::TestWithParam<int> {};

TEST_P(RandomArms, DynamicsMatchLagrangianFormulation) {
  const int n = GetParam();
  std::mt19937 rng(1000 + n);
  for (int trial = 0; trial < 5; ++trial) {
    const ArmModel arm = random_arm(n, rng, /*gravity=*/true);
    const JointVec q = random_vec(n, rng, 3.0);
    const JointVec qd = random_vec(n, rng, 2.0);
    ArmData data(arm);
    compute_all(arm, data, q, qd);

    const Eigen::MatrixXd m_ref = mass_by_jacobians(arm, q);
    EXPECT_LT((Eigen::MatrixXd(data.mass) - m_ref).cwiseAbs().maxCoeff(), 1e-10 * m_ref.norm());

    const auto dm = mass_derivatives(arm, q);
    const Eigen::VectorXd n_ref = coriolis_matrix(dm, qd) * qd + gravity_by_potential(arm, q);
    EXPECT_LT((Eigen::VectorXd(data.bias) - n_ref).norm(), 1e-6 * (1.0 + n_ref.norm()))
        << "N ours     = " << data.bias.transpose() << "\nN lagrange  = " << n_ref.transpose();

    // Inverse dynamics agrees with M θ̈ + N.
    const JointVec qdd = random_vec(n, rng, 5.0);
    JointVec tau;
    inverse_dynamics(arm, data, qdd, true, tau);
    const JointVec expected = data.mass * qdd + data.bias;
    EXPECT_LT((tau - expected).norm(), 1e-9 * (1.0 + expected.norm()));

    // And forward dynamics inverts it.
    JointVec qdd_back;
    forward_dynamics(data, tau, qdd_back);
    EXPECT_LT((qdd_back - qdd).norm(), 1e-8 * (1.0 + qdd.norm()));
  }
}

TEST_P(RandomArms, MassMatrixSymmetricPositiveDefinite) {
  const int n = GetParam();
  std::mt19937 rng(2000 + n);
  for (int trial = 0; trial < 20; ++trial) {
    const ArmModel arm = random_arm(n, rng, false);
    ArmData data(arm);
    compute_all(arm, data, random_vec(n, rng, 3.14), JointVec::Zero(n));
    const Eigen::MatrixXd m = data.mass;
    EXPECT_EQ((m - m.transpose()).cwiseAbs().maxCoeff(), 0.0);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(m);
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
    EXPECT_TRUE(data.mass_factor.ok());
    // The factor solves M x = b, for a vector and for an n × 2 matrix.
    const JointVec b = random_vec(n, rng, 10.0);
    const Eigen::VectorXd x = data.mass_factor.solve(b);
    EXPECT_LT((m * x - Eigen::VectorXd(b)).norm(), 1e-12 * (1.0 + b.norm()));
    JointTaskMat b2 = data.jacobian.transpose();
    const Eigen::MatrixXd rhs = b2;
    data.mass_factor.solve_in_place(b2);
    EXPECT_LT((m * Eigen::MatrixXd(b2) - rhs).norm(), 1e-12 * (1.0 + rhs.norm()));
  }
}

TEST(Arm, TheMassFactorRefusesAMatrixThatIsNotPositiveDefinite) {
  CholeskyFactor f;
  JointMat a(3, 3);
  a << 4, 1, 0, 1, 3, 0, 0, 0, 2;
  EXPECT_TRUE(f.compute(a));
  a(2, 2) = 0.0;
  EXPECT_FALSE(f.compute(a));
  EXPECT_FALSE(f.ok());
  a(2, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(f.compute(a));
  a << 1, 2, 0, 2, 1, 0, 0, 0, 1;  // symmetric, eigenvalues 3, -1, 1
  EXPECT_FALSE(f.compute(a));
}

// With 1 / a(0, 0) handed in (the RK4 stage's constant first pivot), the
// same factor to the bit, and the same refusals.
TEST(Arm, TheMassFactorWithItsFirstPivotGivenIsTheSameFactor) {
  std::mt19937 rng(77);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n = 1; n <= 8; ++n) {
    for (int trial = 0; trial < 50; ++trial) {
      Eigen::MatrixXd g = Eigen::MatrixXd::NullaryExpr(n, n, [&] { return u(rng); });
      const JointMat a = g * g.transpose() + 1e-3 * Eigen::MatrixXd::Identity(n, n);
      const double inv0 = 1.0 / a(0, 0);
      CholeskyFactor plain, given;
      ASSERT_TRUE(plain.compute(a));
      ASSERT_TRUE(given.compute(a, &inv0));
      JointVec x = JointVec::NullaryExpr(n, [&] { return u(rng); }), y = x;
      plain.solve_in_place(x);
      given.solve_in_place(y);
      for (int i = 0; i < n; ++i) EXPECT_EQ(x[i], y[i]) << "n = " << n << ", entry " << i;
    }
  }
  JointMat a(3, 3);
  a << 4, 1, 0, 1, 3, 0, 0, 0, 0;  // singular
  const double inv0 = 0.25;
  CholeskyFactor f;
  EXPECT_FALSE(f.compute(a, &inv0));
  a(0, 0) = -4.0;  // the first pivot's own test stays
  EXPECT_FALSE(f.compute(a, &inv0));
}

TEST_P(RandomArms, MassDotMinusTwoCoriolisIsSkewSymmetric) {
  const int n = GetParam();
  std::mt19937 rng(3000 + n);
  const ArmModel arm = random_arm(n, rng, false);
  const JointVec q = random_vec(n, rng, 3.0);
  const JointVec qd = random_vec(n, rng, 2.0);
  const auto dm = mass_derivatives(arm, q);
  Eigen::MatrixXd mdot = Eigen::MatrixXd::Zero(n, n);
  for (int k = 0; k < n; ++k) mdot += dm[k] * qd[k];
  const Eigen::MatrixXd s = mdot - 2.0 * coriolis_matrix(dm, qd);
  EXPECT_LT((s + s.transpose()).cwiseAbs().maxCoeff(), 1e-6 * (1.0 + s.norm()));
  // N (no gravity) is C(θ, θ̇)θ̇ for that same C.
  ArmData data(arm);
  compute_all(arm, data, q, qd);
  const Eigen::VectorXd c_qd = coriolis_matrix(dm, qd) * qd;
  EXPECT_LT((Eigen::VectorXd(data.bias) - c_qd).norm(), 1e-6 * (1.0 + c_qd.norm()));
}

TEST_P(RandomArms, JacobianAndJdotQdotMatchFiniteDifferencesOfKinematics) {
  const int n = GetParam();
  std::mt19937 rng(4000 + n);
  const ArmModel arm = random_arm(n, rng, false);
  const JointVec q = random_vec(n, rng, 3.0);
  const JointVec qd = random_vec(n, rng, 2.0);
  ArmData data(arm);
  compute_all(arm, data, q, qd);
  const double h = 1e-6;
  for (int k = 0; k < n; ++k) {
    JointVec qp = q, qm = q;
    qp[k] += h;
    qm[k] -= h;
    const Vec2 col = (tip_position(arm, qp) - tip_position(arm, qm)) / (2 * h);
    EXPECT_NEAR(col.x(), data.jacobian(0, k), 1e-8);
    EXPECT_NEAR(col.y(), data.jacobian(1, k), 1e-8);
  }
  // J̇θ̇ = d/dt(J)θ̇ along θ(t) = θ + tθ̇.
  ArmData plus(arm), minus(arm);
  kinematics(arm, plus, q + h * qd);
  kinematics(arm, minus, q - h * qd);
  const Vec2 jdot_qdot = (plus.jacobian - minus.jacobian) * qd / (2 * h);
  EXPECT_LT((jdot_qdot - data.jdot_qdot).norm(), 1e-6 * (1.0 + jdot_qdot.norm()));
  EXPECT_LT((tip_position(arm, q) - Vec2(data.joints.col(n))).norm(), 1e-14 * n);
}

TEST_P(RandomArms, EnergyConservedUnderZeroTorque) {
  // Free motion with gravity, RK4 over 2 s. Total energy drifts by less than
  // 1e-5 of the energy scale at 1 ms, and the drift shrinks with the fourth
  // power of the step (ratio ≥ 10 when halving it), as RK4's does.
  const int n = GetParam();
  std::mt19937 rng(5000 + n);
  const ArmModel arm = random_arm(n, rng, true);
  const JointVec q0 = random_vec(n, rng, 3.0);
  const JointVec qd0 = random_vec(n, rng, 1.0);
  ArmData data(arm);
  const JointVec zero = JointVec::Zero(n);
  auto energy = [&](const JointVec& qq, const JointVec& vv) {
    compute_all(arm, data, qq, vv);
    return 0.5 * vv.dot(data.mass * vv) + potential_energy(arm, qq);
  };
  auto accel = [&](const JointVec& qq, const JointVec& vv) {
    compute_all(arm, data, qq, vv);
    JointVec a;
    forward_dynamics(data, zero, a);
    return a;
  };
  auto drift = [&](double dt) {
    JointVec q = q0, qd = qd0;
    const double e0 = energy(q, qd);
    for (int s = 0; s < static_cast<int>(std::lround(2.0 / dt)); ++s) {
      const JointVec a1 = accel(q, qd);
      const JointVec v2 = qd + 0.5 * dt * a1;
      const JointVec a2 = accel(q + 0.5 * dt * qd, v2);
      const JointVec v3 = qd + 0.5 * dt * a2;
      const JointVec a3 = accel(q + 0.5 * dt * v2, v3);
      const JointVec v4 = qd + dt * a3;
      const JointVec a4 = accel(q + dt * v3, v4);
      q += dt / 6.0 * (qd + 2 * v2 + 2 * v3 + v4);
      qd += dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4);
    }
    return std::abs(energy(q, qd) - e0);
  };
  compute_all(arm, data, q0, qd0);
  const double scale = 1.0 + 0.5 * qd0.dot(data.mass * qd0) + std::abs(energy(q0, qd0));
  const double coarse = drift(1e-3), fine = drift(5e-4);
  EXPECT_LT(coarse, 1e-5 * scale);
  if (coarse > 1e-11 * scale) {
    EXPECT_GT(coarse / fine, 10.0) << coarse << " vs " << fine;
  }
}

// N is inverse dynamics at θ̈ = 0 (the absolute-angle N and recursive
// Newton-Euler agree).
TEST_P(RandomArms, BiasIsInverseDynamicsAtZeroAcceleration) {
  const int n = GetParam();
  std::mt19937 rng(3000 + n);
  for (int trial = 0; trial < 5; ++trial) {
    const ArmModel arm = random_arm(n, rng, /*gravity=*/trial % 2 == 0);
    const JointVec q = random_vec(n, rng, 3.0), qd = random_vec(n, rng, 2.0);
    ArmData full(arm);
    compute_all(arm, full, q, qd);
    JointVec rnea;
    inverse_dynamics(arm, full, JointVec::Zero(n), true, rnea);
    EXPECT_LT((rnea - full.bias).norm(), 1e-12 * (1.0 + rnea.norm()));
  }
}

// A predicted state's workspace: compute_all_near gives compute_all's
// every field to round-off near the reference, its bits far from it.
TEST_P(RandomArms, ComputeAllNearAWorkspaceAgreesWithComputeAll) {
  const int n = GetParam();
  std::mt19937 rng(3200 + n);
  for (int trial = 0; trial < 10; ++trial) {
    const ArmModel arm = random_arm(n, rng, /*gravity=*/trial % 2 == 0);
    const JointVec q_near = random_vec(n, rng, 3.0), qd = random_vec(n, rng, 2.0);
    const JointVec q = q_near + random_vec(n, rng, 0.9 * kNearAngle / n);
    ArmData near(arm), whole(arm), rotated(arm);
    compute_all(arm, near, q_near, -qd);
    compute_all(arm, rotated, JointVec::Constant(n, 0.7), JointVec::Constant(n, -0.4));
    compute_all(arm, whole, q, qd);
    compute_all_near(arm, rotated, q, qd, near);
    auto expect_close = [](const char* what, const auto& a, const auto& b) {
      EXPECT_LT((a - b).norm(), 1e-13 * (1.0 + b.norm())) << what;
    };
    expect_close("joints", rotated.joints, whole.joints);
    expect_close("axes", rotated.axes, whole.axes);
    expect_close("jacobian", rotated.jacobian, whole.jacobian);
    expect_close("jdot_qdot", rotated.jdot_qdot, whole.jdot_qdot);
    expect_close("mass", rotated.mass, whole.mass);
    expect_close("bias", rotated.bias, whole.bias);
    EXPECT_EQ(rotated.abs_rate, whole.abs_rate);
    // Rotated from the reference: from one whose axes point the other way,
    // the links do.
    ArmData flipped = near;
    flipped.axes = -near.axes;
    compute_all_near(arm, rotated, q, qd, flipped);
    expect_close("joints from a flipped reference", -rotated.joints, whole.joints);
    const JointVec far = q_near + JointVec::Constant(n, 2.0 * kNearAngle);
    compute_all(arm, whole, far, qd);
    compute_all_near(arm, rotated, far, qd, near);
    EXPECT_EQ(rotated.joints, whole.joints);
    EXPECT_EQ(rotated.jacobian, whole.jacobian);
    EXPECT_EQ(rotated.mass, whole.mass);
    EXPECT_EQ(rotated.bias, whole.bias);
  }
}

INSTANTIATE_TEST_SUITE_P(N2to7, RandomArms, ::testing::Range(2, 8));

TEST(Arm, PaperArmAtStartPose) {
  const ArmModel arm = ArmModel::paper();
  EXPECT_EQ(arm.dof(), 3);
  EXPECT_TRUE(arm.redundant());
  EXPECT_DOUBLE_EQ(arm.links[0].inertia, 10.0 / 12.0);
  const JointVec q = testing::degrees({180, -90, 0});
  const Vec2 tip = tip_position(arm, q);
  EXPECT_NEAR(tip.x(), -1.0, 1e-12);
  EXPECT_NEAR(tip.y(), 2.0, 1e-12);
}

TEST(Arm, SigmaMinMatchesSvd) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 2 + trial % 6;
    const ArmModel arm = random_arm(n, rng, false);
    ArmData data(arm);
    kinematics(arm, data, random_vec(n, rng, 3.14));
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(Eigen::MatrixXd(data.jacobian));
    EXPECT_NEAR(jacobian_sigma_min(data.jacobian), svd.singularValues()(1), 1e-10);
  }
  // Outstretched arm: rank one.
  const ArmModel arm = ArmModel::paper();
  ArmData data(arm);
  kinematics(arm, data, JointVec::Zero(3));
  EXPECT_LT(jacobian_sigma_min(data.jacobian), 1e-7);
}

}  // namespace
}  // namespace impactsim::core
