#include "monte_carlo.hpp"

#include <gtest/gtest.h>

#include <sstream>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"

namespace impactsim::client {
namespace {

TEST(MonteCarlo, QuantilesByNearestRank) {
  std::vector<double> v;
  for (int i = 100; i >= 1; --i) v.push_back(i);
  const Quantiles q = quantiles(v);
  EXPECT_EQ(q.count, 100);
  EXPECT_EQ(q.p5, 5);
  EXPECT_EQ(q.p50, 50);
  EXPECT_EQ(q.p95, 95);
  EXPECT_EQ(q.max, 100);
  EXPECT_DOUBLE_EQ(q.mean, 50.5);
  EXPECT_DOUBLE_EQ(q.spread(), 90.0 / 50.0);
  const Quantiles one = quantiles({3.0});
  EXPECT_EQ(one.p5, 3.0);
  EXPECT_EQ(one.p95, 3.0);
  EXPECT_EQ(one.spread(), 0.0);
  EXPECT_EQ(quantiles({}).count, 0);
}

TEST(MonteCarlo, StatisticsCountWhatEachTrialDid) {
  std::vector<BatchRow> rows(6);
  rows[5].valid = true;  // cancelled after it hit the wall: a partial run, in no statistic
  rows[5].summary.set_end_reason(v1::END_REASON_CANCELLED);
  rows[5].summary.mutable_first_impact()->set_impulse(1000.0);
  rows[5].summary.add_peak_abs_tau(5000.0);
  rows[0].valid = false;  // invalid
  rows[1].valid = true;
  rows[1].summary.set_end_reason(v1::END_REASON_FAILED);
  rows[2].valid = true;  // no impact, over a torque limit
  rows[2].summary.set_end_reason(v1::END_REASON_DURATION);
  for (double t : {100.0, -300.0, 5.0}) rows[2].summary.add_peak_abs_tau(std::abs(t));
  rows[2].summary.set_joint_limit_exceedances(3);
  for (int i : {3, 4}) {
    v1::Summary& s = rows[i].summary;
    rows[i].valid = true;
    s.set_end_reason(v1::END_REASON_IMPACT);
    s.mutable_first_impact()->set_impulse(10.0 * i);
    s.mutable_impulse_floor()->set_impulse(5.0);
    for (double t : {50.0, 60.0 * i}) s.add_peak_abs_tau(t);
    for (double t : {1.0, 2.0 * i}) s.add_peak_abs_delta_theta_dot(t);
    for (double t : {-7.0 * i, 3.0}) s.add_peak_abs_theta_dot_after(std::abs(t));
    for (double t : {9.0, 4.0}) s.add_peak_abs_joint_impulse(t * i);
  }
  rows[4].summary.set_impact_limit_exceedances(1);
  rows[4].summary.add_warnings()->set_message("w");
  const TrialStatistics s = trial_statistics(rows);
  EXPECT_EQ(s.trials, 6);
  EXPECT_EQ(s.valid, 5);
  EXPECT_EQ(s.failed, 1);
  EXPECT_EQ(s.cancelled, 1);
  EXPECT_EQ(s.with_impact, 2);
  EXPECT_EQ(s.impulse.count, 2);
  EXPECT_EQ(s.impulse.p50, 30.0);
  EXPECT_EQ(s.impulse.max, 40.0);
  EXPECT_EQ(s.floor_ratio.max, 8.0);
  EXPECT_EQ(s.peak_torque.count, 3);  // every trial that ran, impact or not
  EXPECT_EQ(s.peak_torque.max, 300.0);
  EXPECT_EQ(s.velocity_jump.max, 8.0);
  EXPECT_EQ(s.post_impact_speed.max, 28.0);
  EXPECT_EQ(s.joint_impulse.max, 36.0);
  EXPECT_EQ(s.torque_exceeded, 1);
  EXPECT_EQ(s.impact_bound_exceeded, 1);
  EXPECT_EQ(s.warned, 1);
  std::ostringstream out;
  print_trial_statistics(s, out);
  EXPECT_NE(out.str().find("trials            6 (5 valid, 1 failed, 1 cancelled)"), std::string::npos) << out.str();
  EXPECT_NE(out.str().find("with an impact    2/3 (66.7 %)"), std::string::npos) << out.str();
  EXPECT_NE(out.str().find("impulse [N*s]"), std::string::npos);
  EXPECT_NE(out.str().find("spread"), std::string::npos);
}

TEST(MonteCarlo, PlanErrorsNameThePerturbation) {
  const v1::Scenario base = schema::to_proto(core::paper_scenario(core::Preset::proposed));
  schema::TrialPlan plan;
  std::ostringstream err;
  EXPECT_FALSE(plan_trials(base, 10, 1, {"walls[0].restitution=±0.05", "walls[0].nope=±1"}, plan, err));
  EXPECT_NE(err.str().find("--perturb[1]: walls[0].nope: unknown field"), std::string::npos) << err.str();
  std::ostringstream err2;
  EXPECT_FALSE(plan_trials(base, 10, 1, {"walls[0].restitution=0.05"}, plan, err2));
  EXPECT_NE(err2.str().find("--perturb"), std::string::npos) << err2.str();
  std::ostringstream err3;
  EXPECT_FALSE(plan_trials(base, 0, 1, {"walls[0].restitution=±0.05"}, plan, err3));
  EXPECT_NE(err3.str().find("--random"), std::string::npos) << err3.str();
  std::ostringstream ok;
  EXPECT_TRUE(plan_trials(base, 10, 1, {"walls[0].restitution=±0.05"}, plan, ok)) << ok.str();
}

TEST(MonteCarlo, TrialsOfThePaperScenarioRunAndEveryOneHitsTheWall) {
  const v1::Scenario base = schema::to_proto(core::paper_scenario(core::Preset::robust));
  schema::TrialPlan plan;
  std::ostringstream err;
  ASSERT_TRUE(plan_trials(base, 12, 5, {"walls[0].restitution=±0.05", "arm.links[*].mass=±2%"}, plan, err))
      << err.str();
  const std::vector<BatchRow> rows = run_local(plan.canonical, plan.points, 2);
  const TrialStatistics s = trial_statistics(rows);
  EXPECT_EQ(s.valid, 12);
  EXPECT_EQ(s.with_impact, 12);
  // Each row is the trial's own run: rerun one alone.
  v1::Scenario third = plan.canonical;
  for (const std::string& a : plan.points[3].assignments) ASSERT_TRUE(schema::apply_assignment(third, a).empty());
  core::Scenario c;
  ASSERT_TRUE(schema::to_core(third, c).empty());
  EXPECT_EQ(rows[3].summary.first_impact().impulse(), core::simulate(c).summary.first_impact->impulse);
  EXPECT_GE(s.impulse.max, s.impulse.p95);
  EXPECT_GE(s.impulse.p95, s.impulse.p50);
  EXPECT_GT(s.impulse.p5, 0.0);
}

}  // namespace
}  // namespace impactsim::client
