#include "impactsim/core/impulse_floor.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include "impactsim/core/impact.hpp"
#include "impactsim/core/keyed_cache.hpp"
#include "impactsim/core/run_health.hpp"

namespace impactsim::core {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kNegInf = -std::numeric_limits<double>::infinity();

// H and its projection onto the self-motion manifold through one point.
class Manifold {
 public:
  Manifold(const ArmModel& arm, const Vec2& point, const Vec2& normal, const std::vector<Wall>& walls)
      : arm_(arm), data_(arm), point_(point), normal_(normal), walls_(walls), n_(arm.dof()),
        zero_(JointVec::Zero(arm.dof())) {}

  int dof() const { return n_; }
  int evaluations() const { return evaluations_; }

  // The pose with absolute angles `phi` (links 3..n) on elbow branch
  // `branch` (±1); false if links 1 and 2 cannot reach the wrist point.
  bool pose(const double* phi, int branch, JointVec& theta) const {
    Vec2 wrist = point_;
    for (int k = 2; k < n_; ++k)
      wrist -= arm_.links[static_cast<std::size_t>(k)].length * Vec2(std::cos(phi[k - 2]), std::sin(phi[k - 2]));
    const double l1 = arm_.links[0].length, l2 = arm_.links[1].length;
    const double c2 = (wrist.squaredNorm() - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
    if (!(std::abs(c2) <= 1.0)) return false;
    theta.resize(n_);
    theta[1] = branch * std::acos(c2);
    theta[0] = std::atan2(wrist.y(), wrist.x()) - std::atan2(l2 * std::sin(theta[1]), l1 + l2 * std::cos(theta[1]));
    double prev = theta[0] + theta[1];
    for (int k = 2; k < n_; ++k) {
      theta[k] = phi[k - 2] - prev;
      prev = phi[k - 2];
    }
    return true;
  }

  // The pose's representative within the joints' angle limits (each angle
  // shifted by whole turns into [angle_min, angle_max]; joints without limits
  // wrapped to (−π, π]); false if some joint cannot be.
  bool admit(JointVec& theta) const {
    for (int i = 0; i < n_; ++i) {
      const Link& l = arm_.links[static_cast<std::size_t>(i)];
      double a = std::remainder(theta[i], 2.0 * kPi);
      if (a <= -kPi) a += 2.0 * kPi;
      if (std::isfinite(l.angle_min)) {
        a += 2.0 * kPi * std::ceil((l.angle_min - a) / (2.0 * kPi));
        if (a > l.angle_max) return false;
      }
      theta[i] = a;
    }
    return true;
  }

  // No joint but the base (which cannot move) and the tip (which is on the
  // wall) behind a wall: a pose with an elbow through a wall is not one
  // the arm can meet the wall in.
  bool clear_of_walls(const JointVec& theta) {
    if (walls_.empty()) return true;
    kinematics(arm_, data_, theta);
    for (int p = 1; p < n_; ++p)
      for (const Wall& w : walls_)
        if (w.signed_distance(data_.joints.col(p)) < -1e-12) return false;
    return true;
  }

  double h(const JointVec& theta) {
    ++evaluations_;
    compute_all(arm_, data_, theta, zero_);
    return impact_measure(data_, normal_);
  }

  // H, and the gradient of H projected onto the manifold, at theta.
  double projected_gradient(const JointVec& theta, JointVec& d) {
    ++evaluations_;
    compute_all(arm_, data_, theta, zero_);
    ImpactModel im;
    impact_model(arm_, data_, normal_, im);
    const TaskJointMat& J = data_.jacobian;
    const Mat2 jjt = J * J.transpose();
    d = im.grad_h - J.transpose() * jjt.inverse() * (J * im.grad_h);  // (I − J⁺J)∇H
    return im.h;
  }

  // Why the last h_of was −∞: a bound (a wall, an angle limit) rather than
  // the edge of the parametrisation (links 1 and 2 cannot reach).
  bool bounded_ = false;

  // H at parameters phi on `branch`; −∞ off the manifold or its limits.
  double h_of(const std::vector<double>& phi, int branch, JointVec& theta) {
    bounded_ = false;
    if (!pose(phi.data(), branch, theta)) return kNegInf;  // the parametrisation's edge, not a bound
    if (!admit(theta) || !clear_of_walls(theta)) {
      bounded_ = true;
      return kNegInf;
    }
    return h(theta);
  }

  // BFGS ascent over the parameters from phi (on `branch`), with central-
  // difference gradients of H(pose(φ)) and a backtracking line search.
  // Leaves the best pose in theta and ‖(I − J⁺J)∇H‖ there in gradient;
  // returns H there.
  double refine(std::vector<double> phi, int branch, JointVec& theta, double& gradient, bool& on_bound) {
    const int m = n_ - 2;
    on_bound = false;
    JointVec scratch;
    double h0 = h_of(phi, branch, theta);
    if (m > 0 && h0 > kNegInf) {
      auto grad = [&](const std::vector<double>& p, Eigen::VectorXd& g) {
        constexpr double step = 1e-5;
        std::vector<double> q = p;
        g.resize(m);
        for (int i = 0; i < m; ++i) {
          q[i] = p[i] + step;
          const double up = h_of(q, branch, scratch);
          q[i] = p[i] - step;
          const double down = h_of(q, branch, scratch);
          q[i] = p[i];
          // At a bound (a wall, a limit, the manifold's edge): one-sided.
          if (up == kNegInf && down == kNegInf) return false;
          const double here = (up == kNegInf || down == kNegInf) ? h_of(p, branch, scratch) : 0.0;
          g[i] = up == kNegInf ? (here - down) / step : down == kNegInf ? (up - here) / step : (up - down) / (2 * step);
        }
        return true;
      };
      Eigen::MatrixXd inv_hessian = Eigen::MatrixXd::Identity(m, m);  // of −H
      Eigen::VectorXd g, g_new;
      if (grad(phi, g)) {
        for (int it = 0; it < 200 && g.norm() > kFloorTolerance; ++it) {
          Eigen::VectorXd dir = inv_hessian * g;  // ascent
          if (dir.dot(g) <= 0) {
            inv_hessian.setIdentity();
            dir = g;
          }
          const double max_step = 0.5 / std::max(1e-300, dir.cwiseAbs().maxCoeff());  // ≤ 0.5 rad per parameter
          double a = std::min(1.0, max_step);
          std::vector<double> trial(phi.size());
          double h_trial = kNegInf;
          for (int ls = 0; ls < 60; ++ls, a *= 0.5) {
            for (int i = 0; i < m; ++i) trial[i] = phi[i] + a * dir[i];
            h_trial = h_of(trial, branch, scratch);
            if (h_trial == kNegInf && bounded_) {
              // Past a bound: the farthest admissible point along dir, by bisection.
              double in = 0.0, out = a;
              for (int b = 0; b < 60; ++b) {
                const double mid = 0.5 * (in + out);
                for (int i = 0; i < m; ++i) trial[i] = phi[i] + mid * dir[i];
                const bool rejected = h_of(trial, branch, scratch) == kNegInf;
                if (rejected && !bounded_) {  // the parametrisation's edge first: not a bound
                  in = -1.0;
                  break;
                }
                (rejected ? out : in) = mid;
              }
              if (in < 0.0) {  // met the edge: an ordinary failed trial, halve on
                h_trial = kNegInf;
                continue;
              }
              for (int i = 0; i < m; ++i) trial[i] = phi[i] + in * dir[i];
              h_trial = h_of(trial, branch, scratch);
              if (h_trial > h0) {
                on_bound = true;
                a = in;
                break;
              }
              h_trial = kNegInf;
              a = in;
              continue;
            }
            if (h_trial > h0 + 1e-4 * a * dir.dot(g)) break;  // Armijo
            h_trial = kNegInf;
          }
          if (h_trial == kNegInf) break;
          if (on_bound) {  // the ascent met a bound: it ends there
            phi = trial;
            h0 = h_trial;
            break;
          }
          if (!grad(trial, g_new)) {
            phi = trial;
            h0 = h_trial;
            break;
          }
          const Eigen::VectorXd sk = a * dir, yk = g - g_new;  // y of −H
          phi = trial;
          h0 = h_trial;
          const double sy = sk.dot(yk);
          if (sy > 1e-16) {
            const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(m, m);
            const double rho = 1.0 / sy;
            inv_hessian = (I - rho * sk * yk.transpose()) * inv_hessian * (I - rho * yk * sk.transpose()) +
                          rho * sk * sk.transpose();
          }
          g = g_new;
        }
      }
      h0 = h_of(phi, branch, theta);
    }
    if (h0 > kNegInf && !on_bound) polish(theta, h0);
    JointVec d;
    if (h0 > kNegInf) projected_gradient(theta, d);
    gradient = h0 > kNegInf ? d.norm() : 0.0;
    return h0;
  }

  // Newton's method on the KKT conditions of max H(θ) s.t. x(θ) = p
  // (∇H = Jᵀλ), from the BFGS result, in joint space: no parametrisation
  // edge (links 1 and 2 straight or folded) stops it. The Hessian of the
  // Lagrangian by central differences of its analytic gradient. Kept only
  // if it stays on the manifold and within the limits, does not lower H and
  // ends at a maximum (the reduced Hessian ZᵀWZ negative semidefinite).
  void polish(JointVec& theta, double& h0) {
    const int n = n_;
    auto lagrangian_gradient = [&](const JointVec& th, const Eigen::Vector2d& lambda, Eigen::VectorXd& r) {
      compute_all(arm_, data_, th, zero_);
      ++evaluations_;
      ImpactModel im;
      impact_model(arm_, data_, normal_, im);
      r = Eigen::VectorXd(im.grad_h - data_.jacobian.transpose() * lambda);
      return im.h;
    };
    // The Hessian of the Lagrangian, by central differences of its gradient,
    // symmetrised.
    auto hessian = [&](const JointVec& at, const Eigen::Vector2d& lambda, Eigen::MatrixXd& W) {
      constexpr double eps = 1e-6;
      Eigen::VectorXd rp, rm;
      for (int i = 0; i < n; ++i) {
        JointVec t = at;
        t[i] += eps;
        lagrangian_gradient(t, lambda, rp);
        t[i] -= 2 * eps;
        lagrangian_gradient(t, lambda, rm);
        W.col(i) = (rp - rm) / (2 * eps);
      }
      W = 0.5 * (W + W.transpose()).eval();
    };
    JointVec th = theta;
    compute_all(arm_, data_, th, zero_);
    ImpactModel im;
    impact_model(arm_, data_, normal_, im);
    Eigen::Matrix<double, 2, Eigen::Dynamic> J = data_.jacobian;
    Eigen::Vector2d lambda = (J * J.transpose()).ldlt().solve(J * Eigen::VectorXd(im.grad_h));
    Eigen::MatrixXd W(n, n), K(n + 2, n + 2);
    Eigen::VectorXd r, rhs(n + 2);
    for (int it = 0; it < 30; ++it) {
      lagrangian_gradient(th, lambda, r);
      J = data_.jacobian;
      const Vec2 c = point_ - data_.joints.col(n);
      if (r.norm() < 1e-13 && c.norm() < 1e-14) break;
      hessian(th, lambda, W);
      K.setZero();
      K.topLeftCorner(n, n) = W;
      K.topRightCorner(n, 2) = -J.transpose();
      K.bottomLeftCorner(2, n) = J;
      rhs.head(n) = -r;
      rhs.tail(2) = c;
      const Eigen::VectorXd step = K.fullPivLu().solve(rhs);
      if (!step.allFinite()) return;
      th += step.head(n);
      lambda += step.tail(2);
      if (step.head(n).norm() < 1e-15) break;
    }
    JointVec admitted = th;
    if (!admit(admitted) || !clear_of_walls(admitted)) return;
    kinematics(arm_, data_, admitted);
    if (!((data_.joints.col(n) - point_).norm() < 1e-11)) return;
    const double h_new = h(admitted);
    if (!(h_new >= h0 * (1 - 1e-14))) return;
    // A maximum, not a saddle or a minimum: the reduced Hessian.
    lagrangian_gradient(admitted, lambda, r);
    J = data_.jacobian;
    const Eigen::MatrixXd Z = Eigen::FullPivLU<Eigen::MatrixXd>(Eigen::MatrixXd(J)).kernel();
    if (Z.cols() > 0) {
      hessian(admitted, lambda, W);
      const Eigen::MatrixXd reduced = Z.transpose() * W * Z;
      if (Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(reduced).eigenvalues().maxCoeff() > 1e-6) return;
    }
    theta = admitted;
    h0 = h_new;
  }

 private:
  const ArmModel& arm_;
  ArmData data_;
  Vec2 point_, normal_;
  const std::vector<Wall>& walls_;
  int n_;
  JointVec zero_;
  int evaluations_ = 0;
};

// A start for the refinement: parameters and elbow branch.
struct Start {
  std::vector<double> phi;
  int branch = 1;
};

// Every local maximum of a periodic scan (an infeasible point is −∞),
// `dims` parameters (0, 1 or 2) of `points` samples each.
std::vector<Start> scan_maxima(Manifold& m, int dims, int points, int branch) {
  const int total = dims == 0 ? 1 : dims == 1 ? points : points * points;
  std::vector<double> h(static_cast<std::size_t>(total), kNegInf);
  auto params = [&](int i) {
    std::vector<double> phi(static_cast<std::size_t>(dims));
    if (dims >= 1) phi[0] = 2.0 * kPi * (i % points) / points;
    if (dims == 2) phi[1] = 2.0 * kPi * (i / points) / points;
    return phi;
  };
  JointVec theta;
  for (int i = 0; i < total; ++i) h[static_cast<std::size_t>(i)] = m.h_of(params(i), branch, theta);
  std::vector<Start> maxima;
  for (int i = 0; i < total; ++i) {
    const double v = h[static_cast<std::size_t>(i)];
    if (v == kNegInf) continue;
    bool is_max = true;
    if (dims >= 1) {
      const int a = i % points, b = i / points;
      for (int da = -1; da <= 1 && is_max; ++da)
        for (int db = (dims == 2 ? -1 : 0); db <= (dims == 2 ? 1 : 0) && is_max; ++db) {
          if (da == 0 && db == 0) continue;
          const int j = (a + da + points) % points + ((b + db + points) % points) * points * (dims == 2 ? 1 : 0);
          if (h[static_cast<std::size_t>(j)] > v) is_max = false;
        }
    }
    if (is_max) maxima.push_back(Start{params(i), branch});
  }
  return maxima;
}

std::optional<ManifoldMaximum> compute_maximum(const ArmModel& arm, const Vec2& point, const Vec2& normal,
                                               const std::vector<Wall>& walls) {
  Manifold m(arm, point, normal, walls);
  const int n = arm.dof();
  const int dims = n - 2;
  ManifoldMaximum best;
  best.h = kNegInf;
  JointVec theta;
  auto consider = [&](const Start& start) {
    double gradient = 0.0;
    bool on_bound = false;
    const double h = m.refine(start.phi, start.branch, theta, gradient, on_bound);
    if (h > best.h) {
      best.h = h;
      best.theta = theta;
      best.gradient = gradient;
      best.on_bound = on_bound;
    }
  };
  if (dims <= 2) {
    const int points = dims == 1 ? kFloorScan3 : kFloorScan4;
    for (int branch : {1, -1})
      for (const Start& start : scan_maxima(m, dims, points, branch)) consider(start);
    // On a bound in two dimensions the ascent stops where it met the bound,
    // not at the best point along it: not certified then.
    best.certified = dims < 2 || !best.on_bound;
    best.resolution = dims == 0 ? 0.0 : 2.0 * kPi / points;
  } else {
    std::mt19937_64 rng(0x1f100d);  // fixed: the same floor on every run and platform
    auto angle = [](std::mt19937_64& g) { return 2.0 * kPi * static_cast<double>(g() >> 11) * 0x1.0p-53; };
    Start start;
    start.phi.resize(static_cast<std::size_t>(dims));
    for (int branch : {1, -1}) {
      start.branch = branch;
      for (int s = 0, tries = 0; s < kFloorStarts && tries < 100 * kFloorStarts; ++tries) {
        for (double& p : start.phi) p = angle(rng);
        if (m.h_of(start.phi, branch, theta) == kNegInf) continue;
        ++s;
        consider(start);
      }
    }
  }
  if (best.h == kNegInf) return std::nullopt;
  best.evaluations = m.evaluations();
  return best;
}

// The cache: the maximum depends on the links' inertial data, lengths and
// angle limits, the point, the normal and the walls only.
std::vector<double> key_of(const ArmModel& arm, const Vec2& point, const Vec2& normal, const std::vector<Wall>& walls) {
  std::vector<double> k = {static_cast<double>(arm.links.size()), static_cast<double>(walls.size())};
  for (const Link& l : arm.links) k.insert(k.end(), {l.length, l.mass, l.com, l.inertia, l.angle_min, l.angle_max});
  k.insert(k.end(), {point.x(), point.y(), normal.x(), normal.y()});
  for (const Wall& w : walls) k.insert(k.end(), {w.point.x(), w.point.y(), w.normal.x(), w.normal.y()});
  return k;
}
KeyedCache<std::optional<ManifoldMaximum>, 64>& cache() {
  static KeyedCache<std::optional<ManifoldMaximum>, 64> entries;  // made at its first use, whenever that is
  return entries;
}

}  // namespace

std::optional<ManifoldMaximum> max_h_on_manifold(const ArmModel& arm, const Vec2& point, const Vec2& normal,
                                                 const std::vector<Wall>& walls) {
  if (arm.dof() < 2) return std::nullopt;
  std::vector<double> key = key_of(arm, point, normal, walls);
  if (std::optional<std::optional<ManifoldMaximum>> hit = cache().find(key)) return *hit;
  std::optional<ManifoldMaximum> result = compute_maximum(arm, point, normal, walls);
  cache().insert(std::move(key), result);
  return result;
}

std::uint64_t max_h_cache_hits() { return cache().hits(); }

std::optional<ImpulseFloor> impulse_floor(const Scenario& s) { return impulse_floor(s, plan_path(s)); }

std::optional<ImpulseFloor> impulse_floor(const Scenario& s, const PlannedPath& plan) {
  if (plan.contacts.size() != s.walls.size()) return impulse_floor(s);  // not this scenario's plan
  std::optional<ImpulseFloor> first;
  for (std::size_t w = 0; w < s.walls.size(); ++w) {
    const std::optional<PlannedContact>& c = plan.contacts[w];
    if (!c || (first && first->time <= c->time)) continue;
    ImpulseFloor f;
    f.wall = static_cast<int>(w);
    f.time = c->time;
    f.contact = c->target.x;
    f.velocity = c->target.xdot;
    f.normal_speed = -c->target.xdot.dot(s.walls[w].normal);
    first = f;
  }
  if (!first || !(first->normal_speed > 0.0)) return std::nullopt;
  const Wall& wall = s.walls[static_cast<std::size_t>(first->wall)];
  const std::optional<ManifoldMaximum> max = max_h_on_manifold(s.arm, first->contact, wall.normal, s.walls);
  if (!max || !(max->h > 0.0)) return std::nullopt;
  first->maximum = *max;
  first->impulse = (1.0 + wall.restitution) * first->normal_speed / max->h;  // eq. 27 at H_max
  return first;
}

std::optional<double> share_of_reduction(double baseline_impulse, double impulse, double floor_impulse) {
  const double achievable = baseline_impulse - floor_impulse;
  if (!(achievable > 1e-12 * std::max(1.0, std::abs(baseline_impulse)))) return std::nullopt;
  return (baseline_impulse - impulse) / achievable;
}

}  // namespace impactsim::core
