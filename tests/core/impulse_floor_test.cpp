#include "impactsim/core/impulse_floor.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include <cmath>
#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "impactsim/core/impact.hpp"
#include "impactsim/core/paper_scenario.hpp"
#include "impactsim/core/run_health.hpp"
#include "impactsim/core/simulator.hpp"
#include "test_arms.hpp"

namespace impactsim::core {
namespace {

constexpr double kPi = 3.14159265358979323846;

double h_at(const ArmModel& arm, const JointVec& theta, const Vec2& normal) {
  ArmData data(arm);
  compute_all(arm, data, theta, JointVec::Zero(arm.dof()));
  return impact_measure(data, normal);
}

// A pose on the manifold through `point` from absolute angles of links
// 3..n, by the law of cosines for links 1 and 2 (written independently of
// the code under test); false if unreachable.
bool manifold_pose(const ArmModel& arm, const Vec2& point, const std::vector<double>& phi, int branch,
                   JointVec& theta) {
  const int n = arm.dof();
  Vec2 w = point;
  for (int k = 2; k < n; ++k) w -= arm.links[k].length * Vec2(std::cos(phi[k - 2]), std::sin(phi[k - 2]));
  const double a = arm.links[0].length, b = arm.links[1].length, r = w.norm();
  const double cos_elbow = (a * a + b * b - r * r) / (2 * a * b);  // interior angle at the elbow
  if (std::abs(cos_elbow) > 1.0) return false;
  theta = JointVec(n);
  theta[1] = branch * (kPi - std::acos(cos_elbow));
  const double cos_shoulder = (a * a + r * r - b * b) / (2 * a * r);
  theta[0] = std::atan2(w.y(), w.x()) - branch * std::acos(std::clamp(cos_shoulder, -1.0, 1.0));
  double prev = theta[0] + theta[1];
  for (int k = 2; k < n; ++k) {
    theta[k] = phi[k - 2] - prev;
    prev = phi[k - 2];
  }
  return true;
}

// No joint but the base behind a wall.
bool clear_of(const ArmModel& arm, const JointVec& theta, const std::vector<Wall>& walls) {
  ArmData data(arm);
  kinematics(arm, data, theta);
  for (int p = 1; p < arm.dof(); ++p)
    for (const Wall& w : walls)
      if (w.signed_distance(data.joints.col(p)) < -1e-12) return false;
  return true;
}

// The floor's pose puts the tip at the point, and H there is the maximum.
void expect_on_manifold(const ArmModel& arm, const Vec2& point, const Vec2& normal, const ManifoldMaximum& m) {
  EXPECT_LT((tip_position(arm, m.theta) - point).norm(), 1e-10);
  EXPECT_NEAR(h_at(arm, m.theta, normal), m.h, 1e-12 * m.h);
  if (!m.on_bound) {
    EXPECT_LT(m.gradient, 1e-8);
  }
}

// Moving along the manifold in any direction from the pose lowers H: a
// local maximum (second order, by sampling small self-motions).
void expect_local_maximum(const ArmModel& arm, const Vec2& point, const Vec2& normal, const ManifoldMaximum& m) {
  ASSERT_FALSE(m.on_bound) << "a maximum on a bound is checked against its admissible neighbours instead";
  const int n = arm.dof();
  ArmData data(arm);
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int trial = 0; trial < 40; ++trial) {
    JointVec theta = m.theta;
    kinematics(arm, data, theta);
    const TaskJointMat J = data.jacobian;
    JointVec d(n);
    for (int i = 0; i < n; ++i) d[i] = g(rng);
    d -= J.transpose() * (J * J.transpose()).inverse() * (J * d);  // a self-motion direction
    theta += 1e-3 * d.normalized();
    for (int it = 0; it < 50; ++it) {  // back onto the manifold
      kinematics(arm, data, theta);
      const Vec2 e = point - data.joints.col(n);
      theta += data.jacobian.transpose() * (data.jacobian * data.jacobian.transpose()).inverse() * e;
    }
    ASSERT_LT((tip_position(arm, theta) - point).norm(), 1e-10);
    EXPECT_LE(h_at(arm, theta, normal), m.h * (1 + 1e-12));
  }
}

TEST(ImpulseFloor, PaperScenarioFloorIsTheMaximumOfHAtThePlannedContact) {
  const Scenario s = paper_scenario(Preset::proposed);
  const std::optional<ImpulseFloor> f = impulse_floor(s);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->wall, 0);
  const std::optional<PlannedContact> plan = plan_path(s).contacts[0];
  ASSERT_TRUE(plan);
  EXPECT_DOUBLE_EQ(f->time, plan->time);
  EXPECT_LT((f->contact - plan->target.x).norm(), 1e-15);
  EXPECT_DOUBLE_EQ(f->normal_speed, -plan->target.xdot.dot(s.walls[0].normal));
  EXPECT_TRUE(f->maximum.certified);
  EXPECT_NEAR(f->maximum.resolution, 2 * kPi / kFloorScan3, 1e-15);
  expect_on_manifold(s.arm, f->contact, s.walls[0].normal, f->maximum);
  // The paper's floor has the elbow (joint 3) on the wall: the unbounded
  // maximum is through it.
  EXPECT_TRUE(f->maximum.on_bound);
  {
    ArmData data(s.arm);
    kinematics(s.arm, data, f->maximum.theta);
    EXPECT_NEAR(s.walls[0].signed_distance(data.joints.col(2)), 0.0, 1e-9);
  }
  EXPECT_NEAR(f->impulse, (1 + s.walls[0].restitution) * f->normal_speed / f->maximum.h, 1e-12 * f->impulse);

