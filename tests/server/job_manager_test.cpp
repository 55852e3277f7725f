// The job manager's state machine without gRPC (job_manager.cpp):
// submissions run to the same numbers as the in-process core, validation and
// server limits name field paths, idempotency, the bounded queue,
// cancellation (queued and running), what a restart does to interrupted and
// finished jobs, drain, and the CPU budget. Its read side, sweeps,
// retention and shared store have test files of their own.
//
// No test asserts wall-clock time: waiting for a state polls with a generous
// bound (60 s) and a "long" job is one that is always cancelled or drained.
#include "job_manager.hpp"

#include <gtest/gtest.h>

#include "support/job_manager_fixtures.hpp"
#include "support/temp_dir.hpp"

#include <google/protobuf/util/time_util.h>
#include <sqlite3.h>
#include <stdlib.h>

#include <algorithm>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"

namespace impactsim::server {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using namespace manager_testing;


// ---------------------------------------------------------------- helpers

using impactsim::testing::TempDir;





// ---------------------------------------------------------------- runs

TEST_F(JobManagerTest, PaperScenarioRunsToTheInProcessResult) {
  ASSERT_NO_FATAL_FAILURE(start(options(2)));
  for (core::Preset preset : {core::Preset::baseline, core::Preset::proposed}) {
    const core::Result expected = core::simulate(core::paper_scenario(preset));
    ASSERT_TRUE(expected.summary.first_impact.has_value());

    v1::Job job;
    const Status st = m().submit(paper_proto(preset), "", job);
    ASSERT_TRUE(st.ok()) << dump(st);
    EXPECT_EQ(job.state(), v1::JOB_STATE_QUEUED);
    EXPECT_EQ(job.job_id().rfind(store_->server_id() + "-", 0), 0u) << job.job_id();
    EXPECT_EQ(job.scenario_hash().size(), 16u);

    const v1::Job done = wait_terminal(m(), job.job_id());
    ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error();
    EXPECT_EQ(done.progress(), 1.0);
    EXPECT_EQ(done.summary().end_reason(), v1::END_REASON_IMPACT);
    EXPECT_TRUE(done.has_started_at());
    EXPECT_TRUE(done.has_finished_at());

    std::shared_ptr<const v1::Result> result;
    const Status rs = m().result(job.job_id(), result);
    ASSERT_TRUE(rs.ok()) << rs.message;
    ASSERT_NE(result, nullptr);
    ASSERT_TRUE(result->summary().has_first_impact());
    // Exactly the same run: same doubles, same number of samples.
    EXPECT_EQ(result->summary().first_impact().impulse(), expected.summary.first_impact->impulse);
    EXPECT_EQ(result->summary().first_impact().time(), expected.summary.first_impact->time);
    EXPECT_EQ(static_cast<std::size_t>(sample_rows(*result)), expected.samples.size());
    EXPECT_EQ(result->impacts_size(), 1);
    EXPECT_EQ(result->summary().steps(), expected.summary.steps);
    EXPECT_EQ(done.summary().first_impact().impulse(), expected.summary.first_impact->impulse);
  }
}

// The hooks for live state see every sample and the impact of a run.
class RecordingListener : public JobListener {
 public:
  void on_job(const v1::Job& job) override {
    std::lock_guard<std::mutex> lock(mu);
    states.push_back(job.state());
  }
  void on_sample(const std::string&, const v1::Scenario&, std::int64_t sequence,
                 const core::Sample&, double progress) override {
    std::lock_guard<std::mutex> lock(mu);
    if (sequence != samples) sequence_gaps++;
    samples++;
    if (progress < 0.0 || progress > 1.0) bad_progress++;
  }
  void on_impact(const std::string&, const core::ImpactEvent& ev) override {
    std::lock_guard<std::mutex> lock(mu);
    impulses.push_back(ev.impulse);
  }
  std::mutex mu;
  std::vector<v1::JobState> states;
  std::int64_t samples = 0, sequence_gaps = 0, bad_progress = 0;
  std::vector<double> impulses;
};

TEST(JobManagerListener, SeesEverySampleTheImpactAndTheFinalState) {
  auto store = open_store(":memory:");
  ASSERT_NE(store, nullptr);
  RecordingListener listener;
  const core::Result expected = core::simulate(core::paper_scenario(core::Preset::baseline));
  std::string id;
  {
    JobManager m(*store, options(1), &listener);
    m.start();
    v1::Job job;
    ASSERT_TRUE(m.submit(paper_proto(core::Preset::baseline), "", job).ok());
    id = job.job_id();
    ASSERT_EQ(wait_terminal(m, id).state(), v1::JOB_STATE_SUCCEEDED);
    m.drain(0ms);
  }
  std::lock_guard<std::mutex> lock(listener.mu);
  EXPECT_EQ(listener.samples, static_cast<std::int64_t>(expected.samples.size()));
  EXPECT_EQ(listener.sequence_gaps, 0);
  EXPECT_EQ(listener.bad_progress, 0);
  ASSERT_EQ(listener.impulses.size(), 1u);
  EXPECT_EQ(listener.impulses[0], expected.summary.first_impact->impulse);
  // Every state was announced (their order across threads is not asserted);
  // RUNNING once more per progress update, if the run lasted long enough for
  // one (it does under ThreadSanitizer).
  auto count = [&](v1::JobState s) {
    return std::count(listener.states.begin(), listener.states.end(), s);
  };
  EXPECT_EQ(count(v1::JOB_STATE_QUEUED), 1);
  EXPECT_GE(count(v1::JOB_STATE_RUNNING), 1);
  EXPECT_EQ(count(v1::JOB_STATE_SUCCEEDED), 1);
  EXPECT_EQ(listener.states.size(), 2u + count(v1::JOB_STATE_RUNNING));
}

// ---------------------------------------------------------------- validation

// A job's times are to the sub-second (protobuf's TimeUtil::GetCurrentTime()
// gives whole seconds here: every stamp had nanos 0, and a job's queue wait
// and run time read 0 s or 1 s), in order, and its run time is about what
// the run took.
TEST_F(JobManagerTest, AJobsTimesHaveSubSecondResolutionAndAreInOrder) {
  start(options(1));
  int with_nanos = 0;
  for (int i = 0; i < 4; ++i) {
    v1::Job job;
    ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", job).ok());
    const v1::Job end = wait_terminal(m(), job.job_id());
    ASSERT_EQ(end.state(), v1::JOB_STATE_SUCCEEDED);
    using google::protobuf::util::TimeUtil;
    EXPECT_LE(end.submitted_at(), end.started_at());
    EXPECT_LE(end.started_at(), end.finished_at());
    EXPECT_LT(TimeUtil::DurationToMilliseconds(end.finished_at() - end.submitted_at()), 60000);
    for (const auto* t : {&end.submitted_at(), &end.started_at(), &end.finished_at()}) with_nanos += t->nanos() != 0;
  }
  // 12 stamps: all of them on a whole second is a one-in-10^36 event.
  EXPECT_GT(with_nanos, 0) << "every time stamp falls on a whole second";
}

TEST_F(JobManagerTest, InvalidScenarioNamesEveryFieldPath) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Scenario s = paper_proto(core::Preset::baseline);
  s.mutable_simulation()->set_dt(-1.0);
  s.mutable_walls(0)->set_restitution(2.0);
  v1::Job job;
  const Status st = m().submit(s, "", job);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(st, "simulation.dt")) << dump(st);
  EXPECT_TRUE(has_issue(st, "walls[0].restitution")) << dump(st);
  // Nothing was queued.
  v1::ListJobsResponse all;
  ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 0, "", all).ok());
  EXPECT_EQ(all.jobs_size(), 0);
  // check() says the same without submitting.
  const Status chk = m().check(s);
  EXPECT_EQ(chk.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(chk, "simulation.dt")) << dump(chk);
  EXPECT_TRUE(m().check(paper_proto(core::Preset::baseline)).ok());
}

