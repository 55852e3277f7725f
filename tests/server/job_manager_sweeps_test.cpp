// The job manager's sweeps (job_manager_sweeps.cpp): rows equal to
// in-process runs, a sweep refused whole (an invalid point, axes, sizes,
// the queue's room), and sweep ids that survive a restart.
#include <gtest/gtest.h>

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <chrono>
#include <string>
#include <atomic>
#include <thread>
#include <vector>

#include "impactsim/schema/convert.hpp"
#include "job_manager.hpp"
#include "support/job_manager_fixtures.hpp"
#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

using namespace std::chrono_literals;
using namespace manager_testing;

TEST_F(JobManagerTest, SweepRowsMatchInProcessRuns) {
  ASSERT_NO_FATAL_FAILURE(start(options(2)));
  const v1::SubmitSweepRequest req = dt_by_preset_sweep();
  v1::Sweep sweep;
  const Status st = m().submit_sweep(req, sweep);
  ASSERT_TRUE(st.ok()) << dump(st);
  ASSERT_EQ(sweep.rows_size(), 4);
  EXPECT_EQ(sweep.total(), 4);
  EXPECT_EQ(sweep.axis_paths_size(), 2);
  EXPECT_FALSE(sweep.sweep_id().empty());

  sweep = wait_sweep(m(), sweep);
  ASSERT_EQ(sweep.finished(), sweep.total());
  ASSERT_EQ(sweep.total(), 4);

  // First axis slowest.
  const std::vector<std::vector<std::string>> labels = {
      {"0.0005", "baseline"}, {"0.0005", "proposed"}, {"0.001", "baseline"}, {"0.001", "proposed"}};
  std::vector<double> impulses;
  for (int r = 0; r < 4; ++r) {
    const v1::SweepRow& row = sweep.rows(r);
    ASSERT_EQ(row.values_size(), 2);
    EXPECT_EQ(row.values(0), labels[r][0]);
    EXPECT_EQ(row.values(1), labels[r][1]);
    EXPECT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED);
    EXPECT_EQ(row.end_reason(), v1::END_REASON_IMPACT);
    ASSERT_TRUE(row.has_impact());

    v1::Scenario s = req.scenario();
    ASSERT_TRUE(schema::apply_assignment(s, "simulation.dt=" + labels[r][0]).empty());
    ASSERT_TRUE(schema::apply_assignment(s, "controller.preset=" + labels[r][1]).empty());
    const core::Result expected = simulate_proto(s);
    ASSERT_TRUE(expected.summary.first_impact.has_value());
    EXPECT_EQ(row.impulse(), expected.summary.first_impact->impulse) << "row " << r;
    EXPECT_EQ(row.impact_time(), expected.summary.first_impact->time) << "row " << r;
    impulses.push_back(row.impulse());

    v1::Job job;
    ASSERT_TRUE(m().get(row.job_id(), job).ok());
    EXPECT_EQ(job.sweep_id(), sweep.sweep_id());
  }
  // The axes took effect: the baseline at 1 kHz is the paper scenario itself,
  // and the presets differ.
  EXPECT_EQ(impulses[2], core::simulate(core::paper_scenario(core::Preset::baseline))
                             .summary.first_impact->impulse);
  EXPECT_NE(impulses[0], impulses[1]);
  EXPECT_NE(impulses[2], impulses[3]);
  EXPECT_NE(impulses[0], impulses[2]);
}

