#include "impactsim/core/box_qp.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>

namespace impactsim::core {

BoxQpResult solve_box_qp(const JointMat& G, const JointVec& r, const JointVec& lo, const JointVec& hi,
                         JointVec& x, int max_iterations) {
  const int n = static_cast<int>(r.size());
  BoxQpResult result;
  // The working set: -1 at the lower bound, +1 at the upper, 0 free.
  int at[kMaxJoints] = {0};
  x = r.cwiseMax(lo).cwiseMin(hi);
  for (int i = 0; i < n; ++i) {
    if (x[i] == lo[i] && r[i] < lo[i]) at[i] = -1;
    if (x[i] == hi[i] && r[i] > hi[i]) at[i] = 1;
  }
  const double scale = std::max(1.0, G.diagonal().head(n).cwiseAbs().maxCoeff());
  const double tolerance = 1e-12 * scale * std::max(1.0, r.head(n).cwiseAbs().maxCoeff());
  int free_index[kMaxJoints];
  JointMat g_ff;
  JointVec rhs, step(n), gradient(n);
  Eigen::LLT<JointMat> llt;
  const int cap = max_iterations > 0 ? max_iterations : 10 * n + 10;
  // After a full step the point is the minimum on its working set (up to
  // round-off, which an ill-conditioned G makes larger than any fixed
  // threshold on the next step): go to the multipliers.
  bool at_minimum = false;
  for (; result.iterations < cap; ++result.iterations) {
    gradient.noalias() = G.lazyProduct(x - r);
    int m = 0;
    for (int i = 0; i < n; ++i)
      if (at[i] == 0) free_index[m++] = i;
    step.setZero(n);
    if (m > 0 && !at_minimum) {
      g_ff.resize(m, m);
      rhs.resize(m);
      for (int a = 0; a < m; ++a) {
        rhs[a] = -gradient[free_index[a]];
        for (int b = 0; b < m; ++b) g_ff(a, b) = G(free_index[a], free_index[b]);
      }
      llt.compute(g_ff);
      if (llt.info() != Eigen::Success) break;  // numerically not positive definite: stop where it is (feasible)
      rhs = llt.solve(rhs);
      for (int a = 0; a < m; ++a) step[free_index[a]] = rhs[a];
    }
    if (at_minimum || step.lpNorm<Eigen::Infinity>() <= 1e-14 * std::max(1.0, x.lpNorm<Eigen::Infinity>())) {
      at_minimum = false;
      // A minimum on the working set: free the bound whose multiplier is
      // most negative (at the upper bound λ = −g, at the lower λ = g).
      int worst = -1;
      double most = -tolerance;
      for (int i = 0; i < n; ++i) {
        if (at[i] == 0) continue;
        const double lambda = at[i] > 0 ? -gradient[i] : gradient[i];
        if (lambda < most) {
          most = lambda;
          worst = i;
        }
      }
      if (worst < 0) {
        result.converged = true;
        break;
      }
      at[worst] = 0;
      continue;
    }
    // The longest step along `step` that stays within the bounds.
    double alpha = 1.0;
    int blocking = -1;
    for (int i = 0; i < n; ++i) {
      if (at[i] != 0 || step[i] == 0.0) continue;
      const double room = step[i] > 0 ? (hi[i] - x[i]) / step[i] : (lo[i] - x[i]) / step[i];
      if (room < alpha) {
        alpha = std::max(0.0, room);
        blocking = i;
      }
    }
    x += alpha * step;
    at_minimum = blocking < 0;
    if (blocking >= 0) {
      at[blocking] = step[blocking] > 0 ? 1 : -1;
      x[blocking] = at[blocking] > 0 ? hi[blocking] : lo[blocking];
    }
  }
  for (int i = 0; i < n; ++i) result.active += at[i] != 0;
  return result;
}

BoxQpResult project_onto_polytope(const ConstraintMat& A, const ConstraintVec& b, const JointVec& z0, JointVec& z,
                                  int max_iterations) {
  const int k = static_cast<int>(A.rows()), m = static_cast<int>(A.cols());
  BoxQpResult result;
  bool working[2 * kMaxJoints] = {false};
  int index[kMaxJoints];
  ConstraintMat a_w;  // the working set's rows
  JointMat s;
  JointVec d(m), p(m), lambda;
  Eigen::LLT<JointMat> llt;
  const double scale = std::max(1.0, z0.lpNorm<Eigen::Infinity>());
  bool at_minimum = false;
  const int cap = max_iterations > 0 ? max_iterations : 10 * k + 10;
  for (; result.iterations < cap; ++result.iterations) {
    d = z0 - z;
    int w = 0;
    for (int i = 0; i < k && w < m; ++i)
      if (working[i]) index[w++] = i;
    if (w > 0) {
      a_w.resize(w, m);
      for (int r = 0; r < w; ++r) a_w.row(r) = A.row(index[r]);
      s.noalias() = a_w * a_w.transpose();
      llt.compute(s);
      if (llt.info() != Eigen::Success) break;  // dependent working rows: stop at the current (feasible) z
      lambda = llt.solve(a_w * d);  // the multipliers, when p = 0
      p = d - a_w.transpose() * lambda;
    } else {
      p = d;
    }
    // m independent working rows leave no direction: p is round-off, and a
    // step along it would block on more rows than there are variables, which
    // the working set then leaves out (review: an infeasible z reported
    // converged).
    if (at_minimum || w >= m || p.lpNorm<Eigen::Infinity>() <= 1e-13 * scale) {
      at_minimum = false;
      int worst = -1;
      double most = -1e-12 * scale;
      for (int r = 0; r < w; ++r)
        if (lambda[r] < most) {
          most = lambda[r];
          worst = index[r];
        }
      if (worst < 0) {
        result.converged = true;
        break;
      }
      working[worst] = false;
      continue;
    }
    double alpha = 1.0;
    int blocking = -1;
    for (int i = 0; i < k; ++i) {
      if (working[i]) continue;
      const double ap = A.row(i).dot(p);
      // Not toward the constraint, or only by round-off (a row in the span
      // of the working set's): it cannot block.
      if (ap <= 1e-12 * A.row(i).norm() * p.norm()) continue;
      const double room = (b[i] - A.row(i).dot(z)) / ap;
      if (room < alpha) {
        alpha = std::max(0.0, room);
        blocking = i;
      }
    }
    z += alpha * p;
    at_minimum = blocking < 0;
    if (blocking >= 0) working[blocking] = true;
  }
  for (int i = 0; i < k; ++i) result.active += working[i];
  return result;
}

}  // namespace impactsim::core