TEST_F(JobManagerTest, MissingTrajectoryIsInvalid) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Scenario s = paper_proto(core::Preset::baseline);
  s.clear_trajectory();
  v1::Job job;
  const Status st = m().submit(s, "", job);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(st, "trajectory")) << dump(st);
}

TEST_F(JobManagerTest, DurationOverTheServerLimitIsInvalid) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Scenario s = long_proto();
  s.mutable_simulation()->set_duration(601.0);  // Limits.max_duration defaults to 600 s
  v1::Job job;
  const Status st = m().submit(s, "", job);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(st, "simulation.duration", "600")) << dump(st);
  EXPECT_FALSE(has_issue(st, "simulation.dt")) << dump(st);
  // At the limit it is accepted (then cancelled at once).
  s.mutable_simulation()->set_duration(600.0);
  const Status ok = m().check(s);
  EXPECT_TRUE(ok.ok()) << dump(ok);
}

TEST(JobManagerLimits, ConfiguredLimitsNameTheirFields) {
  auto store = open_store(":memory:");
  ASSERT_NE(store, nullptr);
  JobManagerOptions o = options(1);
  o.limits.max_duration = 1.0;
  o.limits.max_steps = 500;
  o.limits.max_samples = 100;
  JobManager m(*store, o);
  m.start();
  v1::Job job;
  // The paper's 2 s at 1 kHz, every period sampled: all three limits.
  const Status st = m.submit(paper_proto(core::Preset::baseline), "", job);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(st, "simulation.duration")) << dump(st);
  EXPECT_TRUE(has_issue(st, "simulation.dt")) << dump(st);
  EXPECT_TRUE(has_issue(st, "simulation.sample_every")) << dump(st);
  // Within them it runs.
  v1::Scenario small = paper_proto(core::Preset::baseline);
  small.mutable_simulation()->set_duration(0.2);
  small.mutable_simulation()->set_sample_every(10);
  const Status ok = m.submit(small, "", job);
  ASSERT_TRUE(ok.ok()) << dump(ok);
  const v1::Job done = wait_terminal(m, job.job_id());
  EXPECT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error();
  EXPECT_EQ(done.summary().end_reason(), v1::END_REASON_DURATION);
}

TEST(JobManagerLimits, ResultBytesScenarioBytesAndPacedWallTime) {
  auto store = open_store(":memory:");
  ASSERT_NE(store, nullptr);
  JobManagerOptions o = options(1);
  o.limits.max_result_bytes = 100000;  // ~ 1000 samples of a 3-link arm
  o.limits.max_scenario_bytes = 2000;
  o.limits.max_paced_seconds = 10;
  JobManager m(*store, o);
  m.start();
  v1::Job job;
  Status st = m.submit(paper_proto(core::Preset::baseline), "", job);  // 1184 samples
  EXPECT_TRUE(has_issue(st, "simulation.sample_every")) << dump(st);
  EXPECT_NE(dump(st).find("--max-result-bytes"), std::string::npos) << dump(st);
  v1::Scenario big = paper_proto(core::Preset::baseline);
  big.mutable_simulation()->set_sample_every(10);
  big.set_name(std::string(5000, 'x'));
  st = m.submit(big, "", job);
  EXPECT_NE(dump(st).find("bytes, more than this server's limit of 2000"), std::string::npos) << dump(st);
  v1::Scenario paced = paper_proto(core::Preset::baseline);
  paced.mutable_simulation()->set_sample_every(10);
  paced.mutable_stream()->set_realtime_factor(0.01);  // 2 s simulated → 200 s of wall time
  st = m.submit(paced, "", job);
  EXPECT_TRUE(has_issue(st, "stream.realtime_factor")) << dump(st);
}

// ---------------------------------------------------------------- idempotency