TEST_F(JobManagerTest, ASweepsFinishedJobsComeWithItsRowsPageByPage) {
  JobManagerOptions o = options(2);
  o.sweep_page_bytes = 64 << 10;
  ASSERT_NO_FATAL_FAILURE(start(o));
  // 800 short points: more than one page of jobs (64 KiB each here).
  v1::Scenario shortened = paper_proto(core::Preset::baseline);
  shortened.mutable_simulation()->set_duration(0.01);
  const v1::SubmitSweepRequest req = range_sweep(shortened, "controller.kappa", 0, 1000, 800);
  v1::Sweep sweep;
  ASSERT_TRUE(m().submit_sweep(req, sweep).ok());
  // While points are still queued or running, they come without a job,
  // in a page of its rows alone too.
  v1::Sweep early, early_page;
  ASSERT_TRUE(m().get_sweep(sweep.sweep_id(), early, 0).ok());
  for (int i = 0; i < early.jobs_end(); ++i)
    EXPECT_EQ(early.rows(i).has_job(), terminal(early.rows(i).state())) << "row " << i;
  // Read JobManager::kRowsPerLock rows at a time: every row, and a count of the rows sent.
  ASSERT_GT(early.rows_size(), 2 * JobManager::kRowsPerLock);
  ASSERT_EQ(early.rows_size(), 800);
  int early_finished = 0;
  for (int i = 0; i < early.rows_size(); ++i) {
    EXPECT_EQ(early.rows(i).job_id(), sweep.rows(i).job_id()) << "row " << i;
    early_finished += terminal(early.rows(i).state());
  }
  EXPECT_EQ(early.finished(), early_finished);
  ASSERT_TRUE(m().get_sweep(sweep.sweep_id(), early_page, 0, false, /*page_only=*/true).ok());
  EXPECT_EQ(early_page.total(), 800);
  EXPECT_EQ(early_page.rows_size(), early_page.jobs_end());
  for (int i = 0; i < early_page.rows_size(); ++i) {
    EXPECT_EQ(early_page.rows(i).has_job(), terminal(early_page.rows(i).state())) << "row " << i;
    if (i + 1 < early_page.rows_size()) {
      EXPECT_TRUE(terminal(early_page.rows(i).state()))
          << "row " << i << ": the page ends after its first unfinished row";
    }
  }
  sweep = wait_sweep(m(), sweep);
  ASSERT_EQ(sweep.finished(), 800);
  EXPECT_FALSE(sweep.rows(0).has_job()) << "without jobs_from, rows carry no jobs";
  // A progress-only read: the counts and no rows.
  v1::Sweep progress;
  ASSERT_TRUE(m().get_sweep(sweep.sweep_id(), progress, std::nullopt, /*progress_only=*/true).ok());
  EXPECT_EQ(progress.sweep_id(), sweep.sweep_id());
  EXPECT_EQ(progress.finished(), 800);
  EXPECT_EQ(progress.total(), 800);
  EXPECT_EQ(progress.rows_size(), 0);
  int pages = 0, with_job = 0;
  for (int from = 0; from < 800; ++pages) {
    v1::Sweep page;
    ASSERT_TRUE(m().get_sweep(sweep.sweep_id(), page, from).ok());
    ASSERT_GT(page.jobs_end(), from);
    ASSERT_LE(page.jobs_end(), 800);
    std::size_t job_bytes = 0;
    for (const v1::SweepRow& row : page.rows()) job_bytes += row.job().ByteSizeLong();
    EXPECT_LT(job_bytes, (64u << 10) + 4096) << "the budget, overshot by one job at most";
    for (int i = 0; i < page.rows_size(); ++i) {
      const v1::SweepRow& row = page.rows(i);
      ASSERT_EQ(row.has_job(), i >= from && i < page.jobs_end()) << "row " << i;
      if (!row.has_job()) continue;
      ++with_job;
      v1::Job job;
      ASSERT_TRUE(m().get(row.job_id(), job).ok());
      EXPECT_EQ(row.job().SerializeAsString(), job.SerializeAsString()) << "row " << i << ": GetJob's job";
    }
    // The same page with its rows alone: those rows, the same bytes.
    v1::Sweep alone;
    ASSERT_TRUE(m().get_sweep(sweep.sweep_id(), alone, from, false, /*page_only=*/true).ok());
    EXPECT_EQ(alone.rows_from(), from);
    EXPECT_EQ(alone.jobs_end(), page.jobs_end());
    EXPECT_EQ(alone.finished(), 800);
    EXPECT_EQ(alone.total(), 800);
    EXPECT_EQ(alone.axis_paths_size(), 1);
    ASSERT_EQ(alone.rows_size(), page.jobs_end() - from);
    for (int i = 0; i < alone.rows_size(); ++i)
      EXPECT_EQ(alone.rows(i).SerializeAsString(), page.rows(from + i).SerializeAsString()) << "row " << from + i;
    EXPECT_EQ(page.rows_from(), 0) << "every row, without page_only";
    from = page.jobs_end();
  }
  EXPECT_EQ(with_job, 800);
  EXPECT_GE(pages, 3) << "800 jobs are several pages of 64 KiB";
  {
    v1::Sweep alone;
    const Status past = m().get_sweep(sweep.sweep_id(), alone, 801, false, /*page_only=*/true);
    EXPECT_EQ(past.code, Code::invalid_argument);
    ASSERT_EQ(past.issues.size(), 1u);
    EXPECT_EQ(past.issues[0].path, "jobs_from");
    ASSERT_TRUE(m().get_sweep(sweep.sweep_id(), alone, 800, false, /*page_only=*/true).ok());
    EXPECT_EQ(alone.rows_size(), 0);
    EXPECT_EQ(alone.jobs_end(), 800);
  }
  v1::Sweep page;
  EXPECT_TRUE(m().get_sweep(sweep.sweep_id(), page, 800).ok());
  EXPECT_EQ(page.jobs_end(), 800);
  const Status past = m().get_sweep(sweep.sweep_id(), page, 801);
  EXPECT_EQ(past.code, Code::invalid_argument);
  ASSERT_EQ(past.issues.size(), 1u);
  EXPECT_EQ(past.issues[0].path, "jobs_from");
  EXPECT_EQ(past.issues[0].message, "must be between 0 and the sweep's 800 rows, got 801");
  EXPECT_EQ(m().get_sweep(sweep.sweep_id(), page, -1).code, Code::invalid_argument);
}

