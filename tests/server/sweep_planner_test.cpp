#include "sweep_planner.hpp"

#include <gtest/gtest.h>

#include "impactsim/core/paper_scenario.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/schema/random_trials.hpp"

namespace impactsim::server {
namespace {

v1::SubmitSweepRequest sweep_of(std::initializer_list<std::pair<const char*, std::vector<std::string>>> axes) {
  v1::SubmitSweepRequest r;
  *r.mutable_scenario() = schema::to_proto(core::paper_scenario(core::Preset::proposed));
  for (const auto& [path, values] : axes) {
    v1::SweepAxis* a = r.add_axes();
    a->set_path(path);
    for (const std::string& v : values) a->add_values(v);
  }
  return r;
}

TEST(SweepPlanner, EveryPointsScenarioInGridOrder) {
  SweepPlan plan;
  const auto r = sweep_of({{"controller.kappa", {"0", "5000"}}, {"controller.preset", {"baseline", "robust"}}});
  ASSERT_TRUE(plan_sweep(r, Limits{}, plan).ok());
  ASSERT_EQ(plan.scenarios.size(), 4u);
  EXPECT_EQ(plan.scenarios[0].controller().kappa(), 0.0);
  EXPECT_EQ(plan.scenarios[3].controller().kappa(), 5000.0);
  EXPECT_EQ(plan.scenarios[1].controller().preset(), v1::PRESET_ROBUST);
  EXPECT_EQ(plan.grid[2].labels, (std::vector<std::string>{"5000", "baseline"}));
  // Each point's check, which its job records instead of checking it again:
  // what a submission of that scenario alone gets.
  ASSERT_EQ(plan.checked.size(), 4u);
  for (std::size_t p = 0; p < 4; ++p) {
    core::Scenario converted;
    ASSERT_TRUE(check_scenario(plan.scenarios[p], Limits{}, converted).ok());
    EXPECT_EQ(plan.checked[p].hash, scenario_hash(converted)) << "point " << p;
    EXPECT_EQ(plan.checked[p].name, converted.name);
  }
  EXPECT_NE(plan.checked[0].hash, plan.checked[1].hash);
}

TEST(SweepPlanner, AnInvalidPointIsNamedAndTheLimitsHold) {
  SweepPlan plan;
  const Status bad = plan_sweep(sweep_of({{"simulation.dt", {"0.001", "-1"}}}), Limits{}, plan);
  ASSERT_EQ(bad.code, Code::invalid_argument);
  ASSERT_FALSE(bad.issues.empty());
  EXPECT_EQ(bad.issues[0].path.rfind("point 1 (simulation.dt=-1): ", 0), 0u) << bad.issues[0].path;
  Limits small;
  small.max_sweep_points = 3;
  SweepPlan none;
  EXPECT_EQ(plan_sweep(sweep_of({{"controller.kappa", {"1", "2", "3", "4"}}}), small, none).code,
            Code::invalid_argument);
  EXPECT_TRUE(none.scenarios.empty()) << "refused before any point was built";
}

// A grid big enough to be checked on several threads (kPointsPerThread
// each): every point in grid order, each with its own check, and the
// problems of invalid points listed in point order, wherever they are.
TEST(SweepPlanner, ABigGridIsCheckedInGridOrderAndItsProblemsListedInPointOrder) {
  std::vector<std::string> kappas;
  for (int i = 0; i < 1000; ++i) kappas.push_back(std::to_string(i));
  SweepPlan plan;
  ASSERT_TRUE(plan_sweep(sweep_of({{"controller.kappa", kappas}}), Limits{}, plan).ok());
  ASSERT_EQ(plan.scenarios.size(), 1000u);
  ASSERT_EQ(plan.checked.size(), 1000u);
  for (std::size_t p = 0; p < 1000; ++p) {
    ASSERT_EQ(plan.scenarios[p].controller().kappa(), static_cast<double>(p));
    core::Scenario converted;
    ASSERT_TRUE(check_scenario(plan.scenarios[p], Limits{}, converted).ok());
    ASSERT_EQ(plan.checked[p].hash, scenario_hash(converted)) << "point " << p;
  }
  // Two bad points, one in each half: both named, the first first.
  std::vector<std::string> two_bad = kappas;
  two_bad[10] = "-1";
  two_bad[900] = "-2";
  SweepPlan bad;
  Status st = plan_sweep(sweep_of({{"controller.kappa", two_bad}}), Limits{}, bad);
  ASSERT_EQ(st.code, Code::invalid_argument);
  ASSERT_EQ(st.issues.size(), 2u);
  EXPECT_EQ(st.issues[0].path.rfind("point 10 (controller.kappa=-1): ", 0), 0u) << st.issues[0].path;
  EXPECT_EQ(st.issues[1].path.rfind("point 900 (controller.kappa=-2): ", 0), 0u) << st.issues[1].path;
  // Every point bad but the first half's: the first kMaxSweepIssues of the
  // second half, in order, and then the note.
  std::vector<std::string> half_bad = kappas;
  for (std::size_t p = 500; p < 1000; ++p) half_bad[p] = "-" + kappas[p];
  SweepPlan many;
  st = plan_sweep(sweep_of({{"controller.kappa", half_bad}}), Limits{}, many);
  ASSERT_EQ(st.code, Code::invalid_argument);
  ASSERT_EQ(st.issues.size(), kMaxSweepIssues + 1);
  for (std::size_t i = 0; i < kMaxSweepIssues; ++i)
    ASSERT_EQ(st.issues[i].path.rfind("point " + std::to_string(500 + i) + " (", 0), 0u) << st.issues[i].path;
  EXPECT_EQ(st.issues.back().message.rfind("more problems at later points are not listed", 0), 0u)
      << st.issues.back().message;
}

// Review: values padded with YAML comments made an accepted sweep whose
// GetSweep reply (18 MB of row labels) no client could receive.
TEST(SweepPlanner, ValuesAreBoundedOneByOneAndOverTheWholeSweep) {
  SweepPlan plan;
  const std::string long_value = "0.001 #" + std::string(300, 'x');
  const Status one = plan_sweep(sweep_of({{"simulation.dt", {"0.001", long_value}}}), Limits{}, plan);
  EXPECT_EQ(one.code, Code::invalid_argument);
  ASSERT_EQ(one.issues.size(), 1u) << one.message;
  EXPECT_EQ(one.issues[0].path, "axes[0].values[1]");
  EXPECT_EQ(one.issues[0].message, "is 307 bytes, more than the limit of 256 (--max-name-bytes)");
  // 10 × 10 × 100 points of three 250-byte values: 7.2 MiB of row values.
  const std::string v = std::string(250, '1');
  const std::vector<std::string> ten(10, v), hundred(100, v);
  const Status all = plan_sweep(sweep_of({{"controller.kappa", ten}, {"controller.kp", ten}, {"controller.kv", hundred}}),
                                Limits{}, plan, 100000);
  EXPECT_EQ(all.code, Code::invalid_argument);
  ASSERT_EQ(all.issues.size(), 1u) << all.message;
  EXPECT_EQ(all.issues[0].path, "axes");
  EXPECT_NE(all.issues[0].message.find("the sweep's rows would carry up to 7.15256 MiB of values (10000 points of up to 750 bytes), more than this server's limit of 4 MiB"),
            std::string::npos)
      << all.issues[0].message;
}

TEST(SweepPlanner, ASweepThatCannotFitTheQueueIsRefusedBeforeItsScenariosAreBuilt) {
  SweepPlan plan;
  const Status st = plan_sweep(sweep_of({{"controller.kappa", {"1", "2", "3", "4"}}}), Limits{}, plan, 3);
  EXPECT_EQ(st.code, Code::resource_exhausted);
  EXPECT_TRUE(plan.scenarios.empty());
  EXPECT_TRUE(plan_sweep(sweep_of({{"controller.kappa", {"1", "2", "3"}}}), Limits{}, plan, 3).ok());
  // The base scenario's size is checked first, as a submission's.
  v1::SubmitSweepRequest big = sweep_of({{"controller.kappa", {"1"}}});
  for (int i = 0; i < 100; ++i) big.mutable_scenario()->add_walls();
  SweepPlan none;
  const Status walls = plan_sweep(big, Limits{}, none);
  ASSERT_EQ(walls.code, Code::invalid_argument);
  EXPECT_EQ(walls.issues[0].path, "scenario.walls");
}

v1::SubmitSweepRequest trials_of(int n, std::initializer_list<const char*> perturb) {
  v1::SubmitSweepRequest r;
  *r.mutable_scenario() = schema::to_proto(core::paper_scenario(core::Preset::robust));
  r.mutable_random()->set_trials(n);
  r.mutable_random()->set_seed(9);
  for (const char* p : perturb) r.mutable_random()->add_perturb(p);
  return r;
}

TEST(SweepPlanner, MonteCarloTrialsAreTheSchemasTrials) {
  SweepPlan plan;
  const auto r = trials_of(6, {"walls[0].restitution=±0.05", "arm.links[*].mass=±2%"});
  ASSERT_TRUE(plan_sweep(r, Limits{}, plan).ok());
  ASSERT_EQ(plan.scenarios.size(), 6u);
  ASSERT_EQ(plan.axes.size(), 5u);
  EXPECT_EQ(plan.axes[0].path, "trial");
  EXPECT_EQ(plan.axes[4].path, "arm.links[2].mass");
  // The same trials as the client's: schema::random_trials on the same scenario and seed.
  std::vector<schema::Perturbation> ps(2);
  std::string error;
  ASSERT_TRUE(schema::parse_perturbation("walls[0].restitution=±0.05", ps[0], error));
  ASSERT_TRUE(schema::parse_perturbation("arm.links[*].mass=±2%", ps[1], error));
  schema::TrialPlan local;
  ASSERT_TRUE(schema::random_trials(r.scenario(), ps, 6, 9, local).empty());
  for (std::size_t t = 0; t < 6; ++t) {
    EXPECT_EQ(plan.grid[t].assignments, local.points[t].assignments);
    v1::Scenario expected = local.canonical;
    for (const std::string& a : local.points[t].assignments) ASSERT_TRUE(schema::apply_assignment(expected, a).empty());
    EXPECT_EQ(plan.scenarios[t].SerializeAsString(), expected.SerializeAsString());
  }
}

// A trial job is the submitted scenario with the values drawn set: its
// stream options stay, and a link's inertia follows its perturbed mass.
TEST(SweepPlanner, MonteCarloTrialJobsKeepTheStreamAndDerivedDefaults) {
  auto r = trials_of(3, {"arm.links[*].mass=±2%"});
  v1::Scenario& s = *r.mutable_scenario();
  for (v1::Link& l : *s.mutable_arm()->mutable_links()) l.clear_com(), l.clear_inertia();
  s.mutable_stream()->set_publish_every(3);
  s.mutable_stream()->set_enabled(false);
  s.mutable_stream()->set_realtime_factor(0.5);
  SweepPlan plan;
  ASSERT_TRUE(plan_sweep(r, Limits{}, plan).ok());
  ASSERT_EQ(plan.scenarios.size(), 3u);
  for (const v1::Scenario& job : plan.scenarios) {
    EXPECT_EQ(job.stream().SerializeAsString(), s.stream().SerializeAsString());
    core::Scenario c;
    ASSERT_TRUE(schema::to_core(job, c).empty());
    EXPECT_NE(c.arm.links[0].mass, 10.0);
    for (const core::Link& l : c.arm.links) EXPECT_DOUBLE_EQ(l.inertia, l.mass * l.length * l.length / 12.0);
  }
}

TEST(SweepPlanner, MonteCarloRequestsMeetTheirLimits) {
  SweepPlan plan;
  auto first = [&](const v1::SubmitSweepRequest& r, std::size_t capacity = static_cast<std::size_t>(-1)) {
    SweepPlan p;
    const Status st = plan_sweep(r, Limits{}, p, capacity);
    return st.issues.empty() ? st.message : st.issues[0].path + ": " + st.issues[0].message;
  };
  auto r = trials_of(5, {"walls[0].restitution=±0.05"});
  r.add_axes()->set_path("controller.kappa");
  EXPECT_NE(first(r).find("axes: give axes or random, not both"), std::string::npos) << first(r);
  EXPECT_NE(first(trials_of(0, {"walls[0].restitution=±0.05"})).find("random.trials: must be >= 1"), std::string::npos);
  EXPECT_NE(first(trials_of(20000, {"walls[0].restitution=±0.05"})).find("more than this server's limit"),
            std::string::npos);
  EXPECT_NE(first(trials_of(50, {"walls[0].restitution=±0.05"}), 10).find("do not fit in the queue"),
            std::string::npos);
  EXPECT_NE(first(trials_of(5, {"walls[0].restitution=0.05"})).find("random.perturb[0]: "), std::string::npos);
  EXPECT_NE(first(trials_of(5, {"walls[0].x=±1"})).find("random.perturb[0]: walls[0].x: unknown field"),
            std::string::npos);
  EXPECT_NE(first(trials_of(5, {})).find("at least one"), std::string::npos);
  // A few bytes of request may not make the server draw millions of numbers:
  // 32 links' masses, lengths, ... × 10000 trials.
  auto big = trials_of(10000, {"arm.links[*].mass=±1%", "arm.links[*].length=±1%", "arm.links[*].com=±1%",
                               "arm.links[*].inertia=±1%"});
  v1::Arm* arm = big.mutable_scenario()->mutable_arm();
  arm->clear_links();
  for (int i = 0; i < 32; ++i) {
    v1::Link* l = arm->add_links();
    l->set_length(0.1);
    l->set_mass(1.0);
  }
  big.mutable_scenario()->mutable_walls(0)->clear_point();
  big.mutable_scenario()->mutable_walls(0)->add_point(5.0);  // out of the 3.2 m reach: the tip starts in front
  big.mutable_scenario()->mutable_walls(0)->add_point(0.0);
  big.mutable_scenario()->mutable_controller()->clear_torque_limit();
  big.mutable_scenario()->mutable_initial()->clear_theta_deg();
  big.mutable_scenario()->mutable_initial()->clear_theta();
  for (int i = 0; i < 32; ++i) big.mutable_scenario()->mutable_initial()->add_theta(0.05);
  EXPECT_NE(first(big).find("numbers, more than the limit of 1000000 per sweep"), std::string::npos) << first(big);
}

TEST(SweepPlanner, RowFromItsJob) {
  v1::Job job;
  job.set_state(v1::JOB_STATE_SUCCEEDED);
  job.mutable_summary()->set_end_reason(v1::END_REASON_IMPACT);
  job.mutable_summary()->mutable_first_impact()->set_impulse(67.8);
  job.mutable_summary()->add_peak_abs_tau(3.0);
  v1::SweepRow row;
  fill_row(job, row);
  EXPECT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_TRUE(row.has_impact());
  EXPECT_EQ(row.impulse(), 67.8);
  EXPECT_EQ(row.peak_abs_tau_size(), 1);
}

// A Monte Carlo refusal lists at most --max-issues problems, as any other
// (review: the same field perturbed 8 times over a 32-link arm gave 3584).
TEST(SweepPlanner, AMonteCarloRefusalListsAtMostMaxIssuesProblems) {
  auto r = trials_of(1, {"arm.links[*].mass=±2%", "arm.links[*].mass=±3%"});  // 32 fields perturbed twice
  v1::Scenario& s = *r.mutable_scenario();
  s.mutable_arm()->clear_links();
  for (int i = 0; i < 32; ++i) s.mutable_arm()->add_links()->set_length(0.1);
  s.mutable_initial()->clear_theta();
  for (int i = 0; i < 32; ++i) s.mutable_initial()->add_theta(0.05);
  s.mutable_controller()->clear_torque_limit();
  s.mutable_walls(0)->set_point(0, 10.0);  // beyond the arm's reach
  Limits small;
  small.max_issues = 3;
  SweepPlan plan;
  const Status st = plan_sweep(r, small, plan);
  ASSERT_EQ(st.code, Code::invalid_argument) << st.message;
  ASSERT_EQ(st.issues.size(), 4u) << st.message << ": " << st.issues[0].path << " " << st.issues[0].message;
  EXPECT_EQ(st.issues[0].path, "random.perturb[1]");
  EXPECT_NE(st.issues[3].message.find("29 more problems are not listed (the first 3 are)"), std::string::npos)
      << st.issues[3].message;
}

}  // namespace
}  // namespace impactsim::server