TEST_F(JobManagerTest, IdempotencyKeyReturnsTheSameJob) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  const v1::Scenario s = paper_proto(core::Preset::baseline);
  v1::Job first, again, other;
  ASSERT_TRUE(m().submit(s, "retry-1", first).ok());
  ASSERT_TRUE(m().submit(s, "retry-1", again).ok());
  EXPECT_EQ(again.job_id(), first.job_id());
  EXPECT_EQ(again.idempotency_key(), "retry-1");
  // The hash is of the fully specified scenario: leaving a default out is
  // the same scenario.
  v1::Scenario implicit = s;
  implicit.mutable_simulation()->clear_dt();  // default 0.001, the paper's
  ASSERT_TRUE(m().submit(implicit, "retry-1", again).ok());
  EXPECT_EQ(again.job_id(), first.job_id());
  // Another key is another job.
  ASSERT_TRUE(m().submit(s, "retry-2", other).ok());
  EXPECT_NE(other.job_id(), first.job_id());
  EXPECT_EQ(other.scenario_hash(), first.scenario_hash());
  // No key: always a new job.
  v1::Job n1, n2;
  ASSERT_TRUE(m().submit(s, "", n1).ok());
  ASSERT_TRUE(m().submit(s, "", n2).ok());
  EXPECT_NE(n1.job_id(), n2.job_id());
  v1::ListJobsResponse all;
  ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 0, "", all).ok());
  EXPECT_EQ(all.jobs_size(), 4);
}

TEST_F(JobManagerTest, IdempotencyKeyWithAnotherScenarioIsAPreconditionFailure) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Job first, second;
  ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "k", first).ok());
  const Status st = m().submit(paper_proto(core::Preset::proposed), "k", second);
  EXPECT_EQ(st.code, Code::failed_precondition);
  EXPECT_NE(st.message.find("'k'"), std::string::npos) << st.message;
  EXPECT_NE(st.message.find(first.job_id()), std::string::npos) << st.message;
  // Other stream options are another scenario too; the defaults written out are not.
  v1::Scenario quiet = paper_proto(core::Preset::baseline);
  quiet.mutable_stream()->set_enabled(false);
  EXPECT_EQ(m().submit(quiet, "k", second).code, Code::failed_precondition);
  v1::Scenario written = paper_proto(core::Preset::baseline);
  written.mutable_stream()->set_enabled(true);
  ASSERT_TRUE(m().submit(written, "k", second).ok());
  EXPECT_EQ(second.job_id(), first.job_id());
}

TEST_F(JobManagerTest, OverlongIdempotencyKeyIsInvalid) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Job job;
  const Status st = m().submit(paper_proto(core::Preset::baseline), std::string(129, 'k'), job);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(st, "idempotency_key", "128")) << dump(st);
  EXPECT_TRUE(m().submit(paper_proto(core::Preset::baseline), std::string(128, 'k'), job).ok());
}

// ---------------------------------------------------------------- queue and cancel

TEST_F(JobManagerTest, FullQueueIsResourceExhausted) {
  ASSERT_NO_FATAL_FAILURE(start(options(/*workers=*/1, /*queue_capacity=*/1)));
  v1::Job running, queued, rejected;
  ASSERT_TRUE(m().submit(long_proto(), "", running).ok());
  ASSERT_EQ(wait_running(m(), running.job_id()).state(), v1::JOB_STATE_RUNNING);
  ASSERT_TRUE(m().submit(long_proto(), "", queued).ok());
  EXPECT_EQ(m().queued(), 1u);
  EXPECT_EQ(m().running(), 1u);
  const Status st = m().submit(paper_proto(core::Preset::baseline), "", rejected);
  EXPECT_EQ(st.code, Code::resource_exhausted);
  EXPECT_NE(st.message.find("(1 queued"), std::string::npos) << st.message;  // the capacity

  v1::Job c;
  ASSERT_TRUE(m().cancel(queued.job_id(), c).ok());
  EXPECT_EQ(c.state(), v1::JOB_STATE_CANCELLED);
  ASSERT_TRUE(m().cancel(running.job_id(), c).ok());
  EXPECT_EQ(wait_terminal(m(), running.job_id()).state(), v1::JOB_STATE_CANCELLED);
  // Room again.
  EXPECT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", rejected).ok());
}

TEST_F(JobManagerTest, CancelQueuedJobIsImmediate) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Job running, queued;
  ASSERT_TRUE(m().submit(long_proto(), "", running).ok());
  ASSERT_EQ(wait_running(m(), running.job_id()).state(), v1::JOB_STATE_RUNNING);
  ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", queued).ok());
  ASSERT_EQ(queued.state(), v1::JOB_STATE_QUEUED);

  v1::Job c;
  ASSERT_TRUE(m().cancel(queued.job_id(), c).ok());
  EXPECT_EQ(c.state(), v1::JOB_STATE_CANCELLED);  // at once, in the reply
  EXPECT_EQ(c.summary().end_reason(), v1::END_REASON_CANCELLED);
  EXPECT_FALSE(c.error().empty());
  EXPECT_TRUE(c.has_finished_at());
  EXPECT_FALSE(c.has_started_at());
  v1::Job got;
  ASSERT_TRUE(m().get(queued.job_id(), got).ok());
  EXPECT_EQ(got.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(m().queued(), 0u);
  // Its result: empty, with the job's summary.
  std::shared_ptr<const v1::Result> result;
  ASSERT_TRUE(m().result(queued.job_id(), result).ok());
  ASSERT_NE(result, nullptr);
  EXPECT_EQ(result->summary().end_reason(), v1::END_REASON_CANCELLED);
  EXPECT_EQ(sample_rows(*result), 0);
  // Cancelling again changes nothing.
  ASSERT_TRUE(m().cancel(queued.job_id(), c).ok());
  EXPECT_EQ(c.state(), v1::JOB_STATE_CANCELLED);

  ASSERT_TRUE(m().cancel(running.job_id(), c).ok());
  EXPECT_EQ(wait_terminal(m(), running.job_id()).state(), v1::JOB_STATE_CANCELLED);
}