  // No pose of a scan 50 times finer than the floor's beats it; the poses
  // with an elbow through the wall are not the arm's to take.
  EXPECT_TRUE(clear_of(s.arm, f->maximum.theta, s.walls));
  int sampled = 0, through = 0;
  double best_through = 0.0;
  for (int branch : {1, -1})
    for (int i = 0; i < 36000; ++i) {
      JointVec theta;
      if (!manifold_pose(s.arm, f->contact, {2 * kPi * i / 36000}, branch, theta)) continue;
      if (!clear_of(s.arm, theta, s.walls)) {
        ++through;
        best_through = std::max(best_through, h_at(s.arm, theta, s.walls[0].normal));
        continue;
      }
      ++sampled;
      EXPECT_LE(h_at(s.arm, theta, s.walls[0].normal), f->maximum.h * (1 + 1e-12));
    }
  EXPECT_GT(sampled, 20000);
  EXPECT_GT(through, 0);
  // Without the wall's bound the maximum is higher, at a pose through it.
  const std::optional<ManifoldMaximum> free_max = max_h_on_manifold(s.arm, f->contact, s.walls[0].normal);
  ASSERT_TRUE(free_max);
  EXPECT_GT(free_max->h, f->maximum.h);
  EXPECT_FALSE(clear_of(s.arm, free_max->theta, s.walls));
  EXPECT_NEAR(free_max->h, best_through, 1e-6 * free_max->h);

  // The baseline and the proposed runs meet the wall above the floor.
  const Result baseline = simulate(paper_scenario(Preset::baseline));
  ASSERT_TRUE(baseline.summary.first_impact);
  EXPECT_GT(baseline.summary.first_impact->impulse, f->impulse);
  ASSERT_TRUE(baseline.summary.impulse_floor);
  EXPECT_DOUBLE_EQ(baseline.summary.impulse_floor->impulse, f->impulse);
}

TEST(ImpulseFloor, TwoLinksHaveTwoPosesAndTheFloorIsTheBetter) {
  ArmModel arm;
  arm.links = {Link::rod(1.0, 5.0), Link::rod(0.7, 2.0)};
  const Vec2 point(1.2, 0.5), normal(-1.0, 0.0);
  const std::optional<ManifoldMaximum> m = max_h_on_manifold(arm, point, normal);
  ASSERT_TRUE(m);
  EXPECT_TRUE(m->certified);
  expect_on_manifold(arm, point, normal, *m);
  double best = 0.0;
  for (int branch : {1, -1}) {
    JointVec theta;
    ASSERT_TRUE(manifold_pose(arm, point, {}, branch, theta));
    best = std::max(best, h_at(arm, theta, normal));
  }
  EXPECT_NEAR(m->h, best, 1e-12 * best);
}

TEST(ImpulseFloor, FourLinksNoSampledPoseBeatsTheCertifiedMaximum) {
  std::mt19937 rng(41);
  for (int arm_index = 0; arm_index < 3; ++arm_index) {
    const ArmModel arm = testing::random_arm(4, rng, true);
    double reach = 0.0;
    for (const Link& l : arm.links) reach += l.length;
    const Vec2 point(0.55 * reach, 0.2 * reach);
    const Vec2 normal = Vec2(-1.0, 0.3).normalized();
    const std::optional<ManifoldMaximum> m = max_h_on_manifold(arm, point, normal);
    ASSERT_TRUE(m);
    EXPECT_TRUE(m->certified);
    expect_on_manifold(arm, point, normal, *m);
    expect_local_maximum(arm, point, normal, *m);
    std::uniform_real_distribution<double> angle(0.0, 2 * kPi);
    int sampled = 0;
    for (int i = 0; i < 40000; ++i) {
      JointVec theta;
      if (!manifold_pose(arm, point, {angle(rng), angle(rng)}, i % 2 ? 1 : -1, theta)) continue;
      ++sampled;
      EXPECT_LE(h_at(arm, theta, normal), m->h * (1 + 1e-12));
    }
    EXPECT_GT(sampled, 1000);
  }
}

