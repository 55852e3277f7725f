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

}  // namespace
}  // namespace impactsim::core