TEST_F(JobManagerTest, CancelRunningJobKeepsAPartialResult) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Job job;
  ASSERT_TRUE(m().submit(long_proto(), "", job).ok());
  const v1::Job running = wait_running_with_progress(m(), job.job_id());
  ASSERT_EQ(running.state(), v1::JOB_STATE_RUNNING);
  ASSERT_GT(running.progress(), 0.0);
  ASSERT_LT(running.progress(), 1.0);

  std::shared_ptr<const v1::Result> result;
  EXPECT_EQ(m().result(job.job_id(), result).code, Code::failed_precondition);

  v1::Job c;
  ASSERT_TRUE(m().cancel(job.job_id(), c).ok());
  const v1::Job done = wait_terminal(m(), job.job_id());
  ASSERT_EQ(done.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(done.error(), "cancelled by request");
  EXPECT_FALSE(done.cancelled_by_shutdown());
  EXPECT_EQ(done.summary().end_reason(), v1::END_REASON_CANCELLED);
  EXPECT_GT(done.sim_time(), 0.0);
  EXPECT_LT(done.sim_time(), 500.0);

  ASSERT_TRUE(m().result(job.job_id(), result).ok());
  ASSERT_NE(result, nullptr);
  EXPECT_EQ(result->summary().end_reason(), v1::END_REASON_CANCELLED);
  ASSERT_GT(sample_rows(*result), 0);  // progress was reported, so samples were taken
  EXPECT_LT(last_sample_time(*result), 500.0);
  EXPECT_LT(result->summary().end_time(), 500.0);
  EXPECT_EQ(result->summary().end_time(), done.sim_time());
  EXPECT_EQ(m().running(), 0u);
}

TEST_F(JobManagerTest, CancelFinishedJobChangesNothing) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Job job;
  ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", job).ok());
  const v1::Job done = wait_terminal(m(), job.job_id());
  ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED);
  v1::Job c;
  ASSERT_TRUE(m().cancel(job.job_id(), c).ok());
  EXPECT_EQ(c.SerializeAsString(), done.SerializeAsString());
}