TEST(ImpulseFloor, SevenLinksMultistartFindsALocalMaximumNotCertified) {
  std::mt19937 rng(7);
  const ArmModel arm = testing::random_arm(7, rng, false);
  double reach = 0.0;
  for (const Link& l : arm.links) reach += l.length;
  const Vec2 point(0.5 * reach, -0.1 * reach), normal(-1.0, 0.0);
  const std::optional<ManifoldMaximum> m = max_h_on_manifold(arm, point, normal);
  ASSERT_TRUE(m);
  EXPECT_FALSE(m->certified);
  EXPECT_EQ(m->resolution, 0.0);
  expect_on_manifold(arm, point, normal, *m);
  expect_local_maximum(arm, point, normal, *m);
}

TEST(ImpulseFloor, JointLimitsRestrictTheManifold) {
  const Scenario s = paper_scenario(Preset::proposed);
  const std::optional<ImpulseFloor> free_floor = impulse_floor(s);
  ASSERT_TRUE(free_floor);
  // A range for joint 3 that excludes the free floor's angle.
  Scenario limited = s;
  const double a = free_floor->maximum.theta[2];  // the floor with the wall's bound
  Link& l = limited.arm.links[2];
  l.angle_min = a + 0.3;
  l.angle_max = a + 1.5;
  const std::optional<ImpulseFloor> f = impulse_floor(limited);
  ASSERT_TRUE(f);
  const double theta3 = f->maximum.theta[2];
  EXPECT_GE(theta3, l.angle_min);
  EXPECT_LE(theta3, l.angle_max);
  EXPECT_LT((tip_position(limited.arm, f->maximum.theta) - f->contact).norm(), 1e-10);
  EXPECT_LT(f->maximum.h, free_floor->maximum.h);
  EXPECT_GT(f->impulse, free_floor->impulse);
  // No admissible pose of a fine scan beats it.
  for (int branch : {1, -1})
    for (int i = 0; i < 7200; ++i) {
      JointVec theta;
      if (!manifold_pose(limited.arm, f->contact, {2 * kPi * i / 7200}, branch, theta)) continue;
      double t3 = std::remainder(theta[2], 2 * kPi);
      t3 += 2 * kPi * std::ceil((l.angle_min - t3) / (2 * kPi));
      if (t3 > l.angle_max || !clear_of(limited.arm, theta, limited.walls)) continue;
      EXPECT_LE(h_at(limited.arm, theta, limited.walls[0].normal), f->maximum.h * (1 + 1e-9));
    }
}

TEST(ImpulseFloor, NoFloorWithoutAReachableApproachedWall) {
  Scenario s = paper_scenario(Preset::proposed);
  Scenario no_walls = s;
  no_walls.walls.clear();
  EXPECT_FALSE(impulse_floor(no_walls));
  Scenario far = s;
  far.walls[0].point = Vec2(50.0, 0.0);  // the planned path never gets there
  EXPECT_FALSE(impulse_floor(far));
  EXPECT_FALSE(max_h_on_manifold(s.arm, Vec2(10.0, 0.0), Vec2(-1.0, 0.0)));  // beyond the reach
  const Result r = simulate(no_walls);
  EXPECT_FALSE(r.summary.impulse_floor);
}

TEST(ImpulseFloor, TheFirstWallThePlannedPathMeetsDecides) {
  Scenario s = paper_scenario(Preset::proposed);
  const std::optional<ImpulseFloor> one = impulse_floor(s);
  ASSERT_TRUE(one);
  Wall later = s.walls[0];
  later.point = later.point + 0.05 * Vec2(-later.normal);  // behind the first: met later
  Scenario two = s;
  two.walls.insert(two.walls.begin(), later);
  const std::optional<ImpulseFloor> f = impulse_floor(two);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->wall, 1);
  EXPECT_DOUBLE_EQ(f->impulse, one->impulse);
}

TEST(ImpulseFloor, ShareOfReduction) {
  EXPECT_DOUBLE_EQ(*share_of_reduction(100.0, 100.0, 20.0), 0.0);
  EXPECT_DOUBLE_EQ(*share_of_reduction(100.0, 20.0, 20.0), 1.0);
  EXPECT_DOUBLE_EQ(*share_of_reduction(100.0, 60.0, 20.0), 0.5);
  EXPECT_DOUBLE_EQ(*share_of_reduction(100.0, 120.0, 20.0), -0.25);  // worse than baseline
  EXPECT_FALSE(share_of_reduction(20.0, 20.0, 20.0));                 // nothing to reduce
}