// Two points paced at 30 ms each (so that they end after the sweep's own
// commit, which their ends could otherwise ride with).
v1::SubmitSweepRequest two_paced_points() {
  v1::Scenario paced = paper_proto(core::Preset::baseline);
  paced.mutable_simulation()->set_duration(0.03);
  paced.mutable_stream()->set_realtime_factor(1);
  return range_sweep(paced, "controller.kappa", 0, 1000, 2);
}

// A point that ends with nothing left in the queue is committed at once:
// with an hour's delay, two workers and two paced points, both end without
// waiting for the delay.
TEST_F(JobManagerTest, ASweepPointEndingWithTheQueueEmptyIsCommittedAtOnce) {
  JobManagerOptions o = options(2);
  o.max_paced_workers = 2;
  o.deferred_write_delay = std::chrono::hours(1);
  ASSERT_NO_FATAL_FAILURE(start(o));
  v1::Sweep sweep;
  ASSERT_TRUE(m().submit_sweep(two_paced_points(), sweep).ok());
  ASSERT_EQ(sweep.rows_size(), 2);
  for (const v1::SweepRow& row : sweep.rows())
    EXPECT_EQ(wait_terminal(m(), row.job_id()).state(), v1::JOB_STATE_SUCCEEDED)
        << row.job_id() << ": still waiting for the deferred delay";
}

// A sweep point's end is deferred: with an hour's delay and one worker it
// is not reported by itself, but with the next write committed at once, the
// end of a job of its own queued behind it, which is not deferred.
TEST_F(JobManagerTest, ASweepPointsEndRidesWithTheNextCommitAndAJobOfItsOwnDoesNot) {
  JobManagerOptions o = options(1);
  o.deferred_write_delay = std::chrono::hours(1);
  ASSERT_NO_FATAL_FAILURE(start(o));
  v1::Sweep sweep;
  ASSERT_TRUE(m().submit_sweep(two_paced_points(), sweep).ok());
  ASSERT_EQ(sweep.rows_size(), 2);
  // A wait that correct code always outlasts (an hour's delay), and that
  // ends committed on their own would not: they are due after ~60 ms.
  std::this_thread::sleep_for(300ms);
  for (const v1::SweepRow& row : sweep.rows()) {
    v1::Job job;
    ASSERT_TRUE(m().get(row.job_id(), job).ok());
    EXPECT_FALSE(terminal(job.state())) << row.job_id() << ": its end was committed on its own";
  }
  v1::Scenario shortened = paper_proto(core::Preset::baseline);
  shortened.mutable_simulation()->set_duration(0.01);
  v1::Job single;
  ASSERT_TRUE(m().submit(shortened, "", single).ok());
  single = wait_terminal(m(), single.job_id());
  EXPECT_EQ(single.state(), v1::JOB_STATE_SUCCEEDED) << "a job of its own waited for the deferred delay";
  for (const v1::SweepRow& row : sweep.rows()) {
    v1::Job job;
    ASSERT_TRUE(m().get(row.job_id(), job).ok());
    EXPECT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << row.job_id() << ": not in the commit of the job behind it";
  }
}