// ---------------------------------------------------------------- restart
TEST_F(RestartTest, DamagedRowsAnswerDataLossAndAreCountedAtStart) {
  {
    auto store = open_store(path_);
    JobStore::Transaction tx(*store);
    const v1::Scenario a = paper_proto(core::Preset::baseline);
    v1::Job done = stored_job(sid_ + "-00000003", v1::JOB_STATE_SUCCEEDED, a);
    ASSERT_TRUE(tx.put_job(3, done, &a));
    v1::Result r;
    r.mutable_summary()->set_scenario_name("x");
    ASSERT_TRUE(tx.put_result(done.job_id(), r));
    ASSERT_TRUE(tx.commit());
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "UPDATE jobs SET job = x'ffffffff' WHERE seq = 2; "
                         "UPDATE results SET result = x'ffffffff' WHERE job_id LIKE '%-00000003';",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  auto store = open_store(path_);
  ASSERT_NE(store, nullptr);
  JobManager m(*store, options(1));
  const std::string log = m.start();
  EXPECT_NE(log.find("3 job(s), 1 re-queued, 0 marked interrupted, 1 damaged"), std::string::npos) << log;
  v1::Job job;
  const Status lost = m.get(queued_id_, job);
  EXPECT_EQ(lost.code, Code::data_loss);
  EXPECT_NE(lost.message.find("does not parse (damaged)"), std::string::npos) << lost.message;
  v1::ListJobsResponse page;
  ASSERT_TRUE(m.list(v1::JOB_STATE_UNSPECIFIED, 10, "", page).ok());
  EXPECT_EQ(page.jobs_size(), 3) << "listed, not skipped";
  std::shared_ptr<const v1::Result> result;
  const Status lost_result = m.result(sid_ + "-00000003", result);
  EXPECT_EQ(lost_result.code, Code::data_loss) << lost_result.message;
  EXPECT_EQ(wait_terminal(m, running_id_).state(), v1::JOB_STATE_SUCCEEDED);
}

// A damaged row is left as it is for inspection: retention neither counts
// nor deletes it (--retain-jobs 1: of the three finished jobs the two that
// ended first go; the damaged one still answers DATA_LOSS).
TEST_F(RestartTest, RetentionLeavesADamagedRowAlone) {
  {
    auto store = open_store(path_);
    JobStore::Transaction tx(*store);
    const v1::Scenario a = paper_proto(core::Preset::baseline);
    for (int seq = 3; seq <= 4; ++seq) {
      v1::Job done = stored_job(sid_ + "-0000000" + std::to_string(seq), v1::JOB_STATE_SUCCEEDED, a);
      done.mutable_finished_at()->set_seconds(1000 + seq);
      ASSERT_TRUE(tx.put_job(seq, done, &a));
    }
    ASSERT_TRUE(tx.commit());
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE jobs SET job = x'ffffffff' WHERE seq = 2;", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  auto store = open_store(path_);
  ASSERT_NE(store, nullptr);
  JobManagerOptions o = options(1);
  o.retain_jobs = 1;
  o.on_restart = OnRestart::fail;  // the running one ends FAILED at the start, the newest end
  JobManager m(*store, o);
  m.start();
  v1::Job job;
  for (int i = 0; i < 6000 && m.get(sid_ + "-00000004", job).ok(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(m.get(sid_ + "-00000003", job).code, Code::not_found);
  EXPECT_EQ(m.get(sid_ + "-00000004", job).code, Code::not_found);
  EXPECT_EQ(m.get(queued_id_, job).code, Code::data_loss) << "the damaged row went";
  ASSERT_TRUE(m.get(running_id_, job).ok());
  EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
}

TEST_F(RestartTest, RequeueRunsInterruptedJobsAgain) {
  auto store = open_store(path_);
  ASSERT_NE(store, nullptr);
  ASSERT_EQ(store->server_id(), sid_);
  {
    JobManagerOptions o = options(2);
    o.on_restart = OnRestart::requeue;
    JobManager m(*store, o);
    const std::string log = m.start();
    EXPECT_NE(log.find("2 re-queued"), std::string::npos) << log;
    const core::Preset presets[] = {core::Preset::baseline, core::Preset::proposed};
    const std::string ids[] = {running_id_, queued_id_};
    for (int i = 0; i < 2; ++i) {
      const v1::Job done = wait_terminal(m, ids[i]);
      EXPECT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << ids[i] << ": " << done.error();
      std::shared_ptr<const v1::Result> result;
      ASSERT_TRUE(m.result(ids[i], result).ok());
      ASSERT_TRUE(result->summary().has_first_impact());
      EXPECT_EQ(result->summary().first_impact().impulse(),
                core::simulate(core::paper_scenario(presets[i])).summary.first_impact->impulse);
    }
    // New jobs continue the numbering.
    v1::Job next;
    ASSERT_TRUE(m.submit(paper_proto(core::Preset::min_norm), "", next).ok());
    EXPECT_EQ(next.job_id(), sid_ + "-00000003");
    EXPECT_EQ(wait_terminal(m, next.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  }
  // And the store has their final states.
  store.reset();
  store = open_store(path_);
  ASSERT_NE(store, nullptr);
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 3u);
  for (const auto& j : jobs) {
    EXPECT_EQ(j.job.state(), v1::JOB_STATE_SUCCEEDED) << j.job.job_id();
    EXPECT_TRUE(store->get_result(j.job.job_id()).has_value()) << j.job.job_id();
  }
}

TEST_F(RestartTest, FailMarksInterruptedJobs) {
  auto store = open_store(path_);
  ASSERT_NE(store, nullptr);
  {
    JobManagerOptions o = options(1);
    o.on_restart = OnRestart::fail;
    JobManager m(*store, o);
    const std::string log = m.start();
    EXPECT_NE(log.find("2 marked interrupted"), std::string::npos) << log;
    for (const std::string& id : {running_id_, queued_id_}) {
      v1::Job job;
      ASSERT_TRUE(m.get(id, job).ok());
      EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
      EXPECT_EQ(job.error().rfind("interrupted", 0), 0u) << job.error();
      EXPECT_EQ(job.summary().end_reason(), v1::END_REASON_FAILED);
      // Its summary says so too (review: a blank failure and no name).
      EXPECT_EQ(job.summary().failure().kind(), v1::FAILURE_KIND_INTERRUPTED);
      EXPECT_EQ(job.summary().failure().message(), job.error());
      EXPECT_EQ(job.summary().scenario_name(), job.scenario_name());
      EXPECT_FALSE(job.scenario_name().empty());
      // A lost run is counted with --on-restart fail too (review: 0).
      EXPECT_EQ(job.interrupted_runs(), id == running_id_ ? 1u : 0u) << id;
      std::shared_ptr<const v1::Result> result;
      ASSERT_TRUE(m.result(id, result).ok());
      EXPECT_EQ(result->summary().end_reason(), v1::END_REASON_FAILED);
      EXPECT_EQ(sample_rows(*result), 0);
    }
    EXPECT_EQ(m.queued(), 0u);
  }
  store.reset();
  store = open_store(path_);
  ASSERT_NE(store, nullptr);
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 2u);
  for (const auto& j : jobs) {
    EXPECT_EQ(j.job.state(), v1::JOB_STATE_FAILED);
    EXPECT_EQ(j.job.error().rfind("interrupted", 0), 0u) << j.job.error();
  }
}

// A run lost with the server is counted whether the store's row says
// RUNNING or only the running marks do (the row is written lazily: a job
// that took its server down at once reads QUEUED); a job only queued counts
// nothing. At --max-interrupted-runs the job ends FAILED; the marks are
// forgotten once the counts are durable.
TEST_F(RestartTest, LostRunsAreCountedFromTheRowOrTheMarksAndTheLastOneFails) {
  const std::string waiting_id = sid_ + "-00000003";
  {
    auto store = open_store(path_);
    ASSERT_NE(store, nullptr);
    const v1::Scenario c = paper_proto(core::Preset::min_norm);
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(3, stored_job(waiting_id, v1::JOB_STATE_QUEUED, c), &c));
    ASSERT_TRUE(tx.commit());
    RunningMarks dead;  // what the dead server had marked: the queued row's job
    std::string error;
    ASSERT_TRUE(dead.open(store->running_marks_path(), error)) << error;
    dead.mark(1, queued_id_);
  }
  auto store = open_store(path_);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->running_marks_path(), path_ + ".running");
  {
    JobManagerOptions o = options(1);
    o.max_interrupted_runs = 1;
    JobManager m(*store, o);
    const std::string log = m.start();
    EXPECT_NE(log.find("3 job(s), 1 re-queued, 2 marked interrupted"), std::string::npos) << log;
    for (const std::string& id : {running_id_, queued_id_}) {
      v1::Job job;
      ASSERT_TRUE(m.get(id, job).ok());
      EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED) << id;
      EXPECT_EQ(job.interrupted_runs(), 1u) << id;
      EXPECT_EQ(job.error(), "interrupted: its server (or replica) stopped while it ran, 1 time(s); a job that "
                             "may take its server down is not run again (--max-interrupted-runs 1)");
      EXPECT_EQ(job.summary().failure().kind(), v1::FAILURE_KIND_INTERRUPTED);
      EXPECT_EQ(job.summary().failure().message(), job.error());
    }
    {
      // Forgotten (the one worker may have marked the job it runs now).
      RunningMarks now;
      std::string error;
      ASSERT_TRUE(now.open(path_ + ".running", error)) << error;
      EXPECT_EQ(now.left_running().count(queued_id_), 0u);
      EXPECT_LE(now.left_running().size(), 1u);
    }
    const v1::Job waited = wait_terminal(m, waiting_id);
    EXPECT_EQ(waited.state(), v1::JOB_STATE_SUCCEEDED);
    EXPECT_EQ(waited.interrupted_runs(), 0u);
  }
  store.reset();
  store = open_store(path_);
  ASSERT_NE(store, nullptr);
  for (const StoredJob& j : store->load_jobs()) {
    if (j.job.job_id() != waiting_id) {
      EXPECT_EQ(j.job.state(), v1::JOB_STATE_FAILED) << "durable";
    }
  }
}

// Jobs with lost runs run one at a time, beside any number of others: a job
// that takes its server down must not count its lost runs against the jobs
// that happen to run beside it (review: an innocent job re-queued with a
// poison one ran beside it after every crash, and failed with it).
TEST(JobManagerRestart, JobsWithLostRunsRunOneAtATime) {
  TempDir tmp;
  ASSERT_TRUE(tmp.ok());
  const std::string path = tmp.file("jobs.db");
  std::string sid;
  {
    auto store = open_store(path);
    ASSERT_NE(store, nullptr);
    sid = store->server_id();
    const v1::Scenario s = long_proto();
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, stored_job(sid + "-00000001", v1::JOB_STATE_RUNNING, s), &s));
    ASSERT_TRUE(tx.put_job(2, stored_job(sid + "-00000002", v1::JOB_STATE_RUNNING, s), &s));
    ASSERT_TRUE(tx.commit());
  }
  auto store = open_store(path);
  ASSERT_NE(store, nullptr);
  JobManager m(*store, options(3));
  m.start();
  const std::string first = sid + "-00000001", second = sid + "-00000002";
  EXPECT_EQ(wait_running(m, first).interrupted_runs(), 1u);
  v1::Job fresh;
  ASSERT_TRUE(m.submit(long_proto(), "", fresh).ok());
  EXPECT_EQ(wait_running(m, fresh.job_id()).state(), v1::JOB_STATE_RUNNING) << "an ordinary job runs beside it";
  v1::Job other;
  ASSERT_TRUE(m.get(second, other).ok());
  EXPECT_EQ(other.state(), v1::JOB_STATE_QUEUED) << "a worker is free, but another job with lost runs is running";
  v1::Job c;
  ASSERT_TRUE(m.cancel(first, c).ok());
  EXPECT_EQ(wait_terminal(m, first).state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(wait_running(m, second).state(), v1::JOB_STATE_RUNNING) << "its turn";
  ASSERT_TRUE(m.cancel(second, c).ok());
  ASSERT_TRUE(m.cancel(fresh.job_id(), c).ok());
}

