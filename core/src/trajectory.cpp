#include "impactsim/core/trajectory.hpp"

namespace impactsim::core {

Vec2 Trajectory::final_point(const Vec2& start) const {
  if (kind == Kind::quintic) return end_point;
  // Two phases of ±a over T/2 each: displacement a·T²/4.
  return start + acceleration * (duration * duration / 4.0);
}

TaskTarget Trajectory::at(double t, const Vec2& start) const {
  TaskTarget target;
  const double T = duration;
  if (t >= T || T <= 0.0) {
    target.x = final_point(start);
    return target;
  }
  if (t < 0.0) t = 0.0;
  if (kind == Kind::bang_bang) {
    if (t < 0.5 * T) {
      target.xddot = acceleration;
      target.xdot = acceleration * t;
      target.x = start + 0.5 * acceleration * t * t;
    } else {
      const double remaining = T - t;
      target.xddot = -acceleration;
      target.xdot = acceleration * remaining;
      target.x = final_point(start) - 0.5 * acceleration * remaining * remaining;
    }
    return target;
  }
  const double s = t / T;
  const double s2 = s * s;
  const double s3 = s2 * s;
  const double pos = s3 * (10.0 - 15.0 * s + 6.0 * s2);
  const double vel = 30.0 * s2 * (1.0 - 2.0 * s + s2) / T;
  const double acc = 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2) / (T * T);
  const Vec2 delta = end_point - start;
  target.x = start + pos * delta;
  target.xdot = vel * delta;
  target.xddot = acc * delta;
  return target;
}

Vec2 Trajectory::position_at(double t, const Vec2& start) const {
  // at()'s expressions for x, term by term.
  const double T = duration;
  if (t >= T || T <= 0.0) return final_point(start);
  if (t < 0.0) t = 0.0;
  if (kind == Kind::bang_bang) {
    if (t < 0.5 * T) return start + 0.5 * acceleration * t * t;
    const double remaining = T - t;
    return final_point(start) - 0.5 * acceleration * remaining * remaining;
  }
  const double s = t / T;
  const double s2 = s * s;
  const double s3 = s2 * s;
  const double pos = s3 * (10.0 - 15.0 * s + 6.0 * s2);
  return start + pos * (end_point - start);
}

}  // namespace impactsim::core
