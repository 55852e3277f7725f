#include "store_writer.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <future>
#include <mutex>
#include <thread>
#include <vector>

#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

TEST(StoreWriter, CommitsEveryWriteInOrderAndRunsWhatFollowsACommit) {
  impactsim::testing::TempDir dir;
  std::string error;
  auto store = JobStore::open(dir.file("jobs.db"), error);
  ASSERT_TRUE(store) << error;
  std::vector<std::future<bool>> done;
  std::atomic<int> committed{0};
  {
    const Logger log(LogLevel::error);
    StoreWriter writer(*store, log);
    writer.start();
    for (int i = 1; i <= 50; ++i) {
      auto w = std::make_shared<StoreWrite>();
      w->seq = i;
      w->job.set_job_id("j-" + std::to_string(i));
      w->job.set_state(v1::JOB_STATE_QUEUED);
      w->scenario = v1::Scenario();
      w->after_commit = [&] { ++committed; };
      done.push_back(writer.queue(w));
    }
    // A later update of job 1 lands after its insert.
    auto update = std::make_shared<StoreWrite>();
    update->seq = 1;
    update->job.set_job_id("j-1");
    update->job.set_state(v1::JOB_STATE_SUCCEEDED);
    done.push_back(writer.queue(update));
  }  // stop() writes what is queued
  for (auto& f : done) EXPECT_TRUE(f.get());
  EXPECT_EQ(committed.load(), 50);
  const std::vector<StoredJob> jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 50u);
  for (const StoredJob& j : jobs)
    if (j.job.job_id() == "j-1") {
      EXPECT_EQ(j.job.state(), v1::JOB_STATE_SUCCEEDED);
    }
}

// A store that records what it is asked to write; the first commit can be
// held back, so that the writes queued meanwhile form one batch.
class RecordingStore final : public JobStore {
 public:
  struct Put {
    std::int64_t seq;
    v1::JobState state;
    bool insert;
    bool operator==(const Put& o) const { return seq == o.seq && state == o.state && insert == o.insert; }
  };
  std::mutex mu;
  std::condition_variable cv;
  std::vector<Put> puts;
  std::vector<std::pair<std::string, std::string>> results;  // job id, the bytes stored
  int commits = 0;
  bool hold_first_commit = false;
  bool first_commit_started = false;
  // Every commit after the first fails, held up (a lock, a statement timeout).
  bool held = false;
  bool held_up() const override { return held; }

  std::string describe() const override { return "recording"; }
  std::vector<StoredJob> load_jobs() override { return {}; }
  std::vector<v1::Sweep> load_sweeps() override { return {}; }
  std::map<std::string, std::size_t> load_result_sizes() override { return {}; }
  std::optional<v1::Result> get_result(const std::string&, std::string*) override { return std::nullopt; }
  std::optional<v1::Scenario> get_scenario(const std::string&) override { return std::nullopt; }

  void release() {
    std::lock_guard<std::mutex> lock(mu);
    hold_first_commit = false;
    cv.notify_all();
  }
  bool wait_first_commit() {
    std::unique_lock<std::mutex> lock(mu);
    return cv.wait_for(lock, std::chrono::seconds(30), [&] { return first_commit_started; });
  }

 protected:
  class RecordingBatch final : public Batch {
   public:
    explicit RecordingBatch(RecordingStore& s) : s_(s) {}
    bool put_job(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario, const Guard&) override {
      std::lock_guard<std::mutex> lock(s_.mu);
      s_.puts.push_back({seq, job.state(), scenario != nullptr});
      return true;
    }
    bool put_result(const std::string& job_id, const std::string& result) override {
      std::lock_guard<std::mutex> lock(s_.mu);
      s_.results.emplace_back(job_id, result);
      return true;
    }
    bool put_sweep(const v1::Sweep&) override { return true; }
    bool delete_job(const std::string&) override { return true; }
    bool delete_sweep(const std::string&) override { return true; }
    bool commit() override {
      std::unique_lock<std::mutex> lock(s_.mu);
      if (s_.commits == 0) {
        s_.first_commit_started = true;
        s_.cv.notify_all();
        s_.cv.wait(lock, [&] { return !s_.hold_first_commit; });
      } else if (s_.held) {
        ++s_.commits;
        return false;
      }
      ++s_.commits;
      return true;
    }

   private:
    RecordingStore& s_;
  };
  std::unique_ptr<Batch> begin() override { return std::make_unique<RecordingBatch>(*this); }
};

using Timing = StoreWrite::Timing;

std::shared_ptr<StoreWrite> job_write(std::int64_t seq, v1::JobState state, bool insert, Timing timing) {
  auto w = std::make_shared<StoreWrite>();
  w->seq = seq;
  w->job.set_job_id("j-" + std::to_string(seq));
  w->job.set_state(state);
  if (insert) w->scenario = v1::Scenario();
  w->timing = timing;
  return w;
}

