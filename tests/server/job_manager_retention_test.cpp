// The job manager's retention (job_manager_retention.cpp): finished jobs
// evicted by bytes and by age, from memory and the store, a sweep's rows
// kept, and eviction at start.
#include <gtest/gtest.h>

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <chrono>
#include <set>
#include <string>
#include <vector>

#include "impactsim/schema/convert.hpp"
#include "job_manager.hpp"
#include "support/job_manager_fixtures.hpp"
#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

using namespace std::chrono_literals;
using namespace manager_testing;
using google::protobuf::util::TimeUtil;

TEST_F(JobManagerTest, FinishedJobsPastTheByteBudgetAreEvictedOldestFirstFromMemoryAndStore) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  std::vector<std::string> ids;
  std::size_t one = 0;
  {
    auto store = open_store(path);
    JobManagerOptions o = options(1);
    o.retain_bytes = std::size_t{1} << 40;  // first, to measure one result
    JobManager m(*store, o);
    m.start();
    v1::Job job;
    ASSERT_TRUE(m.submit(paper_proto(core::Preset::baseline), "", job).ok());
    ASSERT_EQ(wait_terminal(m, job.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
    for (int i = 0; i < 6000 && m.retained_bytes() == 0; ++i) std::this_thread::sleep_for(10ms);
    one = m.retained_bytes();
    ASSERT_GT(one, 10000u);
    ids.push_back(job.job_id());
  }
  {
    // Room for three results: of five more jobs, the three newest stay.
    auto store = open_store(path);
    JobManagerOptions o = options(1);
    o.retain_bytes = 3 * one + one / 2;
    JobManager m(*store, o);
    m.start();
    for (int i = 0; i < 5; ++i) {
      v1::Job job;
      ASSERT_TRUE(m.submit(paper_proto(core::Preset::baseline), "key-" + std::to_string(i), job).ok());
      ASSERT_EQ(wait_terminal(m, job.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
      ids.push_back(job.job_id());
    }
    v1::Job probe;
    for (int i = 0; i < 6000 && m.get(ids[2], probe).ok(); ++i) std::this_thread::sleep_for(10ms);
    for (int i = 0; i < 6; ++i)
      EXPECT_EQ(m.get(ids[i], probe).ok(), i >= 3) << ids[i];
    EXPECT_LE(m.retained_bytes(), o.retain_bytes);
    EXPECT_EQ(m.get(ids[0], probe).code, Code::not_found);
    // An evicted job's idempotency key is free again.
    v1::Job again;
    ASSERT_TRUE(m.submit(paper_proto(core::Preset::baseline), "key-0", again).ok());
    EXPECT_NE(again.job_id(), ids[1]);
    wait_terminal(m, again.job_id());
    m.drain(0ms);
  }
  // And the store forgot them too.
  auto store = open_store(path);
  std::set<std::string> stored;
  for (const auto& j : store->load_jobs()) stored.insert(j.job.job_id());
  for (int i = 0; i < 3; ++i) EXPECT_EQ(stored.count(ids[i]), 0u) << ids[i];
  EXPECT_FALSE(store->get_result(ids[0]).has_value());
}

// A sweep's rows keep what their evicted jobs said, also once every job of
// it is gone; such a sweep goes --retain-seconds after its last row's end
// (review: sweeps were kept for ever, whatever the retention), from memory
// and the store.
TEST_F(JobManagerTest, ASweepWithoutJobsKeepsItsRowsAndGoesAfterTheRetention) {
  JobManagerOptions o = options(2);
  o.retain_bytes = 1;  // every finished job goes as soon as its end is persisted
  o.retain_seconds = 0.5;
  start(o);
  v1::Sweep sweep;
  ASSERT_TRUE(m().submit_sweep(dt_by_preset_sweep(), sweep).ok());
  v1::Job probe;
  for (const auto& row : sweep.rows())
    for (int i = 0; i < 6000 && m().get(row.job_id(), probe).ok(); ++i) std::this_thread::sleep_for(10ms);
  ASSERT_TRUE(m().get_sweep(sweep.sweep_id(), sweep).ok());
  EXPECT_EQ(sweep.finished(), 4);
  for (const auto& row : sweep.rows()) {
    EXPECT_EQ(m().get(row.job_id(), probe).code, Code::not_found) << row.job_id();
    EXPECT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED) << row.job_id();
    EXPECT_GT(row.impulse(), 0) << row.job_id();
    EXPECT_TRUE(row.has_finished_at()) << row.job_id();
  }
  std::this_thread::sleep_for(600ms);
  m().enforce_retention();
  EXPECT_EQ(m().get_sweep(sweep.sweep_id(), sweep).code, Code::not_found);
  manager_.reset();  // its writes flushed
  EXPECT_TRUE(store_->load_sweeps().empty()) << "and from the store";
}

// At a restart, a stored sweep without jobs is dated by its rows: one whose
// last row ended longer ago than the retention goes at once; one with a row
// of no recorded end (written before rows kept it) counts from the first
// start that finds it so, its rows dated in the store.
TEST_F(RestartTest, AStoredSweepWithoutJobsGoesByItsLastRowsEnd) {
  {
    auto store = open_store(path_);
    ASSERT_NE(store, nullptr);
    JobStore::Transaction tx(*store);
    for (const char* id : {"old", "undated"}) {
      v1::Sweep s;
      s.set_sweep_id(id);
      v1::SweepRow* row = s.add_rows();
      row->set_job_id(std::string(id) + "-gone");
      row->set_state(v1::JOB_STATE_SUCCEEDED);
      if (std::string(id) == "old") *row->mutable_finished_at() = TimeUtil::SecondsToTimestamp(1700000000);
      ASSERT_TRUE(tx.put_sweep(s));
    }
    ASSERT_TRUE(tx.commit());
  }
  auto store = open_store(path_);
  ASSERT_NE(store, nullptr);
  JobManagerOptions o = options(1);
  o.retain_seconds = 3600;
  {
    JobManager m(*store, o);
    m.start();
    v1::Sweep s;
    EXPECT_EQ(m.get_sweep("old", s).code, Code::not_found);
    EXPECT_TRUE(m.get_sweep("undated", s).ok());
  }
  std::set<std::string> left;
  for (const v1::Sweep& s : store->load_sweeps()) {
    left.insert(s.sweep_id());
    // Dated once, in the store: a restart does not start its clock again (review).
    EXPECT_TRUE(s.rows(0).has_finished_at()) << s.sweep_id();
  }
  EXPECT_EQ(left, (std::set<std::string>{"undated"}));
}

TEST_F(RestartTest, JobsThatFinishedLongerAgoThanTheRetentionAreEvictedAtStart) {
  {
    auto store = open_store(path_);
    JobStore::Transaction tx(*store);
    const v1::Scenario a = paper_proto(core::Preset::baseline);
    v1::Job old_job = stored_job(sid_ + "-00000003", v1::JOB_STATE_SUCCEEDED, a);
    *old_job.mutable_finished_at() = google::protobuf::util::TimeUtil::SecondsToTimestamp(1700000000);  // 2023
    v1::Job new_job = stored_job(sid_ + "-00000004", v1::JOB_STATE_SUCCEEDED, a);
    *new_job.mutable_finished_at() = google::protobuf::util::TimeUtil::GetCurrentTime();
    ASSERT_TRUE(tx.put_job(3, old_job, &a));
    ASSERT_TRUE(tx.put_job(4, new_job, &a));
    ASSERT_TRUE(tx.commit());
  }
  auto store = open_store(path_);
  JobManagerOptions o = options(1);
  o.retain_seconds = 86400;
  JobManager m(*store, o);
  const std::string log = m.start();
  EXPECT_NE(log.find("1 evicted (retention)"), std::string::npos) << log;
  v1::Job job;
  EXPECT_EQ(m.get(sid_ + "-00000003", job).code, Code::not_found);
  EXPECT_TRUE(m.get(sid_ + "-00000004", job).ok());
  EXPECT_TRUE(m.get(running_id_, job).ok()) << "an unfinished job is never evicted";
  m.drain(0ms);
}

}  // namespace
}  // namespace impactsim::server
