// The job manager's retention (job_manager_retention.cpp): finished jobs
// evicted by bytes and by age, from memory and the store, a sweep's rows
// kept, and eviction at start.
#include <gtest/gtest.h>

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <mutex>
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

// --retain-jobs: beyond that many finished jobs the oldest go, from memory
// and the store, whatever their age and bytes (what bounds their records'
// memory); a restart with a lower bound evicts down to it; unfinished jobs
// never count or go.
TEST_F(JobManagerTest, FinishedJobsBeyondTheCountAreEvictedOldestFirstFromMemoryAndStore) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  v1::Scenario still = paper_proto(core::Preset::baseline);
  still.mutable_simulation()->set_duration(0.0);
  std::vector<std::string> ids;
  auto kept = [&](JobManager& m, std::size_t i) {
    v1::Job probe;
    return m.get(ids[i], probe).ok();
  };
  std::vector<std::string> cancelled;
  auto count_of = [](std::size_t jobs) {
    JobManagerOptions o = options(1);
    o.retain_seconds = 0;
    o.retain_bytes = 0;
    o.retain_jobs = jobs;
    return o;
  };
  {
    auto store = open_store(path);
    JobManager m(*store, count_of(4));
    m.start();
    for (int i = 0; i < 7; ++i) {
      v1::Job job;
      ASSERT_TRUE(m.submit(still, "", job).ok());
      ASSERT_EQ(wait_terminal(m, job.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
      ids.push_back(job.job_id());
    }
    for (int i = 0; i < 6000 && kept(m, 2); ++i) std::this_thread::sleep_for(10ms);
    for (std::size_t i = 0; i < ids.size(); ++i) EXPECT_EQ(kept(m, i), i >= 3) << ids[i];
  }
  {
    auto store = open_store(path);
    std::set<std::string> stored;
    for (const auto& j : store->load_jobs()) stored.insert(j.job.job_id());
    for (std::size_t i = 0; i < ids.size(); ++i) EXPECT_EQ(stored.count(ids[i]), i >= 3 ? 1u : 0u) << ids[i];
    EXPECT_FALSE(store->get_result(ids[0]).has_value());
    EXPECT_TRUE(store->get_result(ids[3]).has_value());
  }
  {
    // Unfinished jobs neither count nor go: a running one holds the worker,
    // a queued one waits behind it; the four finished ones all stay.
    auto store = open_store(path);
    JobManager m(*store, count_of(4));
    m.start();
    v1::Job running, waiting, probe;
    ASSERT_TRUE(m.submit(long_proto(), "", running).ok());
    wait_running(m, running.job_id());
    ASSERT_TRUE(m.submit(still, "", waiting).ok());
    EXPECT_TRUE(m.get(waiting.job_id(), probe).ok());
    EXPECT_EQ(m.enforce_retention(), 0u);
    for (std::size_t i = 3; i < ids.size(); ++i) EXPECT_TRUE(kept(m, i)) << ids[i];
    m.drain(0ms);  // both end cancelled: the newest finished jobs
    cancelled = {running.job_id(), waiting.job_id()};
  }
  // Restarted with room for two, the two cancelled: every earlier one goes.
  auto store = open_store(path);
  JobManager m(*store, count_of(2));
  m.start();
  for (std::size_t i = 0; i < ids.size(); ++i) EXPECT_FALSE(kept(m, i)) << ids[i];
  for (const std::string& id : cancelled) {
    v1::Job probe;
    ASSERT_TRUE(m.get(id, probe).ok()) << id << ": the newest went";
    EXPECT_EQ(probe.state(), v1::JOB_STATE_CANCELLED);
  }
}

// The oldest to go is the one whose end was stored first, not the one
// submitted first: a long job that ends after more short ones than the
// count stays, as the newest (review: by submission order it was deleted
// as soon as it ended, its watchers told it ended and then NOT_FOUND).
TEST_F(JobManagerTest, TheCountKeepsTheJobsThatEndedLastNotThoseSubmittedLast) {
  v1::Scenario still = paper_proto(core::Preset::baseline);
  still.mutable_simulation()->set_duration(0.0);
  JobManagerOptions o = options(2);
  o.retain_bytes = 0;
  o.retain_jobs = 3;
  start(o);
  v1::Job slow, job;
  ASSERT_TRUE(m().submit(long_proto(), "", slow).ok());
  wait_running(m(), slow.job_id());
  std::vector<std::string> quick;
  for (int i = 0; i < 5; ++i) {  // on the other worker, all ended before the long one
    ASSERT_TRUE(m().submit(still, "", job).ok());
    ASSERT_EQ(wait_terminal(m(), job.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
    quick.push_back(job.job_id());
  }
  for (int i = 0; i < 6000 && m().get(quick[1], job).ok(); ++i) std::this_thread::sleep_for(10ms);
  EXPECT_TRUE(m().get(slow.job_id(), job).ok()) << "an unfinished job went";
  for (int i = 0; i < 5; ++i) EXPECT_EQ(m().get(quick[i], job).ok(), i >= 2) << quick[i];
  ASSERT_TRUE(m().cancel(slow.job_id(), job).ok());
  ASSERT_EQ(wait_terminal(m(), slow.job_id()).state(), v1::JOB_STATE_CANCELLED);
  for (int i = 0; i < 6000 && m().get(quick[2], job).ok(); ++i) std::this_thread::sleep_for(10ms);
  EXPECT_TRUE(m().get(slow.job_id(), job).ok()) << "the job that ended last went first";
  for (int i = 0; i < 5; ++i) EXPECT_EQ(m().get(quick[i], job).ok(), i >= 3) << quick[i];
}

// A sweep whose jobs are all gone keeps its rows in memory: beyond
// --retain-jobs rows of such sweeps the oldest go too, whatever their age,
// from memory and the store.
TEST_F(JobManagerTest, JoblessSweepsBeyondTheCountOfRowsGoOldestFirst) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  v1::Scenario still = paper_proto(core::Preset::baseline);
  still.mutable_simulation()->set_duration(0.0);
  std::vector<v1::Sweep> sweeps(4);
  {
    auto store = open_store(path);
    JobManagerOptions o = options(1);
    o.retain_bytes = 0;  // the age (30 days) and the count alone
    o.retain_jobs = 4;
    JobManager m(*store, o);
    m.start();
    for (v1::Sweep& s : sweeps) {
      ASSERT_TRUE(m.submit_sweep(range_sweep(still, "simulation.dt", 0.001, 0.002, 4), s).ok());
      s = wait_sweep(m, s);
      ASSERT_EQ(s.finished(), 4);
    }
    // 16 jobs, 4 kept (the last sweep's): the first three sweeps' jobs are
    // gone; of their 12 rows 4 may stay, the third's: the first two go.
    v1::Job job;
    for (int i = 0; i < 6000 && m.get(sweeps[2].rows(3).job_id(), job).ok(); ++i) std::this_thread::sleep_for(10ms);
    v1::Sweep probe;
    for (int i = 0; i < 6000 && m.get_sweep(sweeps[1].sweep_id(), probe).ok(); ++i) std::this_thread::sleep_for(10ms);
    EXPECT_EQ(m.get_sweep(sweeps[0].sweep_id(), probe).code, Code::not_found);
    EXPECT_EQ(m.get_sweep(sweeps[1].sweep_id(), probe).code, Code::not_found);
    ASSERT_TRUE(m.get_sweep(sweeps[2].sweep_id(), probe).ok()) << "a jobless sweep within the count stays";
    EXPECT_EQ(probe.rows(3).state(), v1::JOB_STATE_SUCCEEDED) << "with its rows";
    EXPECT_TRUE(m.get_sweep(sweeps[3].sweep_id(), probe).ok());
  }
  auto store = open_store(path);
  std::set<std::string> stored;
  for (const v1::Sweep& s : store->load_sweeps()) stored.insert(s.sweep_id());
  EXPECT_EQ(stored, (std::set<std::string>{sweeps[2].sweep_id(), sweeps[3].sweep_id()}));
}

// A store that counts the sweeps written into it, by id, and passes
// everything to the store it wraps.
class SweepCountingStore final : public JobStore {
 public:
  explicit SweepCountingStore(std::unique_ptr<JobStore> inner) : inner_(std::move(inner)) {
    server_id_ = inner_->server_id();
    note_seq(inner_->max_seq());
  }
  std::string describe() const override { return inner_->describe(); }
  std::vector<StoredJob> load_jobs() override { return inner_->load_jobs(); }
  std::vector<v1::Sweep> load_sweeps() override { return inner_->load_sweeps(); }
  std::map<std::string, std::size_t> load_result_sizes() override { return inner_->load_result_sizes(); }
  std::optional<v1::Result> get_result(const std::string& id, std::string* damage) override {
    return inner_->get_result(id, damage);
  }
  std::optional<v1::Scenario> get_scenario(const std::string& id) override { return inner_->get_scenario(id); }
  std::string running_marks_path() const override { return inner_->running_marks_path(); }
  int sweeps_written(const std::string& id) {
    std::lock_guard<std::mutex> lock(mu_);
    return written_[id];
  }

 protected:
  std::unique_ptr<Batch> begin() override { return std::make_unique<Counting>(*this); }

 private:
  class Counting final : public Batch {
   public:
    explicit Counting(SweepCountingStore& s) : s_(s), tx_(*s.inner_) {}
    bool put_job(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario, const Guard& g) override {
      return tx_.put_job(seq, job, scenario, g);
    }
    bool put_result(const std::string& id, const std::string& result) override { return tx_.put_result(id, result); }
    bool put_sweep(const v1::Sweep& sweep) override {
      {
        std::lock_guard<std::mutex> lock(s_.mu_);
        if (s_.refused_ == sweep.sweep_id()) {
          ++s_.refusals_;
          failed_ = true;
          s_.set_error("sweep write refused (test)");
          return false;
        }
        ++s_.written_[sweep.sweep_id()];
      }
      return tx_.put_sweep(sweep);
    }
    bool delete_job(const std::string& id) override { return tx_.delete_job(id); }
    bool delete_sweep(const std::string& id) override { return tx_.delete_sweep(id); }
    bool commit() override {  // a refused write rolls back the rest
      if (failed_ || !tx_.commit()) return false;
      std::lock_guard<std::mutex> lock(s_.mu_);
      ++s_.commits_;
      return true;
    }

   private:
    SweepCountingStore& s_;
    JobStore::Transaction tx_;
    bool failed_ = false;
  };
  std::unique_ptr<JobStore> inner_;
  std::mutex mu_;
  std::map<std::string, int> written_;
  std::string refused_;  // writes of this sweep fail
  int refusals_ = 0;
  int commits_ = 0;

 public:
  int commits() {
    std::lock_guard<std::mutex> lock(mu_);
    return commits_;
  }
  void refuse(const std::string& sweep_id) {
    std::lock_guard<std::mutex> lock(mu_);
    refused_ = sweep_id;
  }
  int refusals() {
    std::lock_guard<std::mutex> lock(mu_);
    return refusals_;
  }
};

// A sweep is stored when it is queued and once more, every row filled from
// its job, when its last row finishes; evicting its jobs later (retention
// at its bound, one old job per new one) writes it no more. It rewrote the
// whole sweep at every evicted job: a server whose oldest jobs were those
// of 3000-point sweeps ran 686 jobs/s instead of 3700.
TEST(JobManagerRetention, AFinishedSweepIsStoredOnceFilledAndEvictingItsJobsWritesItNoMore) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  v1::Scenario still = paper_proto(core::Preset::baseline);
  still.mutable_simulation()->set_duration(0.0);
  v1::Sweep first, second;
  {
    SweepCountingStore store(open_store(path));
    {
      JobManager m(store, options(1));
      m.start();
      ASSERT_TRUE(m.submit_sweep(range_sweep(still, "simulation.dt", 0.001, 0.002, 20), first).ok());
      first = wait_sweep(m, first);
      ASSERT_EQ(first.finished(), 20);
    }  // its writes flushed
    EXPECT_EQ(store.sweeps_written(first.sweep_id()), 2) << "queued, then finished";
    const std::vector<v1::Sweep> stored = store.load_sweeps();
    ASSERT_EQ(stored.size(), 1u);
    for (const v1::SweepRow& row : stored[0].rows()) {
      EXPECT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED) << row.job_id();
      EXPECT_TRUE(row.has_finished_at()) << row.job_id();
      EXPECT_EQ(row.end_reason(), v1::END_REASON_DURATION) << row.job_id();
    }
  }
  std::size_t stored_bytes = 0;
  {
    auto store = open_store(path);
    for (const auto& [id, bytes] : store->load_result_sizes()) stored_bytes += bytes;
  }
  ASSERT_GT(stored_bytes, 0u);
  SweepCountingStore store(open_store(path));
  {
    JobManagerOptions o = options(1);
    o.retain_bytes = stored_bytes + stored_bytes / 4;  // the first sweep's results and 5 more
    JobManager m(store, o);
    m.start();
    ASSERT_TRUE(m.submit_sweep(range_sweep(still, "simulation.dt", 0.003, 0.004, 20), second).ok());
    second = wait_sweep(m, second);
    ASSERT_EQ(second.finished(), 20);
    v1::Job job;
    EXPECT_EQ(m.get(first.rows(0).job_id(), job).code, Code::not_found) << "the oldest job is evicted";
    EXPECT_TRUE(m.get(first.rows(19).job_id(), job).ok()) << "the newest of the first sweep stays";
    v1::Sweep after;
    ASSERT_TRUE(m.get_sweep(first.sweep_id(), after).ok());
    for (int i = 0; i < 20; ++i)
      EXPECT_EQ(after.rows(i).SerializeAsString(), first.rows(i).SerializeAsString()) << "row " << i;
  }
  EXPECT_EQ(store.sweeps_written(first.sweep_id()), 0) << "evicting a finished sweep's jobs rewrote it";
  EXPECT_EQ(store.sweeps_written(second.sweep_id()), 2) << "queued, then finished";
  for (const v1::Sweep& s : store.load_sweeps())
    for (const v1::SweepRow& row : s.rows()) EXPECT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED) << row.job_id();
}