// A writer on a recording store, its first write's commit held: what is
// queued after wait_first_commit() forms the next batch, once released.
struct HeldWriter {
  RecordingStore store;
  const Logger log{LogLevel::error};
  StoreWriter writer{store, log};
  std::future<bool> first;
  explicit HeldWriter(const std::shared_ptr<StoreWrite>& w) {
    store.hold_first_commit = true;
    writer.start();
    first = writer.queue(w);
  }
  ~HeldWriter() { store.release(); }  // a failed assertion must not leave the writer held
};
using Put = RecordingStore::Put;

// Releases the held commit, checks that it and every write queued behind
// it were committed, and stops the writer: what it wrote is then in
// h.store.puts.
void release_and_stop(HeldWriter& h, std::vector<std::future<bool>> queued) {
  h.store.release();
  EXPECT_TRUE(h.first.get());
  for (std::size_t i = 0; i < queued.size(); ++i) EXPECT_TRUE(queued[i].get()) << "write " << i;
  h.writer.stop();
}

// The after-batch hook (the job manager's retention) runs once a batch,
// after every write's after_commit in it and before any of its futures
// resolves: a caller that waited for a write finds the hook run after it.
TEST(StoreWriter, TheAfterBatchHookRunsOnceABatchAfterItsCommitsAndBeforeItsFutures) {
  RecordingStore store;
  const Logger log(LogLevel::error);
  StoreWriter writer(store, log);
  std::atomic<int> hooks{0}, committed{0}, committed_at_last_hook{-1};
  writer.set_after_batch([&] {
    committed_at_last_hook = committed.load();
    ++hooks;
  });
  store.hold_first_commit = true;
  writer.start();
  auto first = job_write(1, v1::JOB_STATE_QUEUED, true, Timing::now);
  first->after_commit = [&] { ++committed; };
  std::future<bool> first_done = writer.queue(first);
  ASSERT_TRUE(store.wait_first_commit());
  std::vector<std::future<bool>> queued;
  for (int i = 2; i <= 6; ++i) {  // one batch, behind the held commit
    auto w = job_write(i, v1::JOB_STATE_QUEUED, true, Timing::now);
    w->after_commit = [&] { ++committed; };
    queued.push_back(writer.queue(w));
  }
  store.release();
  EXPECT_TRUE(first_done.get());
  EXPECT_GE(hooks.load(), 1) << "the first batch's future resolved before its hook ran";
  for (auto& f : queued) EXPECT_TRUE(f.get());
  EXPECT_EQ(hooks.load(), 2) << "one hook a batch";
  EXPECT_EQ(committed_at_last_hook.load(), 6) << "the hook ran before an after_commit of its batch";
  writer.stop();
  EXPECT_EQ(hooks.load(), 2);
  EXPECT_EQ(store.commits, 2);
}

// A job's RUNNING state (lazy) waits for the next commit of a write that is
// waited for; its end, in the same commit, replaces it: one statement, not
// two. A lazy write of another job in that commit is written.
// A batch that fails because the store held it up (a lock, a statement
// timeout, as the store says) fails whole: its writes are not tried one by
// one, each as long (review: behind a lock, the writes of a batch took a
// statement timeout each, and a submit behind them went past its client's
// deadline).
TEST(StoreWriter, ABatchTheStoreHeldUpFailsWholeNotWriteByWrite) {
  HeldWriter h(job_write(1, v1::JOB_STATE_QUEUED, true, Timing::now));
  ASSERT_TRUE(h.store.wait_first_commit());
  std::vector<std::future<bool>> queued;
  for (int seq = 2; seq <= 6; ++seq)
    queued.push_back(h.writer.queue(job_write(seq, v1::JOB_STATE_QUEUED, true, Timing::now)));
  {
    std::lock_guard<std::mutex> lock(h.store.mu);
    h.store.held = true;
  }
  h.store.release();
  EXPECT_TRUE(h.first.get());
  for (auto& f : queued) EXPECT_FALSE(f.get());
  h.writer.stop();
  std::lock_guard<std::mutex> lock(h.store.mu);
  EXPECT_EQ(h.store.commits, 2) << "the first write's, then the batch's once: no write tried alone";
}