// Under the bound, a lost run is counted and the job runs again.
TEST_F(RestartTest, ALostRunUnderTheBoundRunsAgainCounted) {
  auto store = open_store(path_);
  ASSERT_NE(store, nullptr);
  JobManager m(*store, options(1));  // the default bound, 3
  m.start();
  const v1::Job again = wait_terminal(m, running_id_);
  EXPECT_EQ(again.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(again.interrupted_runs(), 1u);
  EXPECT_EQ(wait_terminal(m, queued_id_).interrupted_runs(), 0u);
}

TEST(JobManagerRestart, FinishedJobsAndResultsAreServedUnchanged) {
  TempDir tmp;
  ASSERT_TRUE(tmp.ok());
  const std::string path = tmp.file("state/jobs.db");
  std::string done_id, cancelled_id, sweep_id;
  std::string done_bytes, done_result_bytes, cancelled_bytes, cancelled_result_bytes, sweep_bytes;
  {
    auto store = open_store(path);
    ASSERT_NE(store, nullptr);
    JobManager m(*store, options(1));
    m.start();
    v1::Job job;
    ASSERT_TRUE(m.submit(paper_proto(core::Preset::baseline), "once", job).ok());
    done_id = job.job_id();
    const v1::Job done = wait_terminal(m, done_id);
    ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED);
    done_bytes = done.SerializeAsString();
    std::shared_ptr<const v1::Result> result;
    ASSERT_TRUE(m.result(done_id, result).ok());
    done_result_bytes = result->SerializeAsString();

    // A long one, cancelled while running.
    ASSERT_TRUE(m.submit(long_proto(), "", job).ok());
    cancelled_id = job.job_id();
    ASSERT_EQ(wait_running(m, cancelled_id).state(), v1::JOB_STATE_RUNNING);
    ASSERT_TRUE(m.cancel(cancelled_id, job).ok());
    const v1::Job cancelled = wait_terminal(m, cancelled_id);
    ASSERT_EQ(cancelled.state(), v1::JOB_STATE_CANCELLED);
    cancelled_bytes = cancelled.SerializeAsString();
    ASSERT_TRUE(m.result(cancelled_id, result).ok());
    cancelled_result_bytes = result->SerializeAsString();

    v1::SubmitSweepRequest req;
    *req.mutable_scenario() = paper_proto(core::Preset::baseline);
    v1::SweepAxis* dt = req.add_axes();
    dt->set_path("simulation.dt");
    dt->add_values("0.001");
    dt->add_values("0.002");
    v1::Sweep sweep;
    ASSERT_TRUE(m.submit_sweep(req, sweep).ok());
    sweep_id = sweep.sweep_id();
    sweep = wait_sweep(m, sweep);
    ASSERT_EQ(sweep.finished(), 2);
    sweep_bytes = sweep.SerializeAsString();
  }
  auto store = open_store(path);
  ASSERT_NE(store, nullptr);
  JobManager m(*store, options(1));
  const std::string log = m.start();
  EXPECT_NE(log.find("0 re-queued"), std::string::npos) << log;
  v1::Job job;
  ASSERT_TRUE(m.get(done_id, job).ok());
  EXPECT_EQ(job.SerializeAsString(), done_bytes);
  std::shared_ptr<const v1::Result> result;
  ASSERT_TRUE(m.result(done_id, result).ok());
  EXPECT_EQ(result->SerializeAsString(), done_result_bytes);
  ASSERT_TRUE(m.get(cancelled_id, job).ok());
  EXPECT_EQ(job.SerializeAsString(), cancelled_bytes);
  ASSERT_TRUE(m.result(cancelled_id, result).ok());
  EXPECT_EQ(result->summary().end_reason(), v1::END_REASON_CANCELLED);
  EXPECT_EQ(result->SerializeAsString(), cancelled_result_bytes);
  v1::Sweep sweep;
  ASSERT_TRUE(m.get_sweep(sweep_id, sweep).ok());
  EXPECT_EQ(sweep.SerializeAsString(), sweep_bytes);
  // The idempotency key survives too.
  ASSERT_TRUE(m.submit(paper_proto(core::Preset::baseline), "once", job).ok());
  EXPECT_EQ(job.job_id(), done_id);
  EXPECT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(m.submit(paper_proto(core::Preset::proposed), "once", job).code,
            Code::failed_precondition);
}

