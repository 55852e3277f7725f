// Desired end-effector trajectories x_d(t) (Section 5 of Chung et al.).
#pragma once

#include "impactsim/core/types.hpp"

namespace impactsim::core {

struct TaskTarget {
  Vec2 x = Vec2::Zero();      // x_d
  Vec2 xdot = Vec2::Zero();   // ẋ_d
  Vec2 xddot = Vec2::Zero();  // ẍ_d
};

struct Trajectory {
  enum class Kind {
    // Straight line, constant acceleration `acceleration` for t < T/2 and its
    // negative for T/2 ≤ t < T (the paper's path).
    bang_bang,
    // Rest-to-rest straight line to `end_point` with quintic time scaling
    // s(τ) = 10τ³ − 15τ⁴ + 6τ⁵.
    quintic,
  };
  Kind kind = Kind::bang_bang;
  Vec2 acceleration = Vec2(3.0, -2.0);  // bang_bang
  Vec2 end_point = Vec2::Zero();        // quintic
  double duration = 2.0;                // T, s

  // Target at time t for a path that starts at rest at `start` (= FK(θ0)).
  // After T the end point is held.
  TaskTarget at(double t, const Vec2& start) const;
  // at(t, start).x alone (the same bits), for what samples the path.
  Vec2 position_at(double t, const Vec2& start) const;
  // Where the path ends.
  Vec2 final_point(const Vec2& start) const;
};

}  // namespace impactsim::core