TEST(StoreWriter, ALazyUpdateRidesWithTheNextCommitAndALaterWriteOfTheSameJobReplacesIt) {
  HeldWriter h(job_write(1, v1::JOB_STATE_QUEUED, true, Timing::now));
  ASSERT_TRUE(h.store.wait_first_commit());
  std::vector<std::future<bool>> queued;
  // Replaced by the end of job 1, and done with it.
  queued.push_back(h.writer.queue(job_write(1, v1::JOB_STATE_RUNNING, false, Timing::lazy)));
  queued.push_back(h.writer.queue(job_write(2, v1::JOB_STATE_RUNNING, false, Timing::lazy)));
  queued.push_back(h.writer.queue(job_write(1, v1::JOB_STATE_SUCCEEDED, false, Timing::now)));
  release_and_stop(h, std::move(queued));
  EXPECT_EQ(h.store.puts, (std::vector<Put>{{1, v1::JOB_STATE_QUEUED, true},
                                            {2, v1::JOB_STATE_RUNNING, false},
                                            {1, v1::JOB_STATE_SUCCEEDED, false}}));
  EXPECT_EQ(h.store.commits, 2);
}

// A posted write (nobody waits for it) has no future: it is written in its
// place among the queued ones, in the same commit, and its after_write and
// after_commit say what became of it.
TEST(StoreWriter, APostedWriteIsCommittedInOrderWithoutAFuture) {
  HeldWriter h(job_write(1, v1::JOB_STATE_QUEUED, true, Timing::now));
  ASSERT_TRUE(h.store.wait_first_commit());
  std::vector<std::future<bool>> queued;
  std::vector<std::shared_ptr<StoreWrite>> posted;
  std::promise<bool> written;
  std::atomic<int> committed{0};
  for (int seq = 2; seq <= 4; ++seq) {
    posted.push_back(job_write(seq, v1::JOB_STATE_QUEUED, true, Timing::now));
    posted.back()->after_commit = [&] { ++committed; };
  }
  posted.back()->after_write = [&](bool ok) { written.set_value(ok); };
  h.writer.post(posted[0]);
  queued.push_back(h.writer.queue(job_write(5, v1::JOB_STATE_QUEUED, true, Timing::now)));
  h.writer.post(posted[1]);
  h.writer.post(posted[2]);
  for (const auto& w : posted) EXPECT_FALSE(w->done.has_value()) << "a posted write has no promise";
  release_and_stop(h, std::move(queued));
  EXPECT_TRUE(written.get_future().get());
  EXPECT_EQ(committed.load(), 3);
  EXPECT_EQ(h.store.puts, (std::vector<Put>{{1, v1::JOB_STATE_QUEUED, true},
                                            {2, v1::JOB_STATE_QUEUED, true},
                                            {5, v1::JOB_STATE_QUEUED, true},
                                            {3, v1::JOB_STATE_QUEUED, true},
                                            {4, v1::JOB_STATE_QUEUED, true}}));
  EXPECT_EQ(h.store.commits, 2);
}

// With no other write to ride with, a lazy write is committed on its own
// (within StoreWriter::kLazyDelay; the test only waits for it, bounded).
TEST(StoreWriter, ALazyWriteAloneIsStillCommitted) {
  RecordingStore store;
  const Logger log(LogLevel::error);
  StoreWriter writer(store, log);
  writer.start();
  auto running = writer.queue(job_write(7, v1::JOB_STATE_RUNNING, false, Timing::lazy));
  ASSERT_EQ(running.wait_for(std::chrono::seconds(30)), std::future_status::ready);
  EXPECT_TRUE(running.get());
  EXPECT_EQ(store.commits, 1);
  writer.stop();
}

// An update that is not lazy is written even when a later write of the same
// job is in the same commit.
TEST(StoreWriter, AnUpdateThatIsNotLazyIsNeverReplaced) {
  HeldWriter h(job_write(9, v1::JOB_STATE_QUEUED, true, Timing::now));
  ASSERT_TRUE(h.store.wait_first_commit());
  std::vector<std::future<bool>> queued;
  queued.push_back(h.writer.queue(job_write(8, v1::JOB_STATE_RUNNING, false, Timing::now)));
  queued.push_back(h.writer.queue(job_write(8, v1::JOB_STATE_SUCCEEDED, false, Timing::now)));
  release_and_stop(h, std::move(queued));
  EXPECT_EQ(h.store.puts, (std::vector<Put>{{9, v1::JOB_STATE_QUEUED, true},
                                            {8, v1::JOB_STATE_RUNNING, false},
                                            {8, v1::JOB_STATE_SUCCEEDED, false}}));
  EXPECT_EQ(h.store.commits, 2) << "both updates in one commit";
}

