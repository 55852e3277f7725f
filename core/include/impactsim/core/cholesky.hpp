// Cholesky factorization M = Uᵀ D U (the square-root-free LDLᵀ form) for the
// small symmetric positive-definite matrices of the core. Plain loops over the actual size: for n ≲ 30 this is
// several times faster than Eigen's general-size LLT dispatch, and it never
// allocates.
#pragma once

#include <cmath>

#include "impactsim/core/types.hpp"

namespace impactsim::core {

// N is the size when it is known at compile time (the fixed-size plant and
// controller, whose loops then unroll), Eigen::Dynamic otherwise.
template <int N>
class CholeskyFactorT {
 public:
  static constexpr int kMax = N == Eigen::Dynamic ? kMaxJoints : N;
  using Vec = Eigen::Matrix<double, N, 1, Eigen::ColMajor, kMax, 1>;
  using Mat = Eigen::Matrix<double, N, N, Eigen::ColMajor, kMax, kMax>;

  explicit CholeskyFactorT(int n = N == Eigen::Dynamic ? 0 : N)
      : n_(n), u_(Mat::Zero(n, n)), inv_diag_(Vec::Zero(n)) {}

  // Factors the lower triangle of `a` as M = Uᵀ D U (U unit upper
  // triangular, D diagonal): no square roots, one division per column. False
  // if `a` is not positive definite. `inv_first`, if given, is 1 / a(0, 0)
  // computed beforehand (a constant first pivot: the RK4 stage's M_φ), one
  // division fewer on a stage's critical path and the same bits.
  template <typename Matrix>
  bool compute(const Matrix& a, const double* inv_first = nullptr) {
    n_ = static_cast<int>(a.rows());
    u_.resize(n_, n_);
    inv_diag_.resize(n_);
    ok_ = true;
    const int n = size();
    // u_ holds U column-major (every inner loop runs down a column); its
    // strict lower part holds D U, the products the next columns reuse.
    for (int j = 0; j < n; ++j) {
      double d = a(j, j);
      for (int k = 0; k < j; ++k) d -= u_(j, k) * u_(k, j);
      if (!(d > 0.0)) {
        ok_ = false;
        return false;
      }
      inv_diag_[j] = j == 0 && inv_first != nullptr ? *inv_first : 1.0 / d;
      for (int i = j + 1; i < n; ++i) {
        double s = a(i, j);
        for (int k = 0; k < j; ++k) s -= u_(i, k) * u_(k, j);
        u_(i, j) = s;                  // (D U)_ji
        u_(j, i) = s * inv_diag_[j];  // U_ji
      }
    }
    return true;
  }

  bool ok() const { return ok_; }

  // b ← M⁻¹ b
  template <typename Vector>
  void solve_in_place(Vector& b) const {
    solve_sized<N>(b);
  }
  // The same solve with its loops' bound M known at compile time (M = the
  // factor's size; the fixed-size plant on a generic factor).
  template <int M, typename Vector>
  void solve_sized(Vector& b) const {
    const int n = M == Eigen::Dynamic ? n_ : M;
    for (int i = 0; i < n; ++i) {  // Uᵀ y = b
      double s = b[i];
      for (int k = 0; k < i; ++k) s -= u_(k, i) * b[k];
      b[i] = s;
    }
    for (int i = 0; i < n; ++i) b[i] *= inv_diag_[i];  // D z = y
    for (int i = n - 1; i >= 0; --i) {  // U x = z
      const double x = b[i];
      for (int k = 0; k < i; ++k) b[k] -= u_(k, i) * x;
    }
  }

  Vec solve(const Vec& b) const {
    Vec x = b;
    solve_in_place(x);
    return x;
  }

  // Column by column: B ← M⁻¹ B for an n × 2 matrix.
  template <int R, int MaxR>
  void solve_in_place(Eigen::Matrix<double, R, 2, Eigen::ColMajor, MaxR, 2>& b) const {
    for (int c = 0; c < 2; ++c) {
      Eigen::Matrix<double, R, 1, Eigen::ColMajor, MaxR, 1> col = b.col(c);
      solve_in_place(col);
      b.col(c) = col;
    }
  }

  // The same factor held at another size (the fixed-size plant hands its
  // factor to the controller's workspace).
  template <int M>
  void assign(const CholeskyFactorT<M>& other) {
    n_ = other.n_;
    copy_sized(u_, other.u_);
    copy_sized(inv_diag_, other.inv_diag_);
    ok_ = other.ok_;
  }

 private:
  template <int>
  friend class CholeskyFactorT;
  // The loops' bound: a constant the compiler unrolls when N is fixed.
  int size() const { return N == Eigen::Dynamic ? n_ : N; }

  int n_;
  Mat u_;
  Vec inv_diag_;
  bool ok_ = false;
};

using CholeskyFactor = CholeskyFactorT<Eigen::Dynamic>;

}  // namespace impactsim::core
