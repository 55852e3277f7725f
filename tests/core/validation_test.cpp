#include "impactsim/core/validation.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "impactsim/core/paper_scenario.hpp"
#include "test_arms.hpp"

namespace impactsim::core {
namespace {

using testing::degrees;

bool has_issue(const std::vector<ValidationIssue>& issues, const std::string& path,
               const std::string& fragment) {
  for (const auto& i : issues)
    if (i.path == path && i.message.find(fragment) != std::string::npos) return true;
  return false;
}

std::string dump(const std::vector<ValidationIssue>& issues) {
  std::string s;
  for (const auto& i : issues) s += i.path + ": " + i.message + "\n";
  return s;
}

TEST(Validate, PaperScenariosAreValid) {
  for (Preset p : {Preset::min_norm, Preset::baseline, Preset::proposed})
    EXPECT_TRUE(validate(paper_scenario(p)).empty()) << dump(validate(paper_scenario(p)));
}


TEST(Validate, EveryRuleNamesItsFieldAndAllAreReported) {
  Scenario s = paper_scenario(Preset::proposed);
  s.arm.links[1].length = -1;
  s.arm.links[2].mass = 0;
  s.arm.links[0].inertia = -0.1;
  s.arm.gravity.y() = std::numeric_limits<double>::infinity();
  s.trajectory.duration = -2;
  s.walls[0].normal = Vec2(-2, 0);
  s.walls[0].restitution = 1.5;
  s.controller.kappa = -1;
  s.controller.kappa_fraction = 0;
  s.controller.kp[1] = -3;
  s.controller.torque_limit = JointVec::Constant(2, 10.0);
  s.simulation.dt = 0;
  s.simulation.sample_every = 0;
  s.simulation.max_impacts = 0;
  s.arm.links[0].impact_speed_limit = std::nan("");
  s.arm.links[2].impulse_limit = -5;
  const auto issues = validate(s);
  EXPECT_TRUE(has_issue(issues, "arm.links[0].impact_speed_limit", "must be > 0")) << dump(issues);
  EXPECT_TRUE(has_issue(issues, "arm.links[2].impulse_limit", "must be > 0 (N*m*s), got -5")) << dump(issues);
  EXPECT_TRUE(has_issue(issues, "arm.links[1].length", "must be > 0, got -1")) << dump(issues);
  EXPECT_TRUE(has_issue(issues, "arm.links[2].mass", "must be > 0, got 0"));
  EXPECT_TRUE(has_issue(issues, "arm.links[0].inertia", "must be >= 0"));
  EXPECT_TRUE(has_issue(issues, "arm.gravity[1]", "finite"));
  EXPECT_TRUE(has_issue(issues, "trajectory.bang_bang.duration", "must be >= 0"));
  EXPECT_TRUE(has_issue(issues, "walls[0].normal", "unit vector, got norm 2"));
  EXPECT_TRUE(has_issue(issues, "walls[0].restitution", "[0, 1]"));
  EXPECT_TRUE(has_issue(issues, "controller.kappa", "must be >= 0"));
  EXPECT_TRUE(has_issue(issues, "controller.kappa_fraction", "(0, 1]"));
  EXPECT_TRUE(has_issue(issues, "controller.kp[1]", "must be >= 0"));
  EXPECT_TRUE(has_issue(issues, "controller.torque_limit", "must have 3 entries"));
  EXPECT_TRUE(has_issue(issues, "simulation.dt", "must be > 0"));
  EXPECT_TRUE(has_issue(issues, "simulation.sample_every", ">= 1"));
  EXPECT_TRUE(has_issue(issues, "simulation.max_impacts", ">= 1"));
}


// Review: a control period longer than the run ran one period of 1e9 s and
// reported success; an angle of 10^10 turns put the tip micrometres off.
TEST(Validate, APeriodLongerThanTheRunAndAnglesOfAbsurdTurnsAreRefused) {
  Scenario s = paper_scenario(Preset::baseline);
  s.simulation.dt = 1e9;
  auto issues = validate(s);
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].path, "simulation.dt");
  EXPECT_EQ(issues[0].message, "must be at most simulation.duration (2 s): a run is a whole number of control periods, got 1e+09");
  s.simulation.dt = s.simulation.duration;  // one period: allowed
  EXPECT_TRUE(validate(s).empty());
  s = paper_scenario(Preset::baseline);
  s.theta0[1] += 2 * M_PI * 1e10;
  issues = validate(s);
  ASSERT_GE(issues.size(), 1u);
  EXPECT_EQ(issues[0].path, "initial.theta[1]");
  EXPECT_EQ(issues[0].message.rfind("must be within ±1e+06 rad (a joint's angle, turns included), got ", 0), 0u)
      << issues[0].message;
  s.theta0[1] = paper_scenario(Preset::baseline).theta0[1] + 2 * M_PI * 1e5;  // 10^5 turns: fine
  EXPECT_TRUE(validate(s).empty());
}

TEST(Validate, StartPoseAndWallsAndSizes) {
  Scenario s = paper_scenario(Preset::baseline);
  s.walls[0].point = Vec2(-1.5, 0);  // the tip (−1, 2) is behind this wall
  EXPECT_TRUE(has_issue(validate(s), "walls[0]", "free space"));

  s = paper_scenario(Preset::baseline);
  s.theta0 = JointVec::Zero(2);
  EXPECT_TRUE(has_issue(validate(s), "initial.theta", "must have 3 entries"));

  s = paper_scenario(Preset::proposed);
  s.walls.clear();
  EXPECT_TRUE(has_issue(validate(s), "controller.impact_wall", "needs a wall"));

  s = paper_scenario(Preset::baseline);
  s.arm.links.assign(kMaxJoints + 1, Link::rod(0.1, 1.0));
  EXPECT_TRUE(has_issue(validate(s), "arm.links", "between 2 and 32"));
  s.arm.links.assign(1, Link::rod(1.0, 1.0));
  EXPECT_TRUE(has_issue(validate(s), "arm.links", "between 2 and 32"));

  s = paper_scenario(Preset::baseline);
  s.arm.links[2].com = 0;
  s.arm.links[2].inertia = 0;  // a point mass on the last joint: M singular
  EXPECT_TRUE(has_issue(validate(s), "arm.links[2]", "about the joint"));

  s = paper_scenario(Preset::baseline);
  s.simulation.duration = 1e12;
  EXPECT_TRUE(has_issue(validate(s), "simulation.duration", "control periods"));
}

}  // namespace
}  // namespace impactsim::core
