// The two small quadratic programs of the controller's torque QP
// (ControllerConfig::torque_qp), solved exactly by primal active-set methods
// (Nocedal & Wright, Numerical Optimization, Alg. 16.3). Fixed-capacity
// storage: neither allocates.
//
// The box QP
//   min ½ (x − r)ᵀ G (x − r)   subject to   lo ≤ x ≤ hi,
// G symmetric positive definite (the torques nearest a command). A primal
// active-set method (Nocedal & Wright, Numerical Optimization, Alg. 16.3,
// with bounds as the constraints): from the clamped r, each step solves the
// equality-constrained problem on the free variables (a Cholesky factor of
// G's free block), moves to the first bound in the way, and frees a bound
// whose multiplier has the wrong sign; finitely many steps for a strictly
// convex problem.
#pragma once

#include "impactsim/core/types.hpp"

namespace impactsim::core {

struct BoxQpResult {
  int iterations = 0;
  int active = 0;          // variables at a bound at the solution
  // The KKT conditions hold. False: the method stopped before they did, at
  // its iteration cap, on a failed factorization of the free block (the box
  // QP) or on dependent working rows (the projection); x (z) is then the
  // feasible point it stopped at, not necessarily the nearest.
  bool converged = false;
};

// `max_iterations` 0: the method's own cap, 10·n + 10 (10·rows + 10 for the
// projection). An active-set method ends in finitely many steps, but with
// no bound of that size in general; the cap is not reached on any example
// (warning qp_not_converged says when it is). A smaller one stops earlier
// (tests).
BoxQpResult solve_box_qp(const JointMat& G, const JointVec& r, const JointVec& lo, const JointVec& hi,
                         JointVec& x, int max_iterations = 0);

// Up to 2·kMaxJoints inequalities on up to kMaxJoints variables.
using ConstraintMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 2 * kMaxJoints, kMaxJoints>;
using ConstraintVec = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, 2 * kMaxJoints, 1>;

// The projection onto a polytope
//   min ½ ‖z − z0‖²   subject to   A z ≤ b,
// from a feasible z (in: the start, out: the solution). Each step moves
// toward z0 within the working set's constraints (A_W p = 0), stops at the
// first constraint in the way, and drops a constraint whose multiplier
// (S⁻¹A_W(z0 − z), S = A_W A_Wᵀ) is negative.
BoxQpResult project_onto_polytope(const ConstraintMat& A, const ConstraintVec& b, const JointVec& z0, JointVec& z,
                                  int max_iterations = 0);

}  // namespace impactsim::core
