#include "impactsim/core/trajectory.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace impactsim::core {
namespace {

void expect_consistent_derivatives(const Trajectory& tr, const Vec2& start) {
  const double h = 1e-6;
  for (double t = 0.013; t < tr.duration; t += 0.0917) {
    if (std::abs(t - 0.5 * tr.duration) < 2 * h) continue;
    const TaskTarget a = tr.at(t, start);
    const TaskTarget p = tr.at(t + h, start), m = tr.at(t - h, start);
    EXPECT_LT(((p.x - m.x) / (2 * h) - a.xdot).norm(), 1e-7) << "t = " << t;
    EXPECT_LT(((p.xdot - m.xdot) / (2 * h) - a.xddot).norm(), 1e-6) << "t = " << t;
  }
}

TEST(Trajectory, PaperBangBangRunsFromStartToEndThroughTheWall) {
  Trajectory tr;  // defaults: a = [3, −2], T = 2
  const Vec2 start(-1, 2);
  EXPECT_LT((tr.final_point(start) - Vec2(2, 0)).norm(), 1e-15);
  const TaskTarget s = tr.at(0.0, start);
  EXPECT_EQ(s.x, start);
  EXPECT_EQ(s.xdot, Vec2::Zero());
  EXPECT_EQ(s.xddot, Vec2(3, -2));
  // Continuous at the switch, with peak speed a·T/2.
  const TaskTarget before = tr.at(1.0 - 1e-12, start), after = tr.at(1.0, start);
  EXPECT_LT((before.x - after.x).norm(), 1e-11);
  EXPECT_LT((after.xdot - Vec2(3, -2)).norm(), 1e-12);
  EXPECT_EQ(after.xddot, Vec2(-3, 2));
  // Held after T.
  const TaskTarget end = tr.at(5.0, start);
  EXPECT_EQ(end.x, tr.final_point(start));
  EXPECT_EQ(end.xdot, Vec2::Zero());
  EXPECT_EQ(end.xddot, Vec2::Zero());
  // x_d reaches the wall x = 1 in the deceleration phase.
  EXPECT_LT(tr.at(1.0, start).x.x(), 1.0);
  EXPECT_GT(tr.at(1.5, start).x.x(), 1.0);
  expect_consistent_derivatives(tr, start);
}

TEST(Trajectory, QuinticIsRestToRest) {
  Trajectory tr;
  tr.kind = Trajectory::Kind::quintic;
  tr.end_point = Vec2(1.5, 0.5);
  tr.duration = 1.7;
  const Vec2 start(0.2, 2.1);
  EXPECT_EQ(tr.at(0.0, start).x, start);
  EXPECT_LT(tr.at(0.0, start).xdot.norm(), 1e-15);
  const TaskTarget near_end = tr.at(1.7 - 1e-9, start);
  EXPECT_LT((near_end.x - tr.end_point).norm(), 1e-12);
  EXPECT_LT(near_end.xdot.norm(), 1e-7);
  // Straight line: every point lies on the segment.
  for (double t = 0; t < 1.7; t += 0.1) {
    const Vec2 d = tr.at(t, start).x - start;
    EXPECT_NEAR(cross2(d, tr.end_point - start), 0.0, 1e-12);
  }
  expect_consistent_derivatives(tr, start);
}

TEST(Trajectory, ZeroDurationHoldsTheEndPoint) {
  Trajectory tr;
  tr.duration = 0.0;
  const Vec2 start(1, 1);
  EXPECT_EQ(tr.at(0.0, start).x, start);
  EXPECT_EQ(tr.at(0.0, start).xddot, Vec2::Zero());
}

// position_at (the path's samples in plan_path) is at()'s x, to the bit:
// both kinds, before the start, across the switch, after the end, and a
// path of no duration.
TEST(Trajectory, PositionAtIsAtsPositionToTheBit) {
  Trajectory bang;
  Trajectory quintic;
  quintic.kind = Trajectory::Kind::quintic;
  quintic.end_point = Vec2(1.5, 0.5);
  quintic.duration = 1.7;
  Trajectory still;
  still.duration = 0.0;
  const Vec2 start(-1.0, 2.0);
  for (const Trajectory* tr : {&bang, &quintic, &still}) {
    for (int i = -50; i <= 2600; ++i) {
      const double t = i * 1e-3 * 1.0000001;
      EXPECT_EQ(tr->position_at(t, start), tr->at(t, start).x) << "t = " << t;
    }
    // The branches' edges: the start, the switch, the end.
    const double T = tr->duration;
    for (double t : {-0.0, 0.0, 0.5 * T, std::nextafter(0.5 * T, 0.0), T, std::nextafter(T, 0.0)})
      EXPECT_EQ(tr->position_at(t, start), tr->at(t, start).x) << "t = " << t;
  }
}

}  // namespace
}  // namespace impactsim::core