// A sweep point's result with every sample is not kept in memory once
// persisted (GetResult reads it from the store, the same columns as a job
// of its own's); a sweep point's small result and a job of its own's full
// one stay in the cache.
TEST_F(JobManagerTest, ASweepPointsFullResultIsReadFromTheStoreAndSmallOnesStayInMemory) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Scenario full = paper_proto(core::Preset::baseline);
  v1::Scenario thin = full;
  thin.mutable_simulation()->set_sample_every(1000);
  v1::Sweep big, small;
  ASSERT_TRUE(m().submit_sweep(range_sweep(full, "controller.kappa", 0, 1000, 2), big).ok());
  ASSERT_TRUE(m().submit_sweep(range_sweep(thin, "controller.kappa", 0, 1000, 2), small).ok());
  v1::Scenario alone = full;
  ASSERT_TRUE(schema::apply_assignment(alone, "controller.kappa=1000").empty());
  v1::Job single, last;
  ASSERT_TRUE(m().submit(alone, "", single).ok());
  ASSERT_TRUE(m().submit(thin, "", last).ok());
  // One worker, one writer: once the last job has finished, every earlier
  // job's end is persisted and its result kept or not.
  ASSERT_EQ(wait_terminal(m(), last.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  auto held_by = [&](const std::string& id) {
    std::shared_ptr<const v1::Result> r;
    EXPECT_TRUE(m().result(id, r).ok()) << id;
    return r ? r.use_count() : 0L;
  };
  for (const v1::Sweep& s : {big, small})
    for (const v1::SweepRow& row : s.rows())
      ASSERT_EQ(wait_terminal(m(), row.job_id()).state(), v1::JOB_STATE_SUCCEEDED) << row.job_id();
  for (const v1::SweepRow& row : big.rows()) {
    EXPECT_EQ(held_by(row.job_id()), 1) << "read from the store";
    std::shared_ptr<const v1::Result> r;
    ASSERT_TRUE(m().result(row.job_id(), r).ok());
    EXPECT_GT(schema::rows(r->columns()), 1000) << row.job_id() << ": its samples, from the store";
  }
  for (const v1::SweepRow& row : small.rows()) EXPECT_GE(held_by(row.job_id()), 2) << "kept in memory";
  EXPECT_GE(held_by(single.job_id()), 2) << "a job of its own's full result is kept";
  std::shared_ptr<const v1::Result> point, own;
  ASSERT_TRUE(m().result(big.rows(1).job_id(), point).ok());
  ASSERT_TRUE(m().result(single.job_id(), own).ok());
  EXPECT_GT(schema::rows(point->columns()), 1000);
  EXPECT_EQ(point->columns().SerializeAsString(), own->columns().SerializeAsString());
  EXPECT_GT(point->ByteSizeLong(), JobManager::kMaxCachedSweepResult);
}

TEST_F(JobManagerTest, SweepWithAnInvalidPointQueuesNothing) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = paper_proto(core::Preset::baseline);
  v1::SweepAxis* dt = req.add_axes();
  dt->set_path("simulation.dt");
  dt->add_values("0.001");
  dt->add_values("-1");
  v1::Sweep sweep;
  const Status st = m().submit_sweep(req, sweep);
  EXPECT_EQ(st.code, Code::invalid_argument);
  ASSERT_EQ(st.issues.size(), 1u) << dump(st);
  EXPECT_TRUE(has_issue(st, "point 1 (simulation.dt=-1): simulation.dt")) << dump(st);
  v1::ListJobsResponse all;
  ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 0, "", all).ok());
  EXPECT_EQ(all.jobs_size(), 0);
}

TEST_F(JobManagerTest, MalformedSweepsNameTheirAxes) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Sweep sweep;
  v1::SubmitSweepRequest none;
  *none.mutable_scenario() = paper_proto(core::Preset::baseline);
  EXPECT_TRUE(has_issue(m().submit_sweep(none, sweep), "axes"));

  v1::SubmitSweepRequest both = none;
  v1::SweepAxis* a = both.add_axes();
  a->set_path("simulation.dt");
  a->add_values("0.001");
  a->set_count(3);
  const Status st = m().submit_sweep(both, sweep);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(st, "axes[0]", "not both")) << dump(st);

  v1::SubmitSweepRequest unknown = none;
  v1::SweepAxis* u = unknown.add_axes();
  u->set_path("simulation.no_such_field");
  u->add_values("1");
  EXPECT_EQ(m().submit_sweep(unknown, sweep).code, Code::invalid_argument);

  JobManagerOptions o = options(1);
  o.limits.max_sweep_points = 3;
  auto store = open_store(":memory:");
  ASSERT_NE(store, nullptr);
  JobManager small(*store, o);
  small.start();
  const Status big = small.submit_sweep(dt_by_preset_sweep(), sweep);  // 4 points
  EXPECT_EQ(big.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(big, "axes", "3")) << dump(big);
}