// A sweep point's end (deferred) waits for the next commit and is written
// in it, never replaced, even by a later write of its job in that commit;
// it is done (its end reported) only once that commit is.
TEST(StoreWriter, ADeferredWriteRidesWithTheNextCommitAndIsNeverReplaced) {
  HeldWriter h(job_write(1, v1::JOB_STATE_QUEUED, true, Timing::now));
  ASSERT_TRUE(h.store.wait_first_commit());
  std::vector<std::future<bool>> queued;
  queued.push_back(h.writer.queue(job_write(2, v1::JOB_STATE_SUCCEEDED, false, Timing::deferred)));
  queued.push_back(h.writer.queue(job_write(3, v1::JOB_STATE_SUCCEEDED, false, Timing::deferred)));
  queued.push_back(h.writer.queue(job_write(3, v1::JOB_STATE_FAILED, false, Timing::now)));
  EXPECT_EQ(queued[0].wait_for(std::chrono::seconds(0)), std::future_status::timeout)
      << "done before any commit of it";
  release_and_stop(h, std::move(queued));
  EXPECT_EQ(h.store.puts, (std::vector<Put>{{1, v1::JOB_STATE_QUEUED, true},
                                            {2, v1::JOB_STATE_SUCCEEDED, false},
                                            {3, v1::JOB_STATE_SUCCEEDED, false},
                                            {3, v1::JOB_STATE_FAILED, false}}));
  EXPECT_EQ(h.store.commits, 2);
}

// A deferred write does not wake the writer for a commit of its own: with
// an hour's delay it waits for the next write to commit now (or the
// writer's stop), and goes into that commit.
TEST(StoreWriter, ADeferredWriteWaitsForTheNextCommitOrTheStop) {
  RecordingStore store;
  const Logger log(LogLevel::error);
  StoreWriter writer(store, log, std::chrono::hours(1));
  writer.start();
  auto end1 = writer.queue(job_write(1, v1::JOB_STATE_SUCCEEDED, false, Timing::deferred));
  auto end2 = writer.queue(job_write(2, v1::JOB_STATE_SUCCEEDED, false, Timing::deferred));
  // Not committed by itself: a wait that correct code always outlasts (an
  // hour's delay), and that a writer woken for it would not.
  EXPECT_EQ(end1.wait_for(std::chrono::milliseconds(100)), std::future_status::timeout);
  EXPECT_EQ(store.commits, 0);
  auto cancel3 = writer.queue(job_write(3, v1::JOB_STATE_CANCELLED, false, Timing::now));
  ASSERT_EQ(cancel3.wait_for(std::chrono::seconds(30)), std::future_status::ready);
  EXPECT_TRUE(cancel3.get());
  EXPECT_EQ(end1.wait_for(std::chrono::seconds(0)), std::future_status::ready) << "in the same commit";
  EXPECT_TRUE(end1.get());
  EXPECT_TRUE(end2.get());
  EXPECT_EQ(store.commits, 1);

  auto end4 = writer.queue(job_write(4, v1::JOB_STATE_SUCCEEDED, false, Timing::deferred));
  writer.stop();  // flushes it
  ASSERT_EQ(end4.wait_for(std::chrono::seconds(0)), std::future_status::ready);
  EXPECT_TRUE(end4.get());
  EXPECT_EQ(store.commits, 2);
  EXPECT_EQ(store.puts, (std::vector<Put>{{1, v1::JOB_STATE_SUCCEEDED, false},
                                          {2, v1::JOB_STATE_SUCCEEDED, false},
                                          {3, v1::JOB_STATE_CANCELLED, false},
                                          {4, v1::JOB_STATE_SUCCEEDED, false}}));
}

// A result queued with its bytes (a worker serialized it) is stored as
// those bytes, not serialized again on the writer's thread; one without is
// serialized there.
TEST(StoreWriter, AResultIsStoredAsTheBytesItWasQueuedWithOrSerializedHere) {
  RecordingStore store;
  const Logger log(LogLevel::error);
  StoreWriter writer(store, log);
  writer.start();
  auto result = std::make_shared<v1::Result>();
  result->mutable_summary()->set_steps(42);
  auto with_bytes = job_write(1, v1::JOB_STATE_SUCCEEDED, false, Timing::now);
  with_bytes->result = result;
  with_bytes->result_bytes = "bytes made by the worker";  // not what the writer would make: told apart
  auto without = job_write(2, v1::JOB_STATE_SUCCEEDED, false, Timing::now);
  without->result = result;
  auto first = writer.queue(with_bytes);
  auto second = writer.queue(without);
  ASSERT_EQ(second.wait_for(std::chrono::seconds(30)), std::future_status::ready);
  EXPECT_TRUE(first.get());
  EXPECT_TRUE(second.get());
  writer.stop();
  std::lock_guard<std::mutex> lock(store.mu);
  ASSERT_EQ(store.results.size(), 2u);
  EXPECT_EQ(store.results[0], (std::pair<std::string, std::string>{"j-1", "bytes made by the worker"}));
  EXPECT_EQ(store.results[1], (std::pair<std::string, std::string>{"j-2", result->SerializeAsString()}));
}

}  // namespace
}  // namespace impactsim::server
