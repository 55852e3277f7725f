#include "impactsim/core/run_health.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "impactsim/core/paper_scenario.hpp"
#include "impactsim/core/simulator.hpp"
#include "test_arms.hpp"

namespace impactsim::core {
namespace {

const Warning* find(const Summary& s, WarningCode code) {
  for (const Warning& w : s.warnings)
    if (w.code == code) return &w;
  return nullptr;
}

Summary run(const Scenario& s) { return simulate(s).summary; }

// Every warning: a scenario that triggers it and one that does not.

TEST(RunHealth, ThePaperBaselineIsHealthy) {
  const Summary s = run(paper_scenario(Preset::baseline));
  EXPECT_TRUE(s.warnings.empty()) << s.warnings.front().message;
}

TEST(RunHealth, TrackingError) {
  // Torques clamped to 20 N·m cannot follow the path (baseline needs 204.5).
  Scenario s = paper_scenario(Preset::baseline);
  s.controller.torque_limit = JointVec::Constant(3, 20.0);
  s.controller.saturate = true;
  const Summary bad = run(s);
  const Warning* w = find(bad, WarningCode::tracking_error);
  ASSERT_NE(w, nullptr);
  EXPECT_GT(w->value, w->threshold);
  EXPECT_EQ(w->field, "health.tracking_error");
  EXPECT_EQ(find(run(paper_scenario(Preset::baseline)), WarningCode::tracking_error), nullptr);
}

TEST(RunHealth, TorqueLimitNamesTheJointsAndThePeriods) {
  Scenario s = paper_scenario(Preset::baseline);
  s.controller.torque_limit = JointVec::Constant(3, 100.0);  // baseline peaks at 204.5 N·m on joint 1
  const Summary bad = run(s);
  const Warning* w = find(bad, WarningCode::torque_limit);
  ASSERT_NE(w, nullptr);
  EXPECT_EQ(w->joint, 0);
  EXPECT_EQ(w->periods, bad.joint_limit_exceedances);
  EXPECT_GT(w->periods, 0);
  EXPECT_NE(w->message.find("joint(s) 1"), std::string::npos) << w->message;
  EXPECT_EQ(find(run(paper_scenario(Preset::baseline)), WarningCode::torque_limit), nullptr);
}

TEST(RunHealth, KappaAboveItsBoundAtTheStart) {
  // Away from the stationary θ0, κmax(t = 0) is finite (≈ 10431 at this pose).
  Scenario s = paper_scenario(Preset::proposed);
  s.theta0 = testing::degrees({178, -89, -1});
  s.simulation.duration = 0.05;
  s.controller.kappa = 5000.0;
  EXPECT_EQ(find(run(s), WarningCode::kappa_over_bound), nullptr);
  s.controller.kappa = 30000.0;
  const Summary bad = run(s);
  ASSERT_TRUE(bad.kappa_max_initial);
  const Warning* w = find(bad, WarningCode::kappa_over_bound);
  ASSERT_NE(w, nullptr);
  EXPECT_NEAR(w->value, 30000.0 / *bad.kappa_max_initial, 1e-12);
  // Bounded κ respects the bound: no warning.
  s.controller.kappa_mode = KappaMode::bounded;
  EXPECT_EQ(find(run(s), WarningCode::kappa_over_bound), nullptr);
}

TEST(RunHealth, ImpactAwayFromThePlannedContact) {
  Scenario s = paper_scenario(Preset::baseline);
  const std::optional<PlannedContact> plan = plan_path(s).contacts[0];
  ASSERT_TRUE(plan);
  EXPECT_NEAR(plan->target.x.x(), 1.0, 1e-9);  // the wall x = 1
  EXPECT_EQ(find(run(s), WarningCode::impact_off_plan), nullptr);
  s.health.impact_offset = 1e-9;  // the actual tip is within 0.1 mm of it, not 1 nm
  const Summary bad = run(s);
  const Warning* w = find(bad, WarningCode::impact_off_plan);
  ASSERT_NE(w, nullptr);
  EXPECT_EQ(w->wall, 0);
  EXPECT_GT(w->value, 1e-9);
}

// One sampling of the planned path gives every figure: the paper's path is
// a straight segment (length |end − start|, farthest point at an end), and
// each wall's contact is found on its own: the same with the other walls
// gone, none for a wall the path never reaches.
TEST(RunHealth, ThePlannedPathIsSampledOnceForEveryWallAndFigure) {
  Scenario s = paper_scenario(Preset::baseline);
  const Vec2 start = tip_position(s.arm, s.theta0);
  const Vec2 end = s.trajectory.final_point(start);
  Wall nearer = s.walls[0], beyond = s.walls[0];
  nearer.point.x() -= 0.1;   // met 0.1 m before the paper's wall
  beyond.point.x() += 10.0;  // never met
  s.walls = {s.walls[0], beyond, nearer};
  const PlannedPath plan = plan_path(s);
  EXPECT_NEAR(plan.length, (end - start).norm(), 1e-9);
  EXPECT_EQ(plan.farthest, std::max(start.norm(), end.norm()));
  EXPECT_EQ(plan.farthest_time, start.norm() > end.norm() ? 0.0 : s.simulation.duration);
  ASSERT_EQ(plan.contacts.size(), 3u);
  ASSERT_TRUE(plan.contacts[0] && plan.contacts[2]);
  EXPECT_FALSE(plan.contacts[1]);
  EXPECT_NEAR(s.walls[0].signed_distance(plan.contacts[0]->target.x), 0.0, 1e-9);
  EXPECT_NEAR(nearer.signed_distance(plan.contacts[2]->target.x), 0.0, 1e-9);
  EXPECT_LT(plan.contacts[2]->time, plan.contacts[0]->time);
  for (std::size_t w : {0u, 2u}) {
    Scenario alone = s;
    alone.walls = {s.walls[w]};
    const std::optional<PlannedContact> c = plan_path(alone).contacts[0];
    ASSERT_TRUE(c);
    EXPECT_EQ(c->time, plan.contacts[w]->time) << "wall " << w;
    EXPECT_EQ(c->target.x, plan.contacts[w]->target.x) << "wall " << w;
  }
  // The run's impact-offset check measures from the same plan: the tip
  // meets the nearer wall, and the warning's offset is from its contact.
  s.health.impact_offset = 1e-9;
  const Summary run_summary = run(s);
  ASSERT_TRUE(run_summary.first_impact);
  EXPECT_EQ(run_summary.first_impact->wall, 2);
  const Warning* w = find(run_summary, WarningCode::impact_off_plan);
  ASSERT_NE(w, nullptr);
  EXPECT_EQ(w->value, (run_summary.first_impact->x - plan.contacts[2]->target.x).norm());
}

bool same_plan(const PlannedPath& a, const PlannedPath& b) {
  if (a.length != b.length || a.farthest != b.farthest || a.farthest_time != b.farthest_time ||
      a.farthest_point != b.farthest_point || a.contacts.size() != b.contacts.size())
    return false;
  for (std::size_t w = 0; w < a.contacts.size(); ++w) {
    if (a.contacts[w].has_value() != b.contacts[w].has_value()) return false;
    if (!a.contacts[w]) continue;
    const PlannedContact &p = *a.contacts[w], &q = *b.contacts[w];
    if (p.time != q.time || p.target.x != q.target.x || p.target.xdot != q.target.xdot ||
        p.target.xddot != q.target.xddot)
      return false;
  }
  return true;
}

// plan_path is cached: a scenario that differs from a cached one in
// anything the plan reads gets its own plan (the uncached one), never the
// cached one's. Each change alone, from a base whose plan is cached: its
// first lookup misses, its second hits.
void expect_own_plans(const Scenario& base,
                      const std::vector<std::pair<std::string, std::function<void(Scenario&)>>>& changes) {
  const PlannedPath cached = plan_path(base);
  EXPECT_TRUE(same_plan(cached, plan_path_uncached(base)));
  for (const auto& [what, edit] : changes) {
    plan_path(base);  // cached (again, were it evicted) for every change
    Scenario s = base;
    edit(s);
    const PlannedPath own = plan_path_uncached(s);
    EXPECT_FALSE(same_plan(own, cached)) << what << ": the change does not move the plan (a useless case)";
    const std::uint64_t hits = plan_path_cache_hits();
    EXPECT_TRUE(same_plan(plan_path(s), own)) << what;
    EXPECT_EQ(plan_path_cache_hits(), hits) << what << ": another scenario's plan from the cache";
    EXPECT_TRUE(same_plan(plan_path(s), own)) << what << " (a hit)";
    EXPECT_EQ(plan_path_cache_hits(), hits + 1) << what << ": its own plan not cached";
  }
}

TEST(RunHealth, ThePlanCacheKeysOnEverythingThePlanReads) {
  const Scenario base = paper_scenario(Preset::baseline);
  expect_own_plans(base, {
      {"trajectory.kind", [](Scenario& s) { s.trajectory.kind = Trajectory::Kind::quintic; }},
      {"trajectory.acceleration.x", [](Scenario& s) { s.trajectory.acceleration.x() *= 1.1; }},
      {"trajectory.acceleration.y", [](Scenario& s) { s.trajectory.acceleration.y() *= 1.1; }},
      {"trajectory.duration", [](Scenario& s) { s.trajectory.duration *= 0.9; }},
      {"simulation.duration", [](Scenario& s) { s.simulation.duration *= 0.9; }},
      {"theta0", [](Scenario& s) { s.theta0[1] += 0.01; }},
      {"walls[0].point.x", [](Scenario& s) { s.walls[0].point.x() -= 0.05; }},
      {"walls[0].normal.y", [](Scenario& s) { s.walls[0].normal.y() = 0.1; }},
      {"a second wall", [](Scenario& s) { s.walls.push_back(s.walls[0]); }},
      {"no wall", [](Scenario& s) { s.walls.clear(); }},
  });
  Scenario quintic = base;
  quintic.trajectory.kind = Trajectory::Kind::quintic;
  quintic.trajectory.end_point = tip_position(base.arm, base.theta0) + Vec2(1.0, -0.5);
  expect_own_plans(quintic, {
      {"trajectory.end_point.x", [](Scenario& s) { s.trajectory.end_point.x() += 0.2; }},
      {"trajectory.end_point.y", [](Scenario& s) { s.trajectory.end_point.y() += 0.2; }},
  });
  Scenario tilted = base;  // a wall the point's y moves
  tilted.walls[0].normal = Vec2(-1.0, 0.2).normalized();
  expect_own_plans(tilted, {
      {"walls[0].point.y", [](Scenario& s) { s.walls[0].point.y() += 0.05; }},
      {"walls[0].normal.x", [](Scenario& s) { s.walls[0].normal.x() = -0.9; }},  // x = 1 alone: the same wall
  });
  // The start along one axis at a time: the arm stretched along x, its tip
  // at y = 0 exactly; a longer link moves it along x alone, a 1e-9 rad
  // turn of the last joint along y alone (cos 1e-9 rounds to 1).
  Scenario straight = base;
  straight.theta0.setZero();
  ASSERT_EQ(tip_position(straight.arm, straight.theta0).y(), 0.0);
  expect_own_plans(straight, {
      {"the start's x", [](Scenario& s) {
         s.arm.links[2].length *= 1.01;
         ASSERT_EQ(tip_position(s.arm, s.theta0).y(), 0.0);
       }},
      {"the start's y", [](Scenario& s) {
         const double x = tip_position(s.arm, s.theta0).x();
         s.theta0[2] = 1e-9;
         ASSERT_EQ(tip_position(s.arm, s.theta0).x(), x);
       }},
  });
  // What the plan does not read shares it (a hit): the walls' restitution,
  // the gains, the arm's masses.
  plan_path(base);
  Scenario other = base;
  other.walls[0].restitution = 0.5;
  other.controller.kp *= 2.0;
  other.arm.links[1].mass *= 2.0;
  const std::uint64_t hits = plan_path_cache_hits();
  EXPECT_TRUE(same_plan(plan_path(other), plan_path_uncached(base)));
  EXPECT_EQ(plan_path_cache_hits(), hits + 1);
}

TEST(RunHealth, NullSpaceSpeed) {
  Scenario s = paper_scenario(Preset::proposed);
  EXPECT_EQ(find(run(s), WarningCode::null_speed), nullptr);  // 4.24 rad/s
  s.health.null_speed = 1.0;
  ASSERT_NE(find(run(s), WarningCode::null_speed), nullptr);
}

TEST(RunHealth, ALinkBehindAWallIsNamedWithTheWallAndTheTime) {
  Scenario s = paper_scenario(Preset::baseline);
  // A second wall that the elbow (joint 2, start at (-1, 1)) passes behind:
  // the line y = 0.5 seen from above; the tip stays above it.
  s.walls.push_back(Wall{Vec2(0.0, 0.9), Vec2(0.0, 1.0), 0.9});
  const Summary bad = run(s);
  const Warning* w = find(bad, WarningCode::link_crosses_wall);
  ASSERT_NE(w, nullptr) << (bad.warnings.empty() ? "no warnings" : bad.warnings.front().message);
  EXPECT_EQ(w->wall, 1);
  EXPECT_GE(w->link, 0);
  EXPECT_GT(w->periods, 0);
  ASSERT_TRUE(w->time);
  EXPECT_EQ(find(run(paper_scenario(Preset::baseline)), WarningCode::link_crosses_wall), nullptr);
}

TEST(RunHealth, JointLimits) {
  Scenario s = paper_scenario(Preset::baseline);
  EXPECT_EQ(find(run(s), WarningCode::joint_limit), nullptr);
  s.arm.links[1].angle_min = -91.0 * 3.14159265358979323846 / 180.0;
  s.arm.links[1].angle_max = -89.0 * 3.14159265358979323846 / 180.0;  // the start, ±1°
  const Summary bad = run(s);
  const Warning* w = find(bad, WarningCode::joint_limit);
  ASSERT_NE(w, nullptr);
  EXPECT_EQ(w->joint, 1);
  EXPECT_EQ(w->field, "arm.links[1].angle_limit_deg");
  EXPECT_GT(w->periods, 0);
}

TEST(RunHealth, ImpactBoundsAreCountedPerImpactAndWarnedNamingTheJoint) {
  Scenario s = paper_scenario(Preset::baseline);
  s.simulation.on_impact = OnImpact::rebound;
  s.simulation.duration = 3.0;
  const Result free = simulate(s);
  ASSERT_GE(free.impacts.size(), 2u);
  EXPECT_EQ(find(free.summary, WarningCode::impact_speed_limit), nullptr);
  EXPECT_EQ(find(free.summary, WarningCode::impulse_limit), nullptr);
  // Bounds between the largest and the second largest value over the
  // impacts: exactly one impact is over each.
  auto largest_two = [&](auto value) {
    std::vector<std::pair<double, std::size_t>> v;
    for (std::size_t i = 0; i < free.impacts.size(); ++i) v.emplace_back(std::abs(value(free.impacts[i])), i);
    std::sort(v.rbegin(), v.rend());
    return std::pair{v[0], v[1].first};
  };
  const auto [speed_top, speed_next] = largest_two([](const ImpactEvent& e) { return e.theta_dot_after[2]; });
  const auto [impulse_top, impulse_next] = largest_two([](const ImpactEvent& e) { return e.joint_impulse[0]; });
  ASSERT_GT(speed_top.first, speed_next);
  ASSERT_GT(impulse_top.first, impulse_next);
  s.arm.links[2].impact_speed_limit = 0.5 * (speed_top.first + speed_next);
  s.arm.links[0].impulse_limit = 0.5 * (impulse_top.first + impulse_next);
  const Summary bounded = simulate(s).summary;
  EXPECT_EQ(bounded.impact_limit_exceedances, speed_top.second == impulse_top.second ? 1 : 2);
  const Warning* speed = find(bounded, WarningCode::impact_speed_limit);
  ASSERT_NE(speed, nullptr);
  EXPECT_EQ(speed->joint, 2);
  EXPECT_EQ(speed->field, "arm.links[2].impact_speed_limit");
  EXPECT_DOUBLE_EQ(speed->value, speed_top.first / s.arm.links[2].impact_speed_limit);
  ASSERT_TRUE(speed->time);
  EXPECT_DOUBLE_EQ(*speed->time, free.impacts[speed_top.second].time);
  const Warning* impulse = find(bounded, WarningCode::impulse_limit);
  ASSERT_NE(impulse, nullptr);
  EXPECT_EQ(impulse->joint, 0);
  EXPECT_EQ(impulse->field, "arm.links[0].impulse_limit");
  EXPECT_NE(impulse->message.find("1 impact"), std::string::npos) << impulse->message;
}

TEST(RunHealth, APathBeyondTheReachIsPredicted) {
  Scenario s = paper_scenario(Preset::baseline);
  EXPECT_TRUE(predicted_warnings(s).empty());
  s.trajectory.kind = Trajectory::Kind::quintic;
  s.trajectory.end_point = Vec2(3.5, 0.0);  // reach 3 m
  s.walls.clear();
  const std::vector<Warning> w = predicted_warnings(s);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_EQ(w[0].code, WarningCode::path_outside_workspace);
  EXPECT_NEAR(w[0].threshold, 3.0, 1e-12);
  EXPECT_NEAR(w[0].value, 3.5, 1e-9);
  // And every run of it reports it, however it ends.
  EXPECT_NE(find(run(s), WarningCode::path_outside_workspace), nullptr);
}

TEST(RunHealth, TheDefaultTorqueLimitCountsWhenTheScenarioGivesNone) {
  Scenario s = paper_scenario(Preset::proposed);
  s.controller.torque_limit = JointVec();  // empty: kDefaultTorqueLimit per joint
  const Summary r = run(s);
  ASSERT_GT(r.joint_limit_exceedances, 0);  // the proposed run's spikes
  EXPECT_NE(find(r, WarningCode::torque_limit), nullptr);
}

TEST(RunHealth, TorqueWindowsBeforeAndAfterTheFirstImpact) {
  Scenario s = paper_scenario(Preset::baseline);
  s.simulation.on_impact = OnImpact::rebound;
  s.controller.torque_limit = JointVec::Constant(3, 150.0);
  const Summary r = run(s);
  ASSERT_GT(r.impact_count, 0);
  EXPECT_GT(r.peak_abs_tau_after_impact.maxCoeff(), 0.0);
  const Warning* w = find(r, WarningCode::torque_limit);
  ASSERT_NE(w, nullptr);
  EXPECT_EQ(w->periods, r.joint_limit_exceedances) << "the warning counts the same window as the summary";
}

}  // namespace
}  // namespace impactsim::core