TEST_F(JobManagerTest, SweepThatDoesNotFitTheQueueIsResourceExhausted) {
  ASSERT_NO_FATAL_FAILURE(start(options(1, /*queue_capacity=*/3)));
  v1::Sweep sweep;
  const Status st = m().submit_sweep(dt_by_preset_sweep(), sweep);  // 4 points
  EXPECT_EQ(st.code, Code::resource_exhausted);
  v1::ListJobsResponse all;
  ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 0, "", all).ok());
  EXPECT_EQ(all.jobs_size(), 0);
}

// Review: a point whose key KEY/p another job holds with another scenario
// failed the sweep after its first points were queued, and they ran under
// a sweep that does not exist. Now the keys are checked first.
TEST_F(JobManagerTest, ASweepWhosePointKeyIsTakenQueuesNothing) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Job other;
  v1::Scenario different = paper_proto(core::Preset::proposed);
  ASSERT_TRUE(m().submit(different, "kk/5", other).ok());
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = paper_proto(core::Preset::baseline);
  v1::SweepAxis* dt = req.add_axes();
  dt->set_path("simulation.dt");
  for (int i = 0; i < 20; ++i) dt->add_values(std::to_string(0.001 + 1.0e-5 * i));
  req.set_idempotency_key("kk");
  v1::Sweep sweep;
  const Status st = m().submit_sweep(req, sweep);
  EXPECT_EQ(st.code, Code::failed_precondition);
  EXPECT_NE(st.message.find("idempotency key 'kk/5' was used for job " + other.job_id()), std::string::npos)
      << st.message;
  v1::ListJobsResponse all;
  ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 0, "", all).ok());
  ASSERT_EQ(all.jobs_size(), 1) << "only the other job";
  EXPECT_EQ(all.jobs(0).job_id(), other.job_id());
  // The same sweep under another key is queued whole; retried, the same jobs.
  req.set_idempotency_key("k2");
  ASSERT_TRUE(m().submit_sweep(req, sweep).ok());
  v1::Sweep again;
  ASSERT_TRUE(m().submit_sweep(req, again).ok());
  ASSERT_EQ(again.rows_size(), 20);
  for (int p = 0; p < 20; ++p) EXPECT_EQ(again.rows(p).job_id(), sweep.rows(p).job_id()) << p;
  // ... and the same sweep (review: a second sweep over the first one's
  // jobs, which retention never filled, dated or deleted).
  EXPECT_EQ(again.sweep_id(), sweep.sweep_id());
  // The key with another grid over the same first points: refused.
  dt->add_values("0.0015");
  const Status bigger = m().submit_sweep(req, again);
  EXPECT_EQ(bigger.code, Code::failed_precondition);
  EXPECT_NE(bigger.message.find("was used for sweep " + sweep.sweep_id() + " of 20 points; this one has 21"),
            std::string::npos)
      << bigger.message;
}