// ---------------------------------------------------------------- drain

TEST(JobManagerDrain, CancelsRunningAndQueuedJobsAndRefusesNewWork) {
  TempDir tmp;
  ASSERT_TRUE(tmp.ok());
  const std::string path = tmp.file("jobs.db");
  std::string running_id, queued_id;
  {
    auto store = open_store(path);
    ASSERT_NE(store, nullptr);
    JobManager m(*store, options(1));
    m.start();
    v1::Job job;
    ASSERT_TRUE(m.submit(long_proto(), "", job).ok());
    running_id = job.job_id();
    ASSERT_EQ(wait_running(m, running_id).state(), v1::JOB_STATE_RUNNING);
    ASSERT_TRUE(m.submit(long_proto(), "", job).ok());
    queued_id = job.job_id();
    EXPECT_FALSE(m.draining());

    m.drain(0ms);  // no grace: cancel at once

    EXPECT_TRUE(m.draining());
    EXPECT_EQ(m.running(), 0u);
    EXPECT_EQ(m.queued(), 0u);
    ASSERT_TRUE(m.get(running_id, job).ok());
    EXPECT_EQ(job.state(), v1::JOB_STATE_CANCELLED);
    EXPECT_NE(job.error().find("shut down"), std::string::npos) << job.error();
    EXPECT_TRUE(job.cancelled_by_shutdown()) << "typed, for clients that resubmit elsewhere";
    std::shared_ptr<const v1::Result> result;
    ASSERT_TRUE(m.result(running_id, result).ok());
    EXPECT_EQ(result->summary().end_reason(), v1::END_REASON_CANCELLED);
    ASSERT_TRUE(m.get(queued_id, job).ok());
    EXPECT_EQ(job.state(), v1::JOB_STATE_CANCELLED);
    EXPECT_NE(job.error().find("before it started"), std::string::npos) << job.error();
    EXPECT_TRUE(job.cancelled_by_shutdown());

    // Refused as draining: a reason the service signals, not only a code.
    const Status st = m.submit(paper_proto(core::Preset::baseline), "", job);
    EXPECT_EQ(st.code, Code::unavailable);
    EXPECT_EQ(st.reason, Reason::draining);
    v1::Sweep sweep;
    const Status sweep_st = m.submit_sweep(dt_by_preset_sweep(), sweep);
    EXPECT_EQ(sweep_st.code, Code::unavailable);
    EXPECT_EQ(sweep_st.reason, Reason::draining);
    // Queries still answer; their errors carry no draining reason.
    EXPECT_EQ(m.get("j-missing", job).reason, Reason::unspecified);
    v1::ListJobsResponse all;
    ASSERT_TRUE(m.list(v1::JOB_STATE_CANCELLED, 0, "", all).ok());
    EXPECT_EQ(all.jobs_size(), 2);
  }
  // Everything was persisted.
  auto store = open_store(path);
  ASSERT_NE(store, nullptr);
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 2u);
  for (const auto& j : jobs) EXPECT_EQ(j.job.state(), v1::JOB_STATE_CANCELLED) << j.job.job_id();
  const auto stored = store->get_result(running_id);
  ASSERT_TRUE(stored.has_value());
  EXPECT_EQ(stored->summary().end_reason(), v1::END_REASON_CANCELLED);
}

TEST(JobManagerDrain, GraceLetsARunningJobFinish) {
  auto store = open_store(":memory:");
  ASSERT_NE(store, nullptr);
  JobManager m(*store, options(1));
  m.start();
  v1::Job job;
  ASSERT_TRUE(m.submit(paper_proto(core::Preset::baseline), "", job).ok());
  ASSERT_NE(wait_running(m, job.job_id()).state(), v1::JOB_STATE_QUEUED);
  m.drain(kPatience);  // the paper run needs far less
  ASSERT_TRUE(m.get(job.job_id(), job).ok());
  EXPECT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.error();
  const Status refused = m.submit(paper_proto(core::Preset::baseline), "", job);
  EXPECT_EQ(refused.code, Code::unavailable);
  EXPECT_EQ(refused.reason, Reason::draining);
}

TEST_F(JobManagerTest, RefusalsOtherThanDrainingHaveNoReason) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Job job;
  EXPECT_EQ(m().get("j-missing", job).reason, Reason::unspecified);
  v1::Scenario bad = paper_proto(core::Preset::baseline);
  bad.mutable_simulation()->set_dt(-1.0);
  const Status invalid = m().submit(bad, "", job);
  EXPECT_EQ(invalid.code, Code::invalid_argument);
  EXPECT_EQ(invalid.reason, Reason::unspecified);
}

// ---------------------------------------------------------------- known bugs
//
// Each of these fails against the current job manager (see the comments);
// they are disabled so that the suite stays green, and are meant to be
// enabled together with the fix. Run them with --gtest_also_run_disabled_tests.

