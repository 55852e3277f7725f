// Fixed-capacity Eigen types shared by the whole core.
//
// Every joint-space vector and matrix has a compile-time maximum size, so the
// step loop keeps all of its storage (and every temporary Eigen creates) on
// the stack or inside a reusable workspace: no heap allocation per step.
#pragma once

#include <cstring>
#include <type_traits>

#include <Eigen/Core>

namespace impactsim::core {

// Largest arm the core accepts. Validation rejects more links with a message
// naming this limit; raising it costs stack space (kMaxJoints² doubles per
// matrix), not correctness.
inline constexpr int kMaxJoints = 32;

using JointVec = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxJoints, 1>;
using JointMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor,
                               kMaxJoints, kMaxJoints>;
// 2 × n: task Jacobian of a planar arm's tip, or a list of n planar points.
using TaskJointMat = Eigen::Matrix<double, 2, Eigen::Dynamic, Eigen::ColMajor, 2, kMaxJoints>;
// n × 2: a generalized inverse of the task Jacobian.
using JointTaskMat = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::ColMajor, kMaxJoints, 2>;
// 2 × (n+1): base, every joint and the tip.
using PointList = Eigen::Matrix<double, 2, Eigen::Dynamic, Eigen::ColMajor, 2, kMaxJoints + 1>;

using Vec2 = Eigen::Vector2d;
using Mat2 = Eigen::Matrix2d;

// dst = src from a compile-time-sized matrix into a fixed-capacity one of
// the same shape: the size set, and the coefficients copied as one block of
// the source's size (a few moves, where Eigen's assignment to a runtime size
// loops). Any other pair: Eigen's assignment.
template <typename Dst, typename Src>
void copy_sized(Dst& dst, const Src& src) {
  if constexpr (Src::SizeAtCompileTime == Eigen::Dynamic || Dst::SizeAtCompileTime != Eigen::Dynamic) {
    dst = src;
  } else {
    static_assert(std::is_same_v<typename Dst::Scalar, double> && std::is_same_v<typename Src::Scalar, double>);
    static_assert(static_cast<int>(Dst::IsRowMajor) == static_cast<int>(Src::IsRowMajor), "one storage order");
    static_assert(static_cast<int>(Dst::MaxSizeAtCompileTime) >= static_cast<int>(Src::SizeAtCompileTime),
                  "room for the source");
    dst.resize(src.rows(), src.cols());
    std::memcpy(dst.data(), src.data(), sizeof(double) * Src::SizeAtCompileTime);
  }
}

// 90° counter-clockwise rotation: ẑ × v for a planar vector v.
inline Vec2 perp(const Vec2& v) { return Vec2(-v.y(), v.x()); }
// z-component of the planar cross product a × b.
inline double cross2(const Vec2& a, const Vec2& b) { return a.x() * b.y() - a.y() * b.x(); }

// Sums in index order. Eigen's own products and reductions (dot, squaredNorm)
// sum in an order that depends on whether the size is known at compile time;
// these give the same bits at every size, so the controller's fixed-size and
// generic paths agree exactly. a has at least one column.
//
// out = A v, column by column: every out_i summed in the order of k.
// Always inlined (both): called a few times a control period on 3 × 3
// matrices, where the call cost as much as the product (−2.3 % of a
// baseline period's instructions, the same bits).
template <typename Mat, typename Vec, typename Out>
__attribute__((always_inline)) inline void ordered_product(const Mat& a, const Vec& v, Out& out) {
  eigen_assert(a.cols() > 0);
  out.noalias() = a.col(0) * v[0];
  for (Eigen::Index k = 1; k < a.cols(); ++k) out.noalias() += a.col(k) * v[k];
}
// out = A B for a matrix B, in the same order.
template <typename MatA, typename MatB, typename Out>
__attribute__((always_inline)) inline void ordered_matrix_product(const MatA& a, const MatB& b, Out& out) {
  eigen_assert(a.cols() > 0);
  out.noalias() = a.col(0) * b.row(0);
  for (Eigen::Index k = 1; k < a.cols(); ++k) out.noalias() += a.col(k) * b.row(k);
}
// aᵀb
template <typename VecA, typename VecB>
double ordered_dot(const VecA& a, const VecB& b) {
  double s = 0.0;
  for (Eigen::Index i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

}  // namespace impactsim::core