// A sweep's places in the queue are reserved before its first point is
// queued: single submissions racing it are refused for a full queue, never
// the sweep halfway (review: 998 of a 1000-point sweep stayed queued under
// a sweep that answered NOT_FOUND).
TEST_F(JobManagerTest, ASweepIsQueuedWholeOrNotAtAllWhileOthersSubmit) {
  ASSERT_NO_FATAL_FAILURE(start(options(1, /*queue_capacity=*/60)));
  v1::Job paced;  // holds the only worker: nothing leaves the queue
  v1::Scenario slow = long_proto();
  ASSERT_TRUE(m().submit(slow, "", paced).ok());
  ASSERT_EQ(wait_running(m(), paced.job_id()).state(), v1::JOB_STATE_RUNNING);
  std::atomic<bool> stop{false};
  std::atomic<int> singles{0};
  std::thread others([&] {
    for (int i = 0; i < 2000 && !stop; ++i) {
      v1::Job j;
      if (m().submit(paper_proto(core::Preset::baseline), "", j).ok()) ++singles;
    }
  });
  int whole = 0, refused = 0;
  for (int round = 0; round < 20; ++round) {
    v1::SubmitSweepRequest req;
    *req.mutable_scenario() = paper_proto(core::Preset::baseline);
    v1::SweepAxis* dt = req.add_axes();
    dt->set_path("simulation.dt");
    for (int i = 0; i < 10; ++i) dt->add_values(std::to_string(0.001 + 1.0e-5 * i));
    v1::Sweep sweep;
    const Status st = m().submit_sweep(req, sweep);
    if (st.ok()) {
      ++whole;
      EXPECT_EQ(sweep.rows_size(), 10);
    } else {
      ++refused;
      EXPECT_EQ(st.code, Code::resource_exhausted) << st.message;
    }
  }
  stop = true;
  others.join();
  // Every queued job is a single submission or a point of a recorded sweep.
  v1::ListJobsResponse queued;
  ASSERT_TRUE(m().list(v1::JOB_STATE_QUEUED, 1000, "", queued).ok());
  int points = 0;
  for (const v1::Job& j : queued.jobs()) {
    if (j.sweep_id().empty()) continue;
    ++points;
    v1::Sweep s;
    EXPECT_TRUE(m().get_sweep(j.sweep_id(), s).ok()) << "job " << j.job_id() << " of no recorded sweep";
  }
  EXPECT_EQ(points, 10 * whole);
  EXPECT_EQ(queued.jobs_size(), singles + points) << whole << " sweeps, " << refused << " refused";
  EXPECT_LE(queued.jobs_size(), 60);
  v1::Job c;
  m().cancel(paced.job_id(), c);
}

// Found by tests/fuzz/request_fuzz: point p's job gets the key KEY/p, which
// enqueue() holds to 128 characters. A key that fitted alone but not with the
// longest suffix queued the first points and then failed the sweep, leaving
// jobs that belong to no recorded sweep.
TEST_F(JobManagerTest, SweepKeyTooLongForItsPointsQueuesNothing) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = paper_proto(core::Preset::baseline);
  v1::SweepAxis* dt = req.add_axes();
  dt->set_path("simulation.dt");
  for (int i = 0; i < 12; ++i) dt->add_values(std::to_string(0.001 + 1.0e-5 * i));
  req.set_idempotency_key(std::string(126, 'k'));  // ".../9" has 128 characters, ".../10" 129
  v1::Sweep sweep;
  const Status st = m().submit_sweep(req, sweep);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(st, "idempotency_key", "at most 125 characters for a sweep of 12 points"))
      << dump(st);
  v1::ListJobsResponse all;
  ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 0, "", all).ok());
  EXPECT_EQ(all.jobs_size(), 0);

  req.set_idempotency_key(std::string(125, 'k'));  // ".../11" has 128
  const Status fits = m().submit_sweep(req, sweep);
  ASSERT_TRUE(fits.ok()) << dump(fits);
  EXPECT_EQ(sweep.rows_size(), 12);
}

// Found by tests/fuzz/request_fuzz: a 3.6 kB request of 400 start/stop/count
// axes of 100000 values each made the server build 40 million values (18 s,
// 1.2 GB) before it compared the grid with its limit (32 such axes, as many
// as a sweep may have now, made 3.2 million). Sizes come first now.
TEST_F(JobManagerTest, SweepOverTheLimitIsRefusedBeforeItsAxesAreBuilt) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = paper_proto(core::Preset::baseline);
  for (int i = 0; i < 32; ++i) {  // the most axes a sweep may have
    v1::SweepAxis* a = req.add_axes();
    a->set_path("simulation.dt");
    a->set_start(0.001);
    a->set_stop(0.002);
    a->set_count(100000);
  }
  v1::Sweep sweep;
  SweepPlan plan;
  const Status st = m().plan_sweep(req, plan);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(st, "axes", "1099511627776 points, more than this server's limit of 10000"))
      << dump(st);
  EXPECT_TRUE(plan.axes.empty());  // not one value built
  EXPECT_EQ(m().submit_sweep(req, sweep).code, Code::invalid_argument);
}