// A retention tighter than one sweep (every finished job evicted) while
// that sweep runs: each pass stores the sweep with the rows of the jobs it
// evicts filled, and a pass runs once per commit of the store, however
// many jobs' ends that commit holds. A pass ran after each job's end, and
// stored the whole sweep for every point: quadratic in its points (a
// 10,000-point sweep at --retain-bytes 1 ran 162 jobs/s).
TEST(JobManagerRetention, ASweepThatRetentionOutrunsIsStoredOncePerCommitNotPerPoint) {
  TempDir tmp;
  v1::Scenario still = paper_proto(core::Preset::baseline);
  still.mutable_simulation()->set_duration(0.0);
  constexpr int kPoints = 200;
  SweepCountingStore store(open_store(tmp.file("jobs.db")));
  v1::Sweep sweep;
  {
    JobManagerOptions o = options(1);
    o.retain_bytes = 1;
    o.deferred_write_delay = 100ms;  // the points' ends share commits
    JobManager m(store, o);
    m.start();
    ASSERT_TRUE(m.submit_sweep(range_sweep(still, "simulation.dt", 0.001, 0.002, kPoints), sweep).ok());
    sweep = wait_sweep(m, sweep);
    ASSERT_EQ(sweep.finished(), kPoints);
    v1::Job job;
    const std::string& last = sweep.rows(kPoints - 1).job_id();
    for (int i = 0; i < 500 && m.get(last, job).ok(); ++i) std::this_thread::sleep_for(10ms);
    EXPECT_EQ(m.get(last, job).code, Code::not_found) << "every finished job goes";
    v1::Sweep after;
    ASSERT_TRUE(m.get_sweep(sweep.sweep_id(), after).ok());
    for (const v1::SweepRow& row : after.rows()) {
      EXPECT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED) << row.job_id();
      EXPECT_EQ(row.end_reason(), v1::END_REASON_DURATION) << row.job_id();
    }
  }
  const int written = store.sweeps_written(sweep.sweep_id());
  // Queued, then at most once a pass, and a pass at most once a commit.
  EXPECT_LE(written, store.commits() + 1);
  EXPECT_LT(written, kPoints / 2) << "the sweep was stored at (nearly) every point: " << written
                                  << " writes in " << store.commits() << " commits";
  for (const v1::Sweep& s : store.load_sweeps())
    for (const v1::SweepRow& row : s.rows()) EXPECT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED) << row.job_id();
}

