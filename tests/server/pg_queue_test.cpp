// The PostgreSQL store's shared queue (pg_queue.cpp), against a real
// PostgreSQL the test starts: claims that never hand one job to two
// replicas, leases renewed, expired and re-queued, late writers refused
// (also against a second claim by the same replica), cancels, listing,
// retention, and the notifications that wake the other replicas.
#include "pg_store.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "support/store_fixtures.hpp"
#include "timestamp.hpp"

namespace impactsim::server {
namespace {

using namespace store_testing;


std::unique_ptr<JobStore> replica(const std::string& uri, const std::string& name) {
  auto store = open_ok(uri);
  if (store) store->queue()->set_replica(name);
  return store;
}

// `n` queued jobs, seq 1..n, written by a store that is no replica.
void queue_jobs(const std::string& uri, int n, bool paced = false, int first = 1) {
  auto store = open_ok(uri);
  ASSERT_NE(store, nullptr);
  v1::Scenario sc;
  if (paced) sc.mutable_stream()->set_realtime_factor(1);
  JobStore::Transaction tx(*store);
  for (int i = first; i < first + n; ++i)
    ASSERT_TRUE(tx.put_job(i, job("q-" + std::to_string(i), v1::JOB_STATE_QUEUED), &sc)) << store->last_error();
  ASSERT_TRUE(tx.commit());
}

TEST(PgQueue, ClaimsNeverHandOneJobToTwoReplicas) {
  const std::string uri = postgres().fresh_database();
  constexpr int kJobs = 300;
  queue_jobs(uri, kJobs);
  auto a = replica(uri, "a"), b = replica(uri, "b");
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  std::mutex mu;
  std::vector<std::string> claimed;
  std::map<JobStore*, std::vector<std::int64_t>> claims;
  std::vector<std::thread> workers;
  for (JobStore* store : {a.get(), b.get()})
    for (int w = 0; w < 3; ++w)
      workers.emplace_back([&, store] {
        while (std::optional<StoredJob> j = store->queue()->claim(true, 30)) {
          EXPECT_EQ(j->job.state(), v1::JOB_STATE_RUNNING);
          EXPECT_GT(j->claim, 0);
          std::lock_guard<std::mutex> lock(mu);
          claimed.push_back(j->job.job_id());
          claims[store].push_back(j->claim);
        }
      });
  for (auto& t : workers) t.join();
  EXPECT_EQ(claimed.size(), static_cast<std::size_t>(kJobs));
  EXPECT_EQ(std::set<std::string>(claimed.begin(), claimed.end()).size(), static_cast<std::size_t>(kJobs))
      << "a job was claimed twice";
  const auto held_a = a->queue()->renew(30, claims[a.get()]), held_b = b->queue()->renew(30, claims[b.get()]);
  ASSERT_TRUE(held_a && held_b);
  EXPECT_EQ(held_a->size() + held_b->size(), static_cast<std::size_t>(kJobs));
  EXPECT_GT(held_a->size(), 0u);
  EXPECT_GT(held_b->size(), 0u);
}

TEST(PgQueue, OldestFirstAndPacedJobsOnlyWhenAllowed) {
  const std::string uri = postgres().fresh_database();
  queue_jobs(uri, 1, /*paced=*/true, 1);
  queue_jobs(uri, 1, /*paced=*/false, 2);
  auto a = replica(uri, "a");
  ASSERT_NE(a, nullptr);
  std::optional<StoredJob> j = a->queue()->claim(/*paced_ok=*/false, 30);
  ASSERT_TRUE(j);
  EXPECT_EQ(j->seq, 2) << "the paced one is skipped";
  EXPECT_FALSE(a->queue()->claim(false, 30));
  j = a->queue()->claim(true, 30);
  ASSERT_TRUE(j);
  EXPECT_EQ(j->seq, 1);
  EXPECT_TRUE(j->scenario.stream().realtime_factor() > 0) << "the claim brings the scenario";
}

TEST(PgQueue, TheQueuedCountIsEveryReplicasQueuedJobsOnly) {
  const std::string uri = postgres().fresh_database();
  auto a = replica(uri, "a"), b = replica(uri, "b");
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  EXPECT_EQ(a->queue()->queued_count(), 0);
  queue_jobs(uri, 4);
  EXPECT_EQ(b->queue()->queued_count(), 4);
  ASSERT_TRUE(a->queue()->claim(true, 30));  // running: not queued
  v1::Job j;
  EXPECT_EQ(b->queue()->cancel("q-4", j), SharedQueue::Cancel::cancelled);
  EXPECT_EQ(a->queue()->queued_count(), 2);
  EXPECT_EQ(b->queue()->queued_count(), 2);
}

TEST(PgQueue, AnExpiredLeaseRequeuesTheJobAndTheLateWriterLoses) {
  const std::string uri = postgres().fresh_database();
  queue_jobs(uri, 1);
  auto a = replica(uri, "a"), b = replica(uri, "b");
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  std::optional<StoredJob> mine = a->queue()->claim(true, 0.3);
  ASSERT_TRUE(mine);
  EXPECT_EQ(b->queue()->requeue_expired(3), 0) << "not expired yet";
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  EXPECT_EQ(b->queue()->requeue_expired(3), 1);
  EXPECT_EQ(b->queue()->get_job("q-1")->job.state(), v1::JOB_STATE_QUEUED);
  std::optional<StoredJob> theirs = b->queue()->claim(true, 30);
  ASSERT_TRUE(theirs);
  EXPECT_EQ(theirs->job.job_id(), "q-1");
  EXPECT_NE(theirs->claim, mine->claim);
  // a wakes up and writes its end: refused, and told why.
  v1::Job done = mine->job;
  done.set_state(v1::JOB_STATE_SUCCEEDED);
  {
    JobStore::Transaction tx(*a);
    EXPECT_FALSE(tx.put_job(mine->seq, done, nullptr, {mine->claim, false}));
    EXPECT_FALSE(tx.commit());
  }
  EXPECT_NE(a->last_error().find("is not this replica's any more"), std::string::npos) << a->last_error();
  {
    // A progress write under the lost claim is dropped without an error.
    JobStore::Transaction tx(*a);
    EXPECT_TRUE(tx.put_job(mine->seq, mine->job, nullptr, {mine->claim, true}));
    EXPECT_TRUE(tx.commit());
  }
  EXPECT_EQ(b->queue()->get_job("q-1")->job.state(), v1::JOB_STATE_RUNNING) << "b's claim is untouched";
  EXPECT_TRUE(a->queue()->renew(30, {mine->claim})->empty()) << "a holds nothing";
  ASSERT_EQ(b->queue()->renew(30, {theirs->claim})->size(), 1u);
  {
    JobStore::Transaction tx(*b);
    EXPECT_TRUE(tx.put_job(theirs->seq, done, nullptr, {theirs->claim, false})) << b->last_error();
    EXPECT_TRUE(tx.commit());
  }
  EXPECT_EQ(a->queue()->get_job("q-1")->job.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_TRUE(b->queue()->renew(30, {theirs->claim})->empty()) << "a finished job holds no lease";
}

// One replica claims the same job twice (it was cut off longer than its
// lease, the job went back to the queue, and a worker of the same replica
// took it again): the first claim's writes are refused, not mistaken for
// the second's.
TEST(PgQueue, AClaimIsItsOwnNotTheReplicas) {
  const std::string uri = postgres().fresh_database();
  queue_jobs(uri, 1);
  auto a = replica(uri, "a");
  ASSERT_NE(a, nullptr);
  std::optional<StoredJob> first = a->queue()->claim(true, 0.2);
  ASSERT_TRUE(first);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  ASSERT_EQ(a->queue()->requeue_expired(3), 1);
  std::optional<StoredJob> second = a->queue()->claim(true, 30);
  ASSERT_TRUE(second);
  EXPECT_NE(first->claim, second->claim);
  v1::Job done = first->job;
  done.set_state(v1::JOB_STATE_CANCELLED);
  {
    JobStore::Transaction tx(*a);
    EXPECT_FALSE(tx.put_job(first->seq, done, nullptr, {first->claim, false}));
  }
  EXPECT_EQ(a->queue()->get_job("q-1")->job.state(), v1::JOB_STATE_RUNNING);
}

// A claim that the replica does not run (its answer was lost with the
// connection, or the job's end could not be written) is not renewed for
// ever: it is not listed, so it expires and goes back to the queue.
TEST(PgQueue, AClaimNothingRunsIsNotRenewedAndExpires) {
  const std::string uri = postgres().fresh_database();
  queue_jobs(uri, 2);
  auto a = replica(uri, "a");
  ASSERT_NE(a, nullptr);
  std::optional<StoredJob> runs = a->queue()->claim(true, 0.3), orphan = a->queue()->claim(true, 0.3);
  ASSERT_TRUE(runs && orphan);
  const auto held = a->queue()->renew(30, {runs->claim});
  ASSERT_TRUE(held);
  ASSERT_EQ(held->size(), 1u);
  EXPECT_EQ((*held)[0].job_id, runs->job.job_id());
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  EXPECT_EQ(a->queue()->requeue_expired(3), 1) << "only the one nothing renewed";
  EXPECT_EQ(a->queue()->get_job(orphan->job.job_id())->job.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(a->queue()->get_job(runs->job.job_id())->job.state(), v1::JOB_STATE_RUNNING);
  // A drain gives back the rest; a cancel asked for meanwhile ends it instead.
  v1::Job j;
  ASSERT_EQ(a->queue()->cancel(runs->job.job_id(), j), SharedQueue::Cancel::requested);
  EXPECT_EQ(a->queue()->release_mine(), 1);
  EXPECT_EQ(a->queue()->get_job(runs->job.job_id())->job.state(), v1::JOB_STATE_CANCELLED);
  std::optional<StoredJob> again = a->queue()->claim(true, 30);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->job.job_id(), orphan->job.job_id());
  EXPECT_EQ(a->queue()->give_back(again->claim), 1);
  EXPECT_EQ(a->queue()->get_job(orphan->job.job_id())->job.state(), v1::JOB_STATE_QUEUED);
}

// A job whose replica dies while it runs goes back to the queue, its lost
// run counted; at --max-interrupted-runs it ends FAILED instead, so that a
// job that takes its replica down does not take every replica down in turn
// (review: it circulated for ever). A run given back by a drain is not lost.
TEST(PgQueue, ALostRunIsCountedAndTheLastOneEndsTheJobFailed) {
  const std::string uri = postgres().fresh_database();
  queue_jobs(uri, 1);
  auto a = replica(uri, "a"), b = replica(uri, "b");
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  auto lose = [&](JobStore& at) {
    std::optional<StoredJob> j = at.queue()->claim(true, 0.2);
    ASSERT_TRUE(j);
    v1::Job running = j->job;
    running.set_progress(0.5);
    JobStore::Transaction tx(at);
    ASSERT_TRUE(tx.put_job(j->seq, running, nullptr, {j->claim, false}));
    ASSERT_TRUE(tx.commit());
    std::this_thread::sleep_for(std::chrono::milliseconds(400));
  };
  lose(*a);
  ASSERT_EQ(b->queue()->requeue_expired(2), 1);
  v1::Job j = b->queue()->get_job("q-1")->job;
  EXPECT_EQ(j.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(j.interrupted_runs(), 1u);
  EXPECT_EQ(j.progress(), 0.0) << "back in the queue, it has not started";
  EXPECT_FALSE(j.has_started_at());
  // A drain's give-back is not a lost run.
  std::optional<StoredJob> given = b->queue()->claim(true, 30);
  ASSERT_TRUE(given);
  EXPECT_EQ(given->job.interrupted_runs(), 1u);
  ASSERT_EQ(b->queue()->release_mine(), 1);
  EXPECT_EQ(b->queue()->get_job("q-1")->job.interrupted_runs(), 1u);
  // With lost runs, it is claimed only by a worker that may run such a job
  // (one at a time per replica).
  EXPECT_FALSE(b->queue()->claim(true, 30, /*suspect_ok=*/false));
  lose(*b);
  ASSERT_EQ(a->queue()->requeue_expired(2), 1);
  j = a->queue()->get_job("q-1")->job;
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.interrupted_runs(), 2u);
  EXPECT_EQ(j.error().rfind("interrupted: its server (or replica) stopped while it ran, 2 time(s)", 0), 0u)
      << j.error();
  EXPECT_TRUE(j.has_finished_at());
  EXPECT_FALSE(a->queue()->claim(true, 30)) << "a failed job is not queued again";
  std::vector<StoredJob> failed;
  ASSERT_TRUE(a->queue()->list(v1::JOB_STATE_FAILED, 0, 10, false, failed));
  EXPECT_EQ(failed.size(), 1u);
  // Finished in the database too: retention by age takes it.
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(a->queue()->evict(0.01, 0), 1);
}

TEST(PgQueue, CancelQueuedRunningAndFinishedJobs) {
  const std::string uri = postgres().fresh_database();
  queue_jobs(uri, 3);
  auto a = replica(uri, "a"), b = replica(uri, "b");
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  std::optional<StoredJob> running = a->queue()->claim(true, 30);  // q-1
  ASSERT_TRUE(running);
  v1::Job j;
  EXPECT_EQ(b->queue()->cancel("q-2", j), SharedQueue::Cancel::cancelled);
  EXPECT_EQ(j.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(a->queue()->get_job("q-2")->job.error(), "cancelled by request before it started");
  EXPECT_EQ(b->queue()->cancel("q-1", j), SharedQueue::Cancel::requested);
  const auto held = a->queue()->renew(30, {running->claim});
  ASSERT_TRUE(held);
  ASSERT_EQ(held->size(), 1u);
  EXPECT_TRUE((*held)[0].cancel_requested) << "the replica running it reads the request at its renewal";
  EXPECT_EQ(b->queue()->cancel("q-2", j), SharedQueue::Cancel::finished);
  EXPECT_EQ(b->queue()->cancel("nope", j), SharedQueue::Cancel::not_found);
  // A cancel asked for at a replica that then died: the job ends at lease expiry.
  std::optional<StoredJob> orphan = b->queue()->claim(true, 0.2);  // q-3
  ASSERT_TRUE(orphan);
  EXPECT_EQ(a->queue()->cancel("q-3", j), SharedQueue::Cancel::requested);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  EXPECT_EQ(a->queue()->requeue_expired(3), 1);
  EXPECT_EQ(a->queue()->get_job("q-3")->job.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_FALSE(a->queue()->claim(true, 30)) << "a cancelled job is not queued again";
}

TEST(PgQueue, ListGetAndKeysAreEveryReplicas) {
  const std::string uri = postgres().fresh_database();
  auto a = replica(uri, "a"), b = replica(uri, "b");
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  const std::int64_t s1 = a->queue()->next_job_seq(), s2 = b->queue()->next_job_seq(), s3 = a->queue()->next_job_seq();
  EXPECT_LT(s1, s2);
  EXPECT_LT(s2, s3) << "one sequence for every replica";
  v1::Scenario sc;
  for (int i = 1; i <= 5; ++i) {
    JobStore& by = i % 2 ? *a : *b;
    JobStore::Transaction tx(by);
    v1::Job q = job("k-" + std::to_string(i), v1::JOB_STATE_QUEUED);
    q.set_idempotency_key("key-" + std::to_string(i));
    q.set_sweep_id(i <= 3 ? "sw" : "");
    ASSERT_TRUE(tx.put_job(i, q, &sc));
    ASSERT_TRUE(tx.commit());
  }
  {
    // The same key at the other replica is refused by the database.
    JobStore::Transaction tx(*b);
    v1::Job dup = job("k-9", v1::JOB_STATE_QUEUED);
    dup.set_idempotency_key("key-1");
    EXPECT_FALSE(tx.put_job(9, dup, &sc));
  }
  EXPECT_EQ(b->queue()->find_by_key("key-1")->job.job_id(), "k-1");
  EXPECT_FALSE(b->queue()->find_by_key("key-9"));
  std::vector<StoredJob> page;
  ASSERT_TRUE(b->queue()->list(v1::JOB_STATE_UNSPECIFIED, 0, 2, false, page));
  ASSERT_EQ(page.size(), 2u);
  EXPECT_EQ(page[0].seq, 1);
  EXPECT_EQ(page[1].seq, 2);
  page.clear();
  ASSERT_TRUE(b->queue()->list(v1::JOB_STATE_UNSPECIFIED, 2, 10, false, page));
  ASSERT_EQ(page.size(), 3u);
  EXPECT_EQ(page[0].seq, 3);
  page.clear();
  ASSERT_TRUE(b->queue()->list(v1::JOB_STATE_UNSPECIFIED, 0, 2, true, page));
  ASSERT_EQ(page.size(), 2u);
  EXPECT_EQ(page[0].seq, 5);
  EXPECT_EQ(page[1].seq, 4);
  page.clear();
  ASSERT_TRUE(b->queue()->list(v1::JOB_STATE_UNSPECIFIED, 4, 10, true, page));
  ASSERT_EQ(page.size(), 3u);
  EXPECT_EQ(page[0].seq, 3);
  ASSERT_TRUE(a->queue()->claim(true, 30));  // k-1 runs
  page.clear();
  ASSERT_TRUE(b->queue()->list(v1::JOB_STATE_RUNNING, 0, 10, false, page));
  ASSERT_EQ(page.size(), 1u);
  EXPECT_EQ(page[0].job.job_id(), "k-1");
  EXPECT_EQ(page[0].job.state(), v1::JOB_STATE_RUNNING) << "the state column wins over the blob";
  EXPECT_EQ(b->queue()->sweep_jobs("sw")->size(), 3u);
  EXPECT_FALSE(b->queue()->get_job("nope"));
}

TEST(PgQueue, AChangeAtOneReplicaWakesTheOther) {
  const std::string uri = postgres().fresh_database();
  auto a = replica(uri, "a"), b = replica(uri, "b");
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  std::mutex mu;
  std::condition_variable cv;
  int wakes = 0;
  std::vector<SharedQueue::Change> seen;
  b->queue()->on_change([&](const std::vector<SharedQueue::Change>& changes) {
    std::lock_guard<std::mutex> lock(mu);
    ++wakes;
    seen.insert(seen.end(), changes.begin(), changes.end());
    cv.notify_all();
  });
  auto wait_for_wake = [&](int n) {
    std::unique_lock<std::mutex> lock(mu);
    return cv.wait_for(lock, std::chrono::seconds(10), [&] { return wakes >= n; });
  };
  ASSERT_TRUE(wait_for_wake(1)) << "the listener's first wake, once it listens";
  int before;
  {
    std::lock_guard<std::mutex> lock(mu);
    before = wakes;
  }
  v1::Scenario sc;
  {
    JobStore::Transaction tx(*a);
    ASSERT_TRUE(tx.put_job(1, job("w-1", v1::JOB_STATE_QUEUED), &sc));
    ASSERT_TRUE(tx.commit());
  }
  EXPECT_TRUE(wait_for_wake(before + 1)) << "a's insert did not wake b";
  {
    std::lock_guard<std::mutex> lock(mu);
    before = wakes;
    ASSERT_FALSE(seen.empty());
    EXPECT_EQ(seen.back().job_id, "w-1");
    EXPECT_EQ(seen.back().state, v1::JOB_STATE_QUEUED);
  }
  const std::optional<StoredJob> claimed = a->queue()->claim(true, 30);
  ASSERT_TRUE(claimed);
  EXPECT_TRUE(wait_for_wake(before + 1)) << "a's claim did not wake b";
  {
    std::lock_guard<std::mutex> lock(mu);
    EXPECT_EQ(seen.back().job_id, "w-1");
    EXPECT_EQ(seen.back().state, v1::JOB_STATE_RUNNING);
  }
  // A lease renewal says nothing: it changes neither the state nor the job.
  {
    std::lock_guard<std::mutex> lock(mu);
    before = wakes;
  }
  ASSERT_EQ(a->queue()->renew(30, {claimed->claim})->size(), 1u);
  {
    JobStore::Transaction tx(*a);  // a change that does notify, after the renewal
    ASSERT_TRUE(tx.delete_job("w-1"));
    ASSERT_TRUE(tx.commit());
  }
  EXPECT_TRUE(wait_for_wake(before + 1));
  {
    std::lock_guard<std::mutex> lock(mu);
    EXPECT_EQ(seen.back().state, v1::JOB_STATE_UNSPECIFIED) << "deleted";
    EXPECT_EQ(wakes, before + 1) << "the renewal woke b";
  }
  b.reset();  // stops its listener
}

// Retention in the database: by age and, oldest first, by the bytes of the
// finished jobs' results; unfinished jobs never go; a sweep's rows keep
// what their deleted jobs said, and a sweep whose jobs are all gone goes
// --retain-seconds after its last row's end; a freed idempotency key can be
// used again.
TEST(PgQueue, RetentionByAgeBytesAndCountKeepsSweepRows) {
  const std::string uri = postgres().fresh_database();
  auto a = replica(uri, "a");
  ASSERT_NE(a, nullptr);
  v1::Scenario sc;
  v1::Result r;
  r.mutable_summary()->set_end_reason(v1::END_REASON_IMPACT);
  r.mutable_summary()->set_steps(1);
  for (int i = 0; i < 200; ++i) r.add_impacts()->set_impulse(i);  // a result of some size
  const std::size_t each = r.ByteSizeLong();
  {
    JobStore::Transaction tx(*a);
    for (int i = 1; i <= 4; ++i) {
      v1::Job q = job("r-" + std::to_string(i), v1::JOB_STATE_QUEUED);
      q.set_sweep_id("sw");
      q.set_idempotency_key("key-" + std::to_string(i));
      ASSERT_TRUE(tx.put_job(i, q, &sc));
    }
    ASSERT_TRUE(tx.put_job(5, job("r-5", v1::JOB_STATE_QUEUED), &sc));  // stays unfinished
    v1::Sweep sweep;
    sweep.set_sweep_id("sw");
    for (int i = 1; i <= 4; ++i) sweep.add_rows()->set_job_id("r-" + std::to_string(i));
    ASSERT_TRUE(tx.put_sweep(sweep));
    ASSERT_TRUE(tx.commit());
  }
  for (int i = 1; i <= 4; ++i) {  // finished one after another, r-1 first
    JobStore::Transaction tx(*a);
    v1::Job done = job("r-" + std::to_string(i), v1::JOB_STATE_SUCCEEDED);
    done.set_sweep_id("sw");
    done.set_idempotency_key("key-" + std::to_string(i));
    *done.mutable_summary() = r.summary();
    *done.mutable_finished_at() = now_timestamp();
    ASSERT_TRUE(tx.put_job(i, done, nullptr));
    ASSERT_TRUE(tx.put_result(done.job_id(), r));
    ASSERT_TRUE(tx.commit());
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(a->queue()->evict(0, 0), 0) << "no limits, nothing goes";
  // A batch at a time, the oldest first (review: an unbounded eviction held
  // the connection past the leases).
  EXPECT_EQ(a->queue()->evict(0, 2 * each + each / 2, 1), 1);
  EXPECT_FALSE(a->queue()->get_job("r-1"));
  EXPECT_TRUE(a->queue()->get_job("r-2"));
  // Room for two results: the two oldest go.
  EXPECT_EQ(a->queue()->evict(0, 2 * each + each / 2), 1);
  EXPECT_FALSE(a->queue()->get_job("r-1"));
  EXPECT_FALSE(a->queue()->get_job("r-2"));
  EXPECT_TRUE(a->queue()->get_job("r-3"));
  EXPECT_FALSE(a->get_result("r-1"));
  EXPECT_TRUE(a->get_result("r-3"));
  const std::optional<v1::Sweep> sweep = a->queue()->get_sweep("sw");
  ASSERT_TRUE(sweep);
  EXPECT_EQ(sweep->rows(0).state(), v1::JOB_STATE_SUCCEEDED) << "the row keeps what its job said";
  EXPECT_EQ(sweep->rows(0).end_reason(), v1::END_REASON_IMPACT);
  // By count (--retain-jobs): one finished job kept, the newest; the
  // unfinished one neither counts nor goes.
  EXPECT_EQ(a->queue()->evict(0, 0, SharedQueue::kEvictBatch, 1), 1);
  EXPECT_FALSE(a->queue()->get_job("r-3"));
  EXPECT_TRUE(a->queue()->get_job("r-4"));
  EXPECT_TRUE(a->queue()->get_job("r-5"));
  EXPECT_EQ(a->queue()->evict(0, 0, SharedQueue::kEvictBatch, 1), 0) << "one is kept";
  // By bytes, the rest: the sweep has no job left, and keeps its rows.
  EXPECT_EQ(a->queue()->evict(0, 1), 1);
  EXPECT_FALSE(a->queue()->get_job("r-4"));
  EXPECT_TRUE(a->queue()->get_job("r-5")) << "unfinished: it stays";
  EXPECT_FALSE(a->queue()->find_by_key("key-1")) << "its key is free again";
  const std::optional<v1::Sweep> jobless = a->queue()->get_sweep("sw");
  ASSERT_TRUE(jobless);
  EXPECT_EQ(jobless->rows(3).state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_TRUE(jobless->rows(3).has_finished_at()) << "the row keeps its job's end";
  EXPECT_EQ(a->queue()->evict(10, 0), 0) << "its last row ended less than 10 s ago";
  EXPECT_TRUE(a->queue()->get_sweep("sw"));
  // By age: its last row ended more than 0.2 s ago, and the sweep goes.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(a->queue()->evict(0.2, 0), 0) << "no job left to go";
  EXPECT_FALSE(a->queue()->get_sweep("sw")) << "the sweep went --retain-seconds after its last row's end";
}

}  // namespace
}  // namespace impactsim::server