// Found by tests/fuzz/request_fuzz: every point applies every axis, so the
// number of axes, the bytes of a point's assignments and the problems one
// invalid sweep lists are bounded (20000 one-value axes in a 480 kB request
// took 18 s before; a 16 MB one would have run for hours).
TEST_F(JobManagerTest, SweepAxesAssignmentsAndListedProblemsAreBounded) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = paper_proto(core::Preset::baseline);
  for (int i = 0; i < 33; ++i) {
    v1::SweepAxis* a = req.add_axes();
    a->set_path("simulation.dt");
    a->add_values("0.001");
  }
  v1::Sweep sweep;
  Status st = m().submit_sweep(req, sweep);
  EXPECT_EQ(st.code, Code::invalid_argument);
  EXPECT_TRUE(has_issue(st, "axes", "33 axes, more than the limit of 32 per sweep")) << dump(st);
  req.mutable_axes()->DeleteSubrange(0, 1);  // 32 axes: fine
  st = m().submit_sweep(req, sweep);
  EXPECT_TRUE(st.ok()) << dump(st);

  v1::SubmitSweepRequest names;
  *names.mutable_scenario() = paper_proto(core::Preset::baseline);
  v1::SweepAxis* name = names.add_axes();
  name->set_path("name");
  name->add_values("short");
  name->add_values(std::string(70000, 'n'));
  st = m().submit_sweep(names, sweep);
  EXPECT_EQ(st.code, Code::invalid_argument);
  // A value is its row's label: at most --max-name-bytes.
  EXPECT_TRUE(has_issue(st, "axes[0].values[1]", "is 70000 bytes, more than the limit of 256 (--max-name-bytes)"))
      << dump(st);
  {
    // With longer values allowed, a point's assignments are still bounded.
    JobManagerOptions o = options(1);
    o.limits.max_name_bytes = 100000;
    auto store = open_store(":memory:");
    ASSERT_NE(store, nullptr);
    JobManager lenient(*store, o);
    lenient.start();
    st = lenient.submit_sweep(names, sweep);
    EXPECT_EQ(st.code, Code::invalid_argument);
    EXPECT_TRUE(has_issue(st, "axes", "up to 70005 bytes, more than this server's limit of 65536")) << dump(st);
  }

  v1::SubmitSweepRequest bad;
  *bad.mutable_scenario() = paper_proto(core::Preset::baseline);
  v1::SweepAxis* dt = bad.add_axes();
  dt->set_path("simulation.dt");
  for (int i = 0; i < 300; ++i) dt->add_values(std::to_string(-1 - i));
  st = m().submit_sweep(bad, sweep);
  EXPECT_EQ(st.code, Code::invalid_argument);
  ASSERT_EQ(st.issues.size(), 101u);
  EXPECT_TRUE(has_issue(st, "point 99 (simulation.dt=-100): simulation.dt")) << dump(st);
  EXPECT_EQ(st.issues.back().path, "axes");
  EXPECT_NE(st.issues.back().message.find("not listed (the first 100 are)"), std::string::npos);
  v1::ListJobsResponse all;
  ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 0, "", all).ok());
  EXPECT_EQ(all.jobs_size(), 1);  // the 32-axis sweep's one point
}