// A second JobManager on the same (still open) JobStore numbers its jobs from
// JobStore::max_seq(), which is only read when the store is opened: it hands
// out job ids that already exist, and the store's upsert on seq then keeps
// the old job's scenario under the new job.
TEST(JobManagerFixedBugs, SecondManagerOnTheSameStoreContinuesTheNumbering) {
  auto store = open_store(":memory:");
  ASSERT_NE(store, nullptr);
  std::string first;
  {
    JobManager m(*store, options(1));
    m.start();
    v1::Job job;
    ASSERT_TRUE(m.submit(paper_proto(core::Preset::baseline), "", job).ok());
    first = job.job_id();
    ASSERT_EQ(wait_terminal(m, first).state(), v1::JOB_STATE_SUCCEEDED);
  }
  std::string second;
  {
    JobManager m(*store, options(1));
    m.start();
    v1::Job job;
    ASSERT_TRUE(m.submit(paper_proto(core::Preset::proposed), "", job).ok());
    second = job.job_id();
    EXPECT_NE(second, first);
    ASSERT_TRUE(terminal(wait_terminal(m, second).state()));
  }
  // Both jobs are in the store, each with its own scenario.
  const auto jobs = store->load_jobs();
  EXPECT_EQ(jobs.size(), 2u);
  for (const auto& j : jobs) {
    core::Scenario c;
    ASSERT_TRUE(schema::to_core(j.scenario, c).empty());
    EXPECT_EQ(j.job.scenario_hash(), scenario_hash(c)) << j.job.job_id();
  }
}

// enqueue() announces QUEUED to the listener after the job is on the queue,
// so a worker can announce RUNNING and even SUCCEEDED first: the live state
// then ends on QUEUED for a finished job. A race: with 300 zero-duration jobs
// it fails in most runs, not all.
class OrderListener : public JobListener {
 public:
  void on_job(const v1::Job& job) override {
    std::lock_guard<std::mutex> lock(mu);
    states[job.job_id()].push_back(job.state());
  }
  std::mutex mu;
  std::map<std::string, std::vector<v1::JobState>> states;
};

TEST(JobManagerFixedBugs, ListenerSeesStatesInOrder) {
  auto store = open_store(":memory:");
  ASSERT_NE(store, nullptr);
  OrderListener listener;
  {
    JobManager m(*store, options(2), &listener);
    m.start();
    v1::Scenario s = paper_proto(core::Preset::baseline);
    s.mutable_simulation()->set_duration(0.0);
    std::vector<std::string> ids;
    for (int i = 0; i < 300; ++i) {
      v1::Job job;
      ASSERT_TRUE(m.submit(s, "", job).ok());
      ids.push_back(job.job_id());
    }
    for (const auto& id : ids) ASSERT_TRUE(terminal(wait_terminal(m, id).state()));
    m.drain(kPatience);
  }
  std::lock_guard<std::mutex> lock(listener.mu);
  ASSERT_EQ(listener.states.size(), 300u);
  int out_of_order = 0;
  const std::vector<v1::JobState> expected = {v1::JOB_STATE_QUEUED, v1::JOB_STATE_RUNNING,
                                              v1::JOB_STATE_SUCCEEDED};
  for (const auto& [id, seen] : listener.states)
    if (seen != expected) ++out_of_order;
  EXPECT_EQ(out_of_order, 0) << "of 300 jobs were announced out of order";
}

// ---------------------------------------------------------------- CPU budget (issue 12)

TEST_F(JobManagerTest, AJobOverItsWallTimeLimitFailsWithItsPartialResult) {
  JobManagerOptions o = options(1);
  o.max_job_seconds = 0.2;  // long_proto needs seconds
  start(o);
  v1::Job job;
  ASSERT_TRUE(m().submit(long_proto(), "", job).ok());
  job = wait_terminal(m(), job.job_id());
  ASSERT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(job.summary().failure().kind(), v1::FAILURE_KIND_TIME_LIMIT);
  EXPECT_NE(job.error().find("time limit"), std::string::npos) << job.error();
  EXPECT_GT(job.summary().steps(), 0);
  EXPECT_LT(job.summary().end_time(), 500.0);
  std::shared_ptr<const v1::Result> r;
  ASSERT_TRUE(m().result(job.job_id(), r).ok());
  EXPECT_GT(schema::rows(r->columns()), 0) << "the partial result is kept";
}

TEST_F(JobManagerTest, PacedJobsTakeAtMostTheirShareOfTheWorkersAndOrdinaryJobsProgress) {
  JobManagerOptions o = options(2);
  o.max_paced_workers = 1;
  start(o);
  // Two paced jobs that would take hours of wall time each.
  v1::Scenario paced = long_proto();
  paced.mutable_stream()->set_realtime_factor(0.2);  // 2500 s each, within --max-paced-seconds
  v1::Job a, b, ordinary;
  ASSERT_TRUE(m().submit(paced, "", a).ok());
  ASSERT_TRUE(m().submit(paced, "", b).ok());
  wait_running(m(), a.job_id());
  ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", ordinary).ok());
  // The ordinary job runs on the other worker and finishes while both paced
  // jobs are still there: one running, one waiting for the paced worker.
  ordinary = wait_terminal(m(), ordinary.job_id());
  EXPECT_EQ(ordinary.state(), v1::JOB_STATE_SUCCEEDED);
  ASSERT_TRUE(m().get(a.job_id(), a).ok());
  ASSERT_TRUE(m().get(b.job_id(), b).ok());
  EXPECT_EQ(a.state(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(b.state(), v1::JOB_STATE_QUEUED) << "a second paced job waits for the paced worker";
  // Cancelling the first lets the second run.
  ASSERT_TRUE(m().cancel(a.job_id(), a).ok());
  b = wait_running(m(), b.job_id());
  EXPECT_EQ(b.state(), v1::JOB_STATE_RUNNING);
  ASSERT_TRUE(m().cancel(b.job_id(), b).ok());
}

}  // namespace
}  // namespace impactsim::server