// A sweep whose write at its end fails (a full disk) is stored at a later
// pass, rows filled: evicting its jobs then loses nothing, also after a
// restart. A point cancelled while running is filled once its end is durable.
TEST(JobManagerRetention, AFinishedSweepWhoseWriteFailedIsStoredAgain) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = long_proto();
  v1::SweepAxis* axis = req.add_axes();
  axis->set_path("simulation.duration");
  for (const char* d : {"0", "0", "0", "500"}) axis->add_values(d);
  v1::Sweep sweep;
  std::vector<v1::Sweep> stored;
  {
    SweepCountingStore store(open_store(path));
    {
      JobManager m(store, options(1));
      m.start();
      ASSERT_TRUE(m.submit_sweep(req, sweep).ok());
      ASSERT_EQ(wait_running(m, sweep.rows(3).job_id()).state(), v1::JOB_STATE_RUNNING);
      store.refuse(sweep.sweep_id());
      v1::Job job;
      ASSERT_TRUE(m.cancel(sweep.rows(3).job_id(), job).ok());
      wait_terminal(m, sweep.rows(3).job_id());
      // The batch, then the write alone: both refused.
      for (int i = 0; i < 6000 && store.refusals() < 2; ++i) std::this_thread::sleep_for(10ms);
      ASSERT_GE(store.refusals(), 2);
      store.refuse("");
      EXPECT_EQ(store.sweeps_written(sweep.sweep_id()), 1) << "queued; its end's write refused";
      // The next job's end runs retention, which stores the sweep again.
      v1::Scenario still = paper_proto(core::Preset::baseline);
      still.mutable_simulation()->set_duration(0.0);
      ASSERT_TRUE(m.submit(still, "", job).ok());
      wait_terminal(m, job.job_id());
    }
    EXPECT_EQ(store.sweeps_written(sweep.sweep_id()), 2) << "stored again";
    stored = store.load_sweeps();
  }  // the store closed
  ASSERT_EQ(stored.size(), 1u);
  for (int i = 0; i < 4; ++i) {
    const v1::SweepRow& row = stored[0].rows(i);
    EXPECT_EQ(row.state(), i < 3 ? v1::JOB_STATE_SUCCEEDED : v1::JOB_STATE_CANCELLED) << "row " << i;
    EXPECT_TRUE(row.has_finished_at()) << "row " << i;
  }
  // Every job evicted at the start: the rows say what they said.
  auto again = open_store(path);
  JobManagerOptions evicting = options(1);
  evicting.retain_bytes = 1;
  JobManager m(*again, evicting);
  m.start();
  v1::Sweep after;
  ASSERT_TRUE(m.get_sweep(sweep.sweep_id(), after).ok());
  EXPECT_EQ(after.finished(), 4);
  for (int i = 0; i < 4; ++i) {
    v1::Job gone;
    EXPECT_EQ(m.get(sweep.rows(i).job_id(), gone).code, Code::not_found) << "row " << i;
    EXPECT_EQ(after.rows(i).state(), stored[0].rows(i).state()) << "row " << i;
  }
}