// A poll's count of finished rows (progress_only, page_only) is kept as the
// rows' jobs end, not looked up row by row: it is the count of a read of
// every row while points finish, are cancelled queued or running, after a
// restart, and once retention has evicted every job (the rows keep their
// states).
TEST(JobManagerSweeps, APollsFinishedCountIsTheRowsCount) {
  TempDir tmp;
  ASSERT_TRUE(tmp.ok());
  const std::string path = tmp.file("jobs.db");
  // The poll's count against the one every row's state gives.
  auto counts_agree = [](JobManager& m, const std::string& id, int expected) {
    v1::Sweep all, progress, page;
    ASSERT_TRUE(m.get_sweep(id, all).ok());
    ASSERT_TRUE(m.get_sweep(id, progress, std::nullopt, /*progress_only=*/true).ok());
    ASSERT_TRUE(m.get_sweep(id, page, 0, false, /*page_only=*/true).ok());
    int rows_finished = 0;
    for (const v1::SweepRow& row : all.rows()) rows_finished += terminal(row.state());
    EXPECT_EQ(all.finished(), rows_finished);
    EXPECT_EQ(progress.finished(), rows_finished);
    EXPECT_EQ(page.finished(), rows_finished);
    if (expected >= 0) {
      EXPECT_EQ(rows_finished, expected);
    }
  };
  // 4 points that end at once, then 4 that would run for minutes, on one worker.
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = long_proto();
  v1::SweepAxis* axis = req.add_axes();
  axis->set_path("simulation.duration");
  for (const char* d : {"0", "0", "0", "0", "500", "500", "500", "500"}) axis->add_values(d);
  v1::Sweep sweep;
  {
    auto store = open_store(path);
    ASSERT_NE(store, nullptr);
    JobManager m(*store, options(1));
    m.start();
    ASSERT_TRUE(m.submit_sweep(req, sweep).ok());
    ASSERT_EQ(sweep.rows_size(), 8);
    for (int i = 0; i < 4; ++i) wait_terminal(m, sweep.rows(i).job_id());
    ASSERT_EQ(wait_running(m, sweep.rows(4).job_id()).state(), v1::JOB_STATE_RUNNING);
    ASSERT_NO_FATAL_FAILURE(counts_agree(m, sweep.sweep_id(), 4));
    v1::Job job;
    ASSERT_TRUE(m.cancel(sweep.rows(6).job_id(), job).ok());  // queued
    EXPECT_EQ(job.state(), v1::JOB_STATE_CANCELLED);
    ASSERT_NO_FATAL_FAILURE(counts_agree(m, sweep.sweep_id(), 5));
    ASSERT_TRUE(m.cancel(sweep.rows(4).job_id(), job).ok());  // running: ends within a period
    wait_terminal(m, sweep.rows(4).job_id());
    ASSERT_NO_FATAL_FAILURE(counts_agree(m, sweep.sweep_id(), -1));
    for (int i : {5, 7}) {
      ASSERT_TRUE(m.cancel(sweep.rows(i).job_id(), job).ok());
      wait_terminal(m, sweep.rows(i).job_id());
    }
    ASSERT_NO_FATAL_FAILURE(counts_agree(m, sweep.sweep_id(), 8));
  }
  {
    auto store = open_store(path);
    ASSERT_NE(store, nullptr);
    JobManager m(*store, options(1));
    m.start();
    ASSERT_NO_FATAL_FAILURE(counts_agree(m, sweep.sweep_id(), 8));
  }
  auto store = open_store(path);
  ASSERT_NE(store, nullptr);
  JobManagerOptions evicting = options(1);
  evicting.retain_bytes = 1;  // every finished job is over it
  JobManager m(*store, evicting);
  m.start();
  v1::Job gone;
  EXPECT_EQ(m.get(sweep.rows(0).job_id(), gone).code, Code::not_found) << "evicted at the start";
  ASSERT_NO_FATAL_FAILURE(counts_agree(m, sweep.sweep_id(), 8));
}

// submit_sweep queues the points before it sets their sweep_id, and sets it
// in memory only: a point that has already finished (and been persisted) by
// then keeps no sweep_id after a restart. Zero-duration points finish at once.
TEST(JobManagerFixedBugs, SweepIdOfFinishedPointsSurvivesARestart) {
  TempDir tmp;
  ASSERT_TRUE(tmp.ok());
  const std::string path = tmp.file("jobs.db");
  v1::Sweep sweep;
  {
    auto store = open_store(path);
    ASSERT_NE(store, nullptr);
    JobManager m(*store, options(2));
    m.start();
    v1::Scenario still = paper_proto(core::Preset::baseline);
    still.mutable_simulation()->set_duration(0.0);
    const v1::SubmitSweepRequest req = range_sweep(still, "simulation.dt", 0.001, 0.002, 200);
    const Status st = m.submit_sweep(req, sweep);
    ASSERT_TRUE(st.ok()) << dump(st);
    sweep = wait_sweep(m, sweep);
    ASSERT_EQ(sweep.finished(), 200);
  }
  auto store = open_store(path);
  ASSERT_NE(store, nullptr);
  JobManager m(*store, options(1));
  m.start();
  int without = 0;
  for (const v1::SweepRow& row : sweep.rows()) {
    v1::Job job;
    ASSERT_TRUE(m.get(row.job_id(), job).ok());
    if (job.sweep_id() != sweep.sweep_id()) ++without;
  }
  EXPECT_EQ(without, 0) << "of " << sweep.rows_size() << " points lost their sweep_id";
}

}  // namespace
}  // namespace impactsim::server
