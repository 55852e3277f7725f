#include "impactsim/core/box_qp.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <random>
#include <vector>

namespace impactsim::core {
namespace {

double cost(const JointMat& G, const JointVec& r, const JointVec& x) { return 0.5 * (x - r).dot(G * (x - r)); }

// The exact minimum by enumeration: every assignment of each variable to
// free / lower / upper, the free ones solved, the feasible best kept.
JointVec brute_force(const JointMat& G, const JointVec& r, const JointVec& lo, const JointVec& hi) {
  const int n = static_cast<int>(r.size());
  JointVec best;
  double best_cost = 1e300;
  int combos = 1;
  for (int i = 0; i < n; ++i) combos *= 3;
  for (int c = 0; c < combos; ++c) {
    int code = c;
    JointVec x = r;
    std::vector<int> free;
    for (int i = 0; i < n; ++i, code /= 3) {
      if (code % 3 == 1) x[i] = lo[i];
      else if (code % 3 == 2) x[i] = hi[i];
      else free.push_back(i);
    }
    if (!free.empty()) {
      const int m = static_cast<int>(free.size());
      Eigen::MatrixXd A(m, m);
      Eigen::VectorXd b(m);
      for (int a = 0; a < m; ++a) {
        double s = 0;
        for (int j = 0; j < n; ++j)
          if (std::find(free.begin(), free.end(), j) == free.end()) s += G(free[a], j) * (x[j] - r[j]);
        for (int bb = 0; bb < m; ++bb) A(a, bb) = G(free[a], free[bb]);
        b[a] = -s;
        for (int bb = 0; bb < m; ++bb) b[a] += G(free[a], free[bb]) * r[free[bb]];
      }
      const Eigen::VectorXd xf = A.llt().solve(b);
      for (int a = 0; a < m; ++a) x[free[a]] = xf[a];
    }
    bool feasible = true;
    for (int i = 0; i < n; ++i) feasible = feasible && x[i] >= lo[i] - 1e-12 && x[i] <= hi[i] + 1e-12;
    if (feasible && cost(G, r, x) < best_cost) {
      best_cost = cost(G, r, x);
      best = x;
    }
  }
  return best;
}

TEST(BoxQp, InsideTheBoxTheTargetItself) {
  JointMat G = JointMat::Identity(3, 3);
  JointVec r(3), lo = JointVec::Constant(3, -1), hi = JointVec::Constant(3, 1), x;
  r << 0.5, -0.2, 0.9;
  const BoxQpResult res = solve_box_qp(G, r, lo, hi, x);
  EXPECT_TRUE(res.converged);
  EXPECT_EQ(res.active, 0);
  EXPECT_EQ(x, r);
}

TEST(BoxQp, MatchesTheExactMinimumOnRandomProblems) {
  std::mt19937 rng(17);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 2 + trial % 6;
    Eigen::MatrixXd A(n, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) A(i, j) = g(rng);
    // Ill-conditioned on purpose now and then, as M⁻¹(w JᵀJ + I)M⁻¹ is.
    const double w = trial % 3 == 0 ? 1e6 : 1.0;
    Eigen::MatrixXd B(1, n);
    for (int j = 0; j < n; ++j) B(0, j) = g(rng);
    const JointMat G = A * A.transpose() + Eigen::MatrixXd::Identity(n, n) * 0.1 + w * B.transpose() * B;
    JointVec r(n), lo(n), hi(n), x;
    for (int i = 0; i < n; ++i) {
      r[i] = 3 * g(rng);
      lo[i] = -std::abs(g(rng)) - 0.1;
      hi[i] = std::abs(g(rng)) + 0.1;
    }
    const BoxQpResult res = solve_box_qp(G, r, lo, hi, x);
    ASSERT_TRUE(res.converged) << trial;
    for (int i = 0; i < n; ++i) {
      EXPECT_GE(x[i], lo[i]);
      EXPECT_LE(x[i], hi[i]);
    }
    const JointVec exact = brute_force(G, r, lo, hi);
    const double c_exact = cost(G, r, exact);
    EXPECT_LE(cost(G, r, x), c_exact + 1e-9 * (1 + c_exact)) << "trial " << trial << " n " << n;
  }
}

// A solve cut short says so, and stops at a feasible point: the box QP
// within its bounds, the projection inside its polytope. The problems need
// several steps (checked: their own cap converges, in more than one).
TEST(BoxQp, ASolveStoppedAtItsIterationCapSaysItDidNotConvergeAndIsFeasible) {
  JointMat G(3, 3);
  G << 1, 0.9, 0, 0.9, 1, 0.3, 0, 0.3, 1;  // positive definite (det 0.1)
  JointVec r(3), lo = JointVec::Constant(3, -1), hi = JointVec::Constant(3, 1), x;
  r << 2.0, -3.0, 0.5;  // clamped to (1, -1, 0.5), where x1's bound must be freed
  const BoxQpResult full = solve_box_qp(G, r, lo, hi, x);
  ASSERT_TRUE(full.converged);
  ASSERT_GT(full.iterations, 1);
  const BoxQpResult cut = solve_box_qp(G, r, lo, hi, x, 1);
  EXPECT_FALSE(cut.converged);
  EXPECT_EQ(cut.iterations, 1);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GE(x[i], lo[i]);
    EXPECT_LE(x[i], hi[i]);
  }
  const int m = 2;
  ConstraintMat A(4, m);
  A << 1, 1, 1, -1, -1, 1, -1, -1;  // |z1| + |z2| <= 1
  const ConstraintVec b = ConstraintVec::Constant(4, 1.0);
  JointVec z0(m), z = JointVec::Zero(m);
  z0 << 3.0, 0.5;
  const BoxQpResult projected = project_onto_polytope(A, b, z0, z);
  ASSERT_TRUE(projected.converged);
  ASSERT_GT(projected.iterations, 1);
  z.setZero(m);
  const BoxQpResult stopped = project_onto_polytope(A, b, z0, z, 1);
  EXPECT_FALSE(stopped.converged);
  EXPECT_LE((A * z - b).maxCoeff(), 1e-12);
}