// A finished sweep whose store copy lacks what its jobs said (its write at
// its end refused, and the server stopped before a next pass; or a store
// written by an older server) is stored with its rows filled at the next
// start.
TEST(JobManagerRetention, AFinishedSweepStoredUnfilledIsFilledAtTheNextStart) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = long_proto();
  v1::SweepAxis* axis = req.add_axes();
  axis->set_path("simulation.duration");
  for (const char* d : {"0", "0", "500"}) axis->add_values(d);
  v1::Sweep sweep;
  SweepCountingStore store(open_store(path));
  {
    JobManager m(store, options(1));
    m.start();
    ASSERT_TRUE(m.submit_sweep(req, sweep).ok());
    ASSERT_EQ(wait_running(m, sweep.rows(2).job_id()).state(), v1::JOB_STATE_RUNNING);
    store.refuse(sweep.sweep_id());
    v1::Job job;
    ASSERT_TRUE(m.cancel(sweep.rows(2).job_id(), job).ok());
    wait_terminal(m, sweep.rows(2).job_id());
    for (int i = 0; i < 6000 && store.refusals() < 2; ++i) std::this_thread::sleep_for(10ms);
    ASSERT_GE(store.refusals(), 2);
  }  // stopped before any later pass
  store.refuse("");
  ASSERT_EQ(store.sweeps_written(sweep.sweep_id()), 1) << "queued only";
  const std::vector<v1::Sweep> before = store.load_sweeps();
  ASSERT_EQ(before.size(), 1u);
  for (const v1::SweepRow& row : before[0].rows())
    ASSERT_FALSE(terminal(row.state())) << "the store's copy is unfilled";
  {
    JobManager m(store, options(1));
    m.start();
  }
  EXPECT_EQ(store.sweeps_written(sweep.sweep_id()), 2) << "stored at the start";
  const std::vector<v1::Sweep> stored = store.load_sweeps();
  ASSERT_EQ(stored.size(), 1u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(stored[0].rows(i).state(), i < 2 ? v1::JOB_STATE_SUCCEEDED : v1::JOB_STATE_CANCELLED) << "row " << i;
    EXPECT_TRUE(stored[0].rows(i).has_finished_at()) << "row " << i;
  }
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
