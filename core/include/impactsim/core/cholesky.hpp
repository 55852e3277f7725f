// Cholesky factorization M = Uᵀ U for the small symmetric positive-definite
// matrices of the core. Plain loops over the actual size: for n ≲ 30 this is
// several times faster than Eigen's general-size LLT dispatch, and it never
// allocates.
#pragma once

#include <cmath>

#include "impactsim/core/types.hpp"

namespace impactsim::core {

class CholeskyFactor {
 public:
  explicit CholeskyFactor(int n = 0) : n_(n), u_(JointMat::Zero(n, n)), inv_diag_(JointVec::Zero(n)) {}

  // Factors the lower triangle of `a`. False if `a` is not positive definite.
  bool compute(const JointMat& a) {
    n_ = static_cast<int>(a.rows());
    u_.resize(n_, n_);
    inv_diag_.resize(n_);
    ok_ = true;
    // u_ holds U = Lᵀ column-major, so that every inner loop runs down a column.
    for (int j = 0; j < n_; ++j) {
      double d = a(j, j);
      for (int k = 0; k < j; ++k) d -= u_(k, j) * u_(k, j);
      if (!(d > 0.0)) {
        ok_ = false;
        return false;
      }
      const double ujj = std::sqrt(d);
      u_(j, j) = ujj;
      inv_diag_[j] = 1.0 / ujj;
      for (int i = j + 1; i < n_; ++i) {
        double s = a(i, j);
        for (int k = 0; k < j; ++k) s -= u_(k, i) * u_(k, j);
        u_(j, i) = s * inv_diag_[j];
      }
    }
    return true;
  }

  bool ok() const { return ok_; }

  // b ← M⁻¹ b
  template <typename Vector>
  void solve_in_place(Vector& b) const {
    for (int i = 0; i < n_; ++i) {  // Uᵀ y = b
      double s = b[i];
      for (int k = 0; k < i; ++k) s -= u_(k, i) * b[k];
      b[i] = s * inv_diag_[i];
    }
    for (int i = n_ - 1; i >= 0; --i) {  // U x = y
      const double x = b[i] * inv_diag_[i];
      b[i] = x;
      for (int k = 0; k < i; ++k) b[k] -= u_(k, i) * x;
    }
  }

  JointVec solve(const JointVec& b) const {
    JointVec x = b;
    solve_in_place(x);
    return x;
  }

  // Column by column: B ← M⁻¹ B for an n × 2 matrix.
  void solve_in_place(JointTaskMat& b) const {
    for (int c = 0; c < b.cols(); ++c) {
      JointVec col = b.col(c);
      solve_in_place(col);
      b.col(c) = col;
    }
  }

 private:
  int n_;
  JointMat u_;
  JointVec inv_diag_;
  bool ok_ = false;
};

}  // namespace impactsim::core