TEST(ImpulseFloor, CachedAnswerEqualsAFreshOne) {
  std::mt19937 rng(3);
  const ArmModel arm = testing::random_arm(3, rng, false);
  const Vec2 point(1.0, 0.4), normal(-1.0, 0.0);
  const std::optional<ManifoldMaximum> a = max_h_on_manifold(arm, point, normal);
  const std::optional<ManifoldMaximum> b = max_h_on_manifold(arm, point, normal);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->h, b->h);
  EXPECT_EQ(a->theta, b->theta);
  ArmModel heavier = arm;
  heavier.links[2].mass *= 2;
  const std::optional<ManifoldMaximum> c = max_h_on_manifold(heavier, point, normal);
  ASSERT_TRUE(c);
  EXPECT_NE(c->h, a->h);  // the key covers the mass
}

// The cache keys on every input the maximum depends on: each changed alone
// misses, then hits; what it does not read (gravity, the bounds of an
// impact, a wall's restitution) shares the answer.
TEST(ImpulseFloor, TheCacheKeysOnEverythingTheMaximumReads) {
  std::mt19937 rng(5);
  const ArmModel arm = testing::random_arm(3, rng, false);
  const Vec2 point(1.0, 0.4), normal(-1.0, 0.0);
  const std::vector<Wall> walls = {Wall{Vec2(1.0, 0.4), normal, 0.9}};
  struct Input {
    ArmModel arm;
    Vec2 point, normal;
    std::vector<Wall> walls;
  };
  const Input base{arm, point, normal, walls};
  auto lookup = [](const Input& in) { return max_h_on_manifold(in.arm, in.point, in.normal, in.walls); };
  lookup(base);
  std::vector<std::pair<std::string, std::function<void(Input&)>>> changes = {
      {"point.x", [](Input& in) { in.point.x() += 0.01; }},
      {"point.y", [](Input& in) { in.point.y() += 0.01; }},
      {"normal.x", [](Input& in) { in.normal.x() = -0.99; }},
      {"normal.y", [](Input& in) { in.normal.y() = 0.1; }},
      {"a wall more", [](Input& in) { in.walls.push_back(in.walls[0]); }},
      {"no wall", [](Input& in) { in.walls.clear(); }},
      {"walls[0].point.x", [](Input& in) { in.walls[0].point.x() += 0.01; }},
      {"walls[0].point.y", [](Input& in) { in.walls[0].point.y() += 0.01; }},
      {"walls[0].normal.x", [](Input& in) { in.walls[0].normal.x() = -0.99; }},
      {"walls[0].normal.y", [](Input& in) { in.walls[0].normal.y() = 0.1; }},
      {"a link more", [](Input& in) { in.arm.links.push_back(in.arm.links.back()); }},
  };
  for (std::size_t i = 0; i < arm.links.size(); ++i) {
    const std::string l = "links[" + std::to_string(i) + "].";
    changes.push_back({l + "length", [i](Input& in) { in.arm.links[i].length *= 1.01; }});
    changes.push_back({l + "mass", [i](Input& in) { in.arm.links[i].mass *= 1.01; }});
    changes.push_back({l + "com", [i](Input& in) { in.arm.links[i].com *= 1.01; }});
    changes.push_back({l + "inertia", [i](Input& in) { in.arm.links[i].inertia *= 1.01; }});
    changes.push_back({l + "angle_min", [i](Input& in) { in.arm.links[i].angle_min = -3.0; }});
    changes.push_back({l + "angle_max", [i](Input& in) { in.arm.links[i].angle_max = 3.0; }});
  }
  for (const auto& [what, edit] : changes) {
    Input in = base;
    edit(in);
    const std::uint64_t hits = max_h_cache_hits();
    lookup(in);
    EXPECT_EQ(max_h_cache_hits(), hits) << what << ": another input's answer from the cache";
    lookup(in);
    EXPECT_EQ(max_h_cache_hits(), hits + 1) << what << ": its own answer not cached";
    lookup(base);  // cached again, were it evicted
  }
  Input other = base;
  other.arm.gravity = Vec2(0.0, -9.81);
  other.arm.links[0].impulse_limit = 1.0;
  other.arm.links[0].impact_speed_limit = 1.0;
  other.walls[0].restitution = 0.5;
  const std::uint64_t hits = max_h_cache_hits();
  const std::optional<ManifoldMaximum> shared = lookup(other), own = lookup(base);
  EXPECT_EQ(max_h_cache_hits(), hits + 2);
  ASSERT_EQ(shared.has_value(), own.has_value());
  if (shared) {
    EXPECT_EQ(shared->h, own->h);
  }
}

}  // namespace
}  // namespace impactsim::core