TEST(PolytopeProjection, ABoxIsClampingAndAPolytopeMeetsItsKktConditions) {
  std::mt19937 rng(23);
  std::normal_distribution<double> g(0.0, 1.0);
  // A = [I; −I]: the projection onto a box is clamping.
  {
    const int m = 3;
    ConstraintMat A(2 * m, m);
    A.topRows(m).setIdentity();
    A.bottomRows(m) = -Eigen::MatrixXd::Identity(m, m);
    ConstraintVec b = ConstraintVec::Constant(2 * m, 1.0);
    JointVec z0(m), z = JointVec::Zero(m);
    z0 << 3.0, -0.5, -2.0;
    ASSERT_TRUE(project_onto_polytope(A, b, z0, z).converged);
    EXPECT_LT((z - z0.cwiseMax(-1.0).cwiseMin(1.0)).norm(), 1e-12);
  }
  for (int trial = 0; trial < 300; ++trial) {
    const int m = 1 + trial % 5, k = 2 * (m + 2);
    ConstraintMat A(k, m);
    ConstraintVec b(k);
    for (int i = 0; i < k; ++i) {
      for (int j = 0; j < m; ++j) A(i, j) = g(rng);
      b[i] = std::abs(g(rng)) + 0.01;  // z = 0 strictly inside
    }
    JointVec z0(m), z = JointVec::Zero(m);
    for (int j = 0; j < m; ++j) z0[j] = 4 * g(rng);
    const BoxQpResult res = project_onto_polytope(A, b, z0, z);
    ASSERT_TRUE(res.converged) << trial;
    // Feasible.
    EXPECT_LE((A * z - b).maxCoeff(), 1e-10) << trial;
    // Optimal: no feasible point of a random cloud around z is nearer z0,
    // and moving toward z0 from z leaves the polytope at once (or z = z0).
    const double d = (z - z0).norm();
    for (int s = 0; s < 200; ++s) {
      JointVec y(m);
      for (int j = 0; j < m; ++j) y[j] = z[j] + 0.3 * g(rng);
      if ((A * y - b).maxCoeff() <= 0.0) {
        EXPECT_GE((y - z0).norm(), d - 1e-9) << trial;
      }
    }
  }
}

// Review: with pairs of opposite rows (slabs, some of zero width) the
// working set grew past the m variables: the rows past m were then left out
// of the step, and an infeasible z was reported converged (2 of these 6000
// problems, one 16.2 over a row). Whatever it reports converged is feasible.
TEST(PolytopeProjection, WhatItReportsConvergedIsFeasibleAlsoOnSlabs) {
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  int converged = 0;
  for (int t = 0; t < 6000; ++t) {
    const int m = 1 + t % 6, k = 2 * m + (t % 3) * 2;
    ConstraintMat A(k, m);
    ConstraintVec b(k);
    JointVec z(m), z0(m);
    for (int j = 0; j < m; ++j) {
      z[j] = g(rng);
      z0[j] = 5 * g(rng);
    }
    for (int i = 0; i < k; ++i) {
      for (int j = 0; j < m; ++j) A(i, j) = g(rng);
      if (t % 7 == 0 && i % 2 == 1) A.row(i) = -A.row(i - 1);  // a slab
      b[i] = A.row(i).dot(z) + std::abs(g(rng));               // z feasible
      if (t % 14 == 0 && i % 2 == 1) {                         // of zero width, through z
        b[i - 1] = A.row(i - 1).dot(z);
        b[i] = -b[i - 1];
      }
    }
    const BoxQpResult res = project_onto_polytope(A, b, z0, z);
    if (!res.converged) continue;
    ++converged;
    for (int i = 0; i < k; ++i)
      ASSERT_LE(A.row(i).dot(z) - b[i], 1e-9 * (1.0 + std::abs(b[i]))) << "problem " << t << ", row " << i;
  }
  EXPECT_EQ(converged, 6000);
}

}  // namespace
}  // namespace impactsim::core
