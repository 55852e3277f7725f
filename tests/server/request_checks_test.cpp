#include "request_checks.hpp"

#include <gtest/gtest.h>

#include "impactsim/core/evaluate_state.hpp"
#include "impactsim/core/paper_scenario.hpp"
#include "impactsim/core/validation.hpp"
#include "impactsim/schema/convert.hpp"

namespace impactsim::server {
namespace {

v1::Scenario paper() { return schema::to_proto(core::paper_scenario(core::Preset::proposed)); }

bool names(const Status& st, const std::string& path) {
  for (const auto& i : st.issues)
    if (i.path == path) return true;
  return false;
}

TEST(RequestChecks, MissingFieldsAreNamed) {
  EXPECT_EQ(check_request(v1::SubmitScenarioRequest{}).message, "scenario: is required");
  EXPECT_EQ(check_request(v1::GetJobRequest{}).message, "job_id: is required");
  EXPECT_EQ(check_request(v1::GetSweepRequest{}).message, "sweep_id: is required");
  v1::GetResultRequest r;
  r.set_job_id("x");
  r.set_sample_every(-1);
  EXPECT_EQ(check_request(r).code, Code::invalid_argument);
  r.set_sample_every(0);
  EXPECT_TRUE(check_request(r).ok());
}

TEST(RequestChecks, GetSweepsJobsAndProgressOptionsAreChecked) {
  v1::GetSweepRequest r;
  r.set_sweep_id("s");
  EXPECT_TRUE(check_request(r).ok());
  r.set_jobs_from(3);
  Status st = check_request(r);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_EQ(st.message, "jobs_from: only with include_jobs, got 3");
  r.set_include_jobs(true);
  EXPECT_TRUE(check_request(r).ok());
  r.set_progress_only(true);
  st = check_request(r);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_EQ(st.message.rfind("progress_only: ", 0), 0u) << st.message;
  r.set_include_jobs(false);
  r.set_jobs_from(0);
  EXPECT_TRUE(check_request(r).ok());
  r.set_progress_only(false);
  r.set_page_rows_only(true);
  st = check_request(r);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_EQ(st.message.rfind("page_rows_only: only with include_jobs", 0), 0u) << st.message;
  r.set_include_jobs(true);
  EXPECT_TRUE(check_request(r).ok());
}

TEST(RequestChecks, ScenarioAgainstTheLimitsNamesTheFieldAndTheFlag) {
  Limits limits;
  core::Scenario s;
  EXPECT_TRUE(check_scenario(paper(), limits, s).ok());
  EXPECT_EQ(s.name, "paper-proposed");
  limits.max_duration = 1.0;
  const Status st = check_scenario(paper(), limits, s);
  EXPECT_EQ(st.code, Code::invalid_argument);
  ASSERT_TRUE(names(st, "simulation.duration"));
  EXPECT_NE(st.issues[0].message.find("--max-duration"), std::string::npos) << st.issues[0].message;
  v1::Scenario bad = paper();
  bad.mutable_simulation()->set_dt(-1);
  EXPECT_TRUE(names(check_scenario(bad, Limits{}, s), "simulation.dt"));
}

// A job's impact events are bounded: they are kept in memory while it runs
// and sent in one GetResult message (review: 10^7 allowed impacts of a
// rebounding run took 1.8 GB and a result no client could read).
TEST(RequestChecks, ImpactEventsAreBoundedBeforeTheJobRuns) {
  // The estimate is not below an event's size, of every arm size, with the
  // largest wall index and step a server allows (every field set: a double
  // is 8 bytes whatever its value).
  for (int dof : {1, 3, 7, 32}) {
    v1::ImpactEvent ev;
    ev.set_wall(static_cast<int>(Limits{}.max_walls) - 1);
    ev.set_step(static_cast<std::int64_t>(Limits{}.max_steps));
    for (double v : {1.0, 2.0, 3.0, 4.0}) {
      ev.set_time(v);
      ev.set_h(v);
      ev.set_impulse(v);
      ev.set_effective_mass(v);
    }
    for (int i = 0; i < dof; ++i)
      for (auto* f : {ev.mutable_theta(), ev.mutable_theta_dot(), ev.mutable_delta_theta_dot(),
                      ev.mutable_theta_dot_after(), ev.mutable_joint_impulse()})
        f->Add(0.1 * i);
    for (int i = 0; i < 2; ++i)
      for (auto* f : {ev.mutable_x(), ev.mutable_xdot()}) f->Add(0.5);
    v1::ImpactEventList one;
    *one.add_events() = ev;  // with its framing in the list
    EXPECT_GE(impact_event_bytes(dof), static_cast<double>(one.ByteSizeLong())) << dof;
    EXPECT_LE(impact_event_bytes(dof), 1.5 * static_cast<double>(one.ByteSizeLong())) << dof;
  }
  core::Scenario s;
  v1::Scenario many = paper();
  const int most = static_cast<int>(kMaxImpactBytes / impact_event_bytes(3));
  many.mutable_simulation()->set_max_impacts(most);
  EXPECT_TRUE(check_scenario(many, Limits{}, s).ok());
  many.mutable_simulation()->set_max_impacts(10000000);
  const Status st = check_scenario(many, Limits{}, s);
  EXPECT_EQ(st.code, Code::invalid_argument);
  ASSERT_EQ(st.issues.size(), 2u) << st.message;  // and the result's size
  EXPECT_EQ(st.issues[0].path, "simulation.max_impacts");
  EXPECT_NE(st.issues[0].message.find("at most " + std::to_string(most) + " for this arm"), std::string::npos)
      << st.issues[0].message;
}

TEST(RequestChecks, IdempotencyKeyLength) {
  EXPECT_TRUE(check_idempotency_key(std::string(kMaxIdempotencyKey, 'k')).ok());
  EXPECT_TRUE(names(check_idempotency_key(std::string(kMaxIdempotencyKey + 1, 'k')), "idempotency_key"));
}

TEST(RequestChecks, EvaluateStateCountsAndChecksEveryState) {
  v1::EvaluateStateRequest r;
  *r.mutable_scenario() = paper();
  r.add_states()->add_theta_deg(1);  // one angle for three joints
  Limits limits;
  core::Scenario s;
  std::vector<core::StateQuery> q;
  EXPECT_TRUE(names(check_request(r, limits, s, q), "states[0].theta_deg"));
  limits.max_eval_states = 0;
  EXPECT_EQ(check_request(r, limits, s, q).code, Code::invalid_argument);
}

// Review: 3700 states of a 32-joint arm fit the request limits and built a
// 43 MB reply that gRPC then refused without naming a field. The estimate
// holds every real evaluation's size, and the refusal comes first.
TEST(RequestChecks, AnEvaluateStateReplyOverTheMessageLimitIsRefusedFirst) {
  for (int dof : {3, 7, 32}) {
    core::Scenario sc = core::paper_scenario(core::Preset::proposed);
    sc.arm.links.assign(static_cast<std::size_t>(dof), core::Link::rod(3.0 / dof, 30.0 / dof));
    sc.theta0 = core::JointVec::Constant(dof, 0.2);
    sc.walls[0].point = core::Vec2(5.0, 0.0);  // beyond the arm's reach of 3 m
    sc.controller.torque_limit = core::JointVec::Constant(dof, 1000.0);
    ASSERT_TRUE(core::validate(sc).empty()) << dof << ": " << core::validate(sc)[0].path << " " << core::validate(sc)[0].message;
    core::StateQuery q;
    q.theta = core::JointVec::Constant(dof, 0.2);
    q.theta_dot = core::JointVec::Constant(dof, 0.1);
    q.target.x = core::Vec2(1.0, 0.5);
    const auto ev = core::evaluate_state(sc, q);
    ASSERT_TRUE(ev) << dof;
    v1::EvaluateStateResponse reply;
    schema::to_proto(*ev, *reply.add_evaluations());
    EXPECT_GE(state_evaluation_bytes(dof), static_cast<double>(reply.ByteSizeLong())) << dof;
    EXPECT_LE(state_evaluation_bytes(dof), 1.5 * static_cast<double>(reply.ByteSizeLong())) << dof;
  }
  v1::EvaluateStateRequest r;
  core::Scenario big = core::paper_scenario(core::Preset::proposed);
  big.arm.links.assign(32, core::Link::rod(0.1, 1.0));
  big.theta0 = core::JointVec::Constant(32, 0.05);
  big.walls[0].point = core::Vec2(5.0, 0.0);
  big.controller.torque_limit = core::JointVec::Constant(32, 1000.0);
  ASSERT_TRUE(core::validate(big).empty());
  *r.mutable_scenario() = schema::to_proto(big);
  for (int i = 0; i < 3700; ++i) r.add_states();
  core::Scenario s;
  std::vector<core::StateQuery> q;
  const Status st = check_request(r, Limits{}, s, q);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_EQ(st.message.rfind("states: 3700 states of a 32-joint arm make a reply of about ", 0), 0u) << st.message;
  EXPECT_NE(st.message.find("(--max-message-bytes): at most 1301 states per request for this arm"), std::string::npos)
      << st.message;
}

TEST(RequestChecks, SizesAreRefusedBeforeAnyConversion) {
  // 1.3 M empty walls cost 6 s and 1 GB when converted and validated one by
  // one; refused by their count they cost nothing, and the answer is one issue.
  v1::Scenario s = paper();
  for (int i = 0; i < 200000; ++i) s.add_walls();
  Limits limits;
  limits.max_scenario_bytes = 1e9;  // only the wall count applies
  core::Scenario out;
  const Status st = check_scenario(s, limits, out);
  ASSERT_EQ(st.code, Code::invalid_argument);
  ASSERT_EQ(st.issues.size(), 1u);
  EXPECT_EQ(st.issues[0].path, "walls");
  EXPECT_NE(st.issues[0].message.find("--max-walls"), std::string::npos);
  EXPECT_TRUE(out.walls.empty()) << "nothing was converted";
  // The serialized size, the name.
  Limits small;
  small.max_scenario_bytes = 100;
  EXPECT_NE(check_scenario(paper(), small, out).issues[0].message.find("--max-scenario-bytes"), std::string::npos);
  v1::Scenario named = paper();
  named.set_name(std::string(1000, 'n'));
  EXPECT_TRUE(names(check_scenario(named, Limits{}, out), "name"));
}

TEST(RequestChecks, AtMostMaxIssuesProblemsAreListed) {
  v1::Scenario s = paper();
  for (int i = 0; i < 60; ++i) {
    v1::Wall* w = s.add_walls();  // three problems each: point, normal missing; restitution
    w->set_restitution(5);
  }
  Limits limits;
  limits.max_issues = 10;
  core::Scenario out;
  const Status st = check_scenario(s, limits, out);
  ASSERT_EQ(st.issues.size(), 11u);
  EXPECT_NE(st.issues.back().message.find("more problems are not listed"), std::string::npos);
}

TEST(RequestChecks, ClientTextIsQuotedTruncated) {
  EXPECT_EQ(quoted("a-00000001"), "'a-00000001'");
  const std::string id(16 << 20, 'x');
  const std::string q = quoted(id);
  EXPECT_LT(q.size(), kMaxQuotedBytes + 40);
  EXPECT_NE(q.find("(16777216 bytes)"), std::string::npos);
  // Never inside a UTF-8 sequence.
  const std::string accents = std::string(kMaxQuotedBytes - 1, 'a') + "é" + std::string(10, 'b');
  EXPECT_EQ(quoted(accents).find("\xc3'"), std::string::npos);
  EXPECT_EQ(quoted(accents).substr(0, kMaxQuotedBytes), "'" + std::string(kMaxQuotedBytes - 1, 'a'));
}

TEST(RequestChecks, ScenarioHashIsStableAndTellsScenariosApart) {
  const core::Scenario a = core::paper_scenario(core::Preset::proposed);
  core::Scenario b = a;
  EXPECT_EQ(scenario_hash(a), scenario_hash(b));
  EXPECT_EQ(scenario_hash(a).size(), 16u);
  b.controller.kappa = 1.0;
  EXPECT_NE(scenario_hash(a), scenario_hash(b));
  // The stream options count (review: a resubmission with the same key and
  // stream.enabled: false got the first, streaming, job back), but options
  // at their defaults are the options left out.
  v1::StreamOptions defaults;
  defaults.set_enabled(true);
  defaults.set_publish_every(schema::kDefaultPublishEvery);
  defaults.set_realtime_factor(0.0);
  EXPECT_EQ(scenario_hash(a, defaults), scenario_hash(a));
  for (int field = 0; field < 3; ++field) {
    v1::StreamOptions other;
    if (field == 0) other.set_enabled(false);
    if (field == 1) other.set_publish_every(3);
    if (field == 2) other.set_realtime_factor(0.5);
    EXPECT_NE(scenario_hash(a, other), scenario_hash(a)) << field;
  }
}

TEST(RequestChecks, TokensCompareWholeAndExactly) {
  EXPECT_TRUE(constant_time_equal("Bearer abc", "Bearer abc"));
  EXPECT_FALSE(constant_time_equal("Bearer abc", "Bearer abd"));
  EXPECT_FALSE(constant_time_equal("Bearer abc", "Bearer abc "));
  EXPECT_FALSE(constant_time_equal("", "x"));
  EXPECT_TRUE(constant_time_equal("", ""));
}

}  // namespace
}  // namespace impactsim::server
