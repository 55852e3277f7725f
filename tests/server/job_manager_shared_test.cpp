// The job manager on a shared store (job_manager_shared.cpp): two managers
// on one real PostgreSQL, in one process, so that the thread sanitizer sees
// the workers, lease rounds and listeners of both.
#include <gtest/gtest.h>

#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "job_manager.hpp"
#include "support/job_manager_fixtures.hpp"
#include "support/postgres.hpp"

namespace impactsim::server {
namespace {

using namespace std::chrono_literals;
using namespace manager_testing;

// A PostgreSQL of the test's own, a fresh database on it, and two stores
// (two replicas' connections) on that database.
struct TwoStores {
  std::unique_ptr<impactsim::testing::PostgresServer> pg;
  std::unique_ptr<JobStore> a, b;
  ::testing::AssertionResult open() {
    std::string error;
    pg = impactsim::testing::PostgresServer::start(error);
    if (!pg) return ::testing::AssertionFailure() << error;
    const std::string uri = pg->fresh_database();
    a = open_store(uri);
    b = open_store(uri);
    if (!a || !b) return ::testing::AssertionFailure() << "cannot open " << uri;
    return ::testing::AssertionSuccess();
  }
};

// A PostgreSQL of the test's own and one store on a fresh database of it,
// whose statements time out after `statement_timeout_seconds`.
struct TimedStore {
  std::unique_ptr<impactsim::testing::PostgresServer> pg;
  std::string uri;
  std::unique_ptr<JobStore> store;
  ::testing::AssertionResult open(double statement_timeout_seconds) {
    std::string error;
    pg = impactsim::testing::PostgresServer::start(error);
    if (!pg) return ::testing::AssertionFailure() << error;
    uri = pg->fresh_database();
    store = JobStore::open(uri, error, statement_timeout_seconds);
    if (!store) return ::testing::AssertionFailure() << error;
    return ::testing::AssertionSuccess();
  }
};

// Two managers on one PostgreSQL database, in one process (so that the
// thread sanitizer sees the workers, the lease rounds and the listeners of
// both): every job of a batch submitted at A is run by one of them, once,
// read at B with A's result, and a job cancelled at B while A runs it ends
// CANCELLED.
TEST(JobManagerReplicas, TwoManagersShareOneQueue) {
  TwoStores stores;
  ASSERT_TRUE(stores.open());
  JobManagerOptions o = options(2);
  o.lease_seconds = 3;
  JobManager a(*stores.a, o), b(*stores.b, o);
  a.start();
  b.start();
  std::vector<std::string> ids;
  std::vector<v1::Scenario> scenarios;
  for (int i = 0; i < 24; ++i) {
    core::Scenario s = core::paper_scenario(i % 2 ? core::Preset::proposed : core::Preset::baseline);
    s.theta0[2] += i * 1e-9;
    s.simulation.sample_every = 50;
    scenarios.push_back(schema::to_proto(s));
    v1::Job job;
    ASSERT_TRUE(a.submit(scenarios.back(), "", job).ok());
    ids.push_back(job.job_id());
  }
  for (std::size_t i = 0; i < ids.size(); ++i) {
    // Read where it was submitted and where it was not: a replica seen to
    // report the end also has the result (the database is told first).
    JobManager& reader = i % 2 ? a : b;
    const v1::Job end = wait_terminal(reader, ids[i]);
    ASSERT_EQ(end.state(), v1::JOB_STATE_SUCCEEDED) << ids[i] << ": " << end.error();
    std::shared_ptr<const v1::Result> r;
    const Status st = reader.result(ids[i], r);
    ASSERT_TRUE(st.ok()) << ids[i] << ": " << st.message;
    const core::Result expected = simulate_proto(scenarios[i]);
    EXPECT_EQ(r->summary().first_impact().impulse(), expected.summary.first_impact->impulse) << ids[i];
  }
  // Paced to real time (500 s): still running when the cancel, read at
  // the runner's next lease round, arrives.
  v1::Scenario paced_long = long_proto();
  paced_long.mutable_stream()->set_realtime_factor(1);
  {
    // Readers of one result share one copy while they hold it (a slow
    // reader of a big result costs its bytes once, not once per reader).
    std::shared_ptr<const v1::Result> first, second;
    ASSERT_TRUE(b.result(ids[0], first).ok());
    ASSERT_TRUE(b.result(ids[0], second).ok());
    EXPECT_EQ(first.get(), second.get());
    ASSERT_TRUE(a.result(ids[0], second).ok());
    EXPECT_NE(first.get(), second.get()) << "each replica has its own";
  }
  v1::Job long_job;
  ASSERT_TRUE(a.submit(paced_long, "", long_job).ok());
  wait_running(b, long_job.job_id());
  v1::Job now;
  ASSERT_TRUE(b.cancel(long_job.job_id(), now).ok());
  EXPECT_EQ(wait_terminal(a, long_job.job_id()).state(), v1::JOB_STATE_CANCELLED);
  v1::ListJobsResponse list;
  ASSERT_TRUE(b.list(v1::JOB_STATE_UNSPECIFIED, 1000, "", list).ok());
  EXPECT_EQ(list.jobs_size(), 25);
  a.drain(1000ms);
  b.drain(1000ms);
}

// Review: a replica whose server could not bind its port returned without
// drain(); the manager's destructor cancelled the job it had just claimed
// and wrote it CANCELLED "cancelled by request". Destroyed without a drain,
// a replica gives its running jobs back, and another one runs them.
TEST(JobManagerReplicas, AReplicaDestroyedWithoutADrainGivesItsJobsBack) {
  TwoStores stores;
  ASSERT_TRUE(stores.open());
  JobManagerOptions o = options(1);
  o.lease_seconds = 3;
  v1::Scenario paced = long_proto();
  paced.mutable_stream()->set_realtime_factor(50);  // ~10 s of a 500 s run
  v1::Job job;
  {
    JobManager a(*stores.a, o);
    a.start();
    ASSERT_TRUE(a.submit(paced, "", job).ok());
    wait_running(a, job.job_id());
  }  // no drain
  JobManager b(*stores.b, o);
  b.start();
  v1::Job seen;
  ASSERT_TRUE(b.get(job.job_id(), seen).ok());
  EXPECT_NE(seen.state(), v1::JOB_STATE_CANCELLED) << seen.error();
  wait_running(b, job.job_id());  // claimed again, here
  ASSERT_TRUE(b.cancel(job.job_id(), seen).ok());
  EXPECT_EQ(wait_terminal(b, job.job_id()).state(), v1::JOB_STATE_CANCELLED);
  b.drain(1000ms);
}

// Review: on a shared store a sweep refused for a taken point key had its
// earlier points queued already, and they ran. The keys are checked in the
// database before any point is inserted; retried, the sweep is its jobs.
TEST(JobManagerReplicas, ASweepWhosePointKeyIsTakenQueuesNothing) {
  TwoStores stores;
  ASSERT_TRUE(stores.open());
  JobManagerOptions o = options(1);
  JobManager a(*stores.a, o), b(*stores.b, o);
  a.start();
  b.start();
  v1::Job other;
  ASSERT_TRUE(b.submit(paper_proto(core::Preset::proposed), "kk/2", other).ok());
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = paper_proto(core::Preset::baseline);
  v1::SweepAxis* kappa = req.add_axes();
  kappa->set_path("controller.kappa");
  for (int i = 0; i < 4; ++i) kappa->add_values(std::to_string(1000 * (i + 1)));
  req.set_idempotency_key("kk");
  v1::Sweep sweep;
  const Status st = a.submit_sweep(req, sweep);
  EXPECT_EQ(st.code, Code::failed_precondition);
  EXPECT_NE(st.message.find("idempotency key 'kk/2' was used for job " + other.job_id()), std::string::npos)
      << st.message;
  v1::ListJobsResponse all;
  ASSERT_TRUE(a.list(v1::JOB_STATE_UNSPECIFIED, 1000, "", all).ok());
  ASSERT_EQ(all.jobs_size(), 1) << "only the other job";
  EXPECT_EQ(all.jobs(0).job_id(), other.job_id());
  req.set_idempotency_key("k2");
  ASSERT_TRUE(a.submit_sweep(req, sweep).ok());
  v1::Sweep again;
  ASSERT_TRUE(b.submit_sweep(req, again).ok()) << "retried at the other replica";
  ASSERT_EQ(again.rows_size(), 4);
  for (int p = 0; p < 4; ++p) EXPECT_EQ(again.rows(p).job_id(), sweep.rows(p).job_id()) << p;
  EXPECT_EQ(again.sweep_id(), sweep.sweep_id()) << "the same sweep, not a second over its jobs";
  a.drain(1000ms);
  b.drain(1000ms);
}

// A sweep the database refuses once its points are queued (its own row
// held up by a lock, past the statement timeout) is UNAVAILABLE, its points
// cancelled and their keys freed: the retry with the same key makes the
// points anew and they run (review: the retry took the cancelled points for
// its own, and the sweep came back all CANCELLED).
TEST(JobManagerReplicas, ASweepRefusedAfterItsPointsWereQueuedIsRetriedAnew) {
  TimedStore db;
  ASSERT_TRUE(db.open(/*statement_timeout_seconds=*/0.5));
  const std::string& uri = db.uri;
  JobManager a(*db.store, options(1));
  a.start();
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = paper_proto(core::Preset::baseline);
  v1::SweepAxis* kappa = req.add_axes();
  kappa->set_path("controller.kappa");
  for (int i = 0; i < 3; ++i) kappa->add_values(std::to_string(1000 * (i + 1)));
  req.set_idempotency_key("retried");
  v1::Sweep sweep;
  {
    impactsim::testing::HeldLock lock(uri, "LOCK TABLE sweeps IN EXCLUSIVE MODE", std::chrono::seconds(60));
    ASSERT_TRUE(lock.held());
    const Status st = a.submit_sweep(req, sweep);
    EXPECT_EQ(st.code, Code::unavailable) << st.message;
  }
  ASSERT_TRUE(a.submit_sweep(req, sweep).ok());
  sweep = wait_sweep(a, sweep);
  ASSERT_EQ(sweep.rows_size(), 3);
  for (const v1::SweepRow& row : sweep.rows()) EXPECT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED) << row.job_id();
  // The retry's points are new jobs (the refused attempt's, cancelled or
  // finished before the cancel, are the other three).
  std::set<std::string> rows;
  for (const v1::SweepRow& row : sweep.rows()) rows.insert(row.job_id());
  v1::ListJobsResponse all;
  ASSERT_TRUE(a.list(v1::JOB_STATE_UNSPECIFIED, 1000, "", all).ok());
  ASSERT_EQ(all.jobs_size(), 6);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(rows.count(all.jobs(i).job_id()), 0u) << "oldest first: the refused ones";
  a.drain(1000ms);
}

// A job whose end the database refused (the results table held by a lock,
// past the statement timeout) goes back to the queue at the next lease
// round and runs again, not counted as a lost run (review: its claim was
// left to expire, as if its replica had died, and three such ends failed a
// healthy job).
TEST(JobManagerReplicas, AnEndTheStoreRefusedGoesBackUncounted) {
  TimedStore db;
  ASSERT_TRUE(db.open(/*statement_timeout_seconds=*/0.3));
  const std::string& uri = db.uri;
  JobManagerOptions o = options(1);
  o.lease_seconds = 1.5;
  o.max_refused_ends = 1000;  // not the bound of the test below
  JobManager a(*db.store, o);
  a.start();
  v1::Job job;
  {
    impactsim::testing::HeldLock lock(uri, "LOCK TABLE results IN EXCLUSIVE MODE", std::chrono::seconds(60));
    ASSERT_TRUE(lock.held());
    ASSERT_TRUE(a.submit(paper_proto(core::Preset::baseline), "", job).ok());
    std::this_thread::sleep_for(3s);  // ends refused, given back, claimed again, for two leases
  }
  const v1::Job done = wait_terminal(a, job.job_id());
  EXPECT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(done.interrupted_runs(), 0u) << "its replica never stopped";
  a.drain(1000ms);
}

// ... but a job whose end is refused time after time (a result the
// database cannot take in time) is not run for ever: at the
// max_refused_ends-th refusal its end is written without its result,
// FAILED, saying why (review: 34 runs in 90 s, for ever).
TEST(JobManagerReplicas, AJobWhoseEndIsAlwaysRefusedEndsFailed) {
  TimedStore db;
  ASSERT_TRUE(db.open(/*statement_timeout_seconds=*/0.3));
  JobManagerOptions o = options(1);
  o.lease_seconds = 1.5;
  o.max_refused_ends = 2;
  JobManager a(*db.store, o);
  a.start();
  impactsim::testing::HeldLock lock(db.uri, "LOCK TABLE results IN EXCLUSIVE MODE", std::chrono::seconds(60));
  ASSERT_TRUE(lock.held());
  v1::Job job;
  ASSERT_TRUE(a.submit(paper_proto(core::Preset::baseline), "", job).ok());
  const v1::Job done = wait_terminal(a, job.job_id());
  EXPECT_EQ(done.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(done.error().rfind("its end could not be written to the store 2 times (last: ", 0), 0u) << done.error();
  EXPECT_EQ(done.summary().failure().kind(), v1::FAILURE_KIND_UNSTORABLE);
  EXPECT_EQ(done.interrupted_runs(), 0u);
  lock.release();
  std::shared_ptr<const v1::Result> result;
  const Status st = a.result(job.job_id(), result);
  EXPECT_TRUE(!st.ok() || result->columns().t_size() == 0) << "no result kept";
  a.drain(1000ms);
}

// Review: after a database outage longer than the leases, the first replica
// back took every other replica's expired leases for lost and re-ran their
// jobs, though those replicas were alive and renewed a moment later. A
// replica takes expired leases back only once its own lease rounds have
// reached the database for a whole lease; its start counts as a failure.
// Here a job whose lease lapsed is not taken back within b's first three
// rounds (its lease is 30 s); before, b re-ran it (a paper run: done at once).
TEST(JobManagerReplicas, ExpiredLeasesAreTakenBackOnlyAfterALeaseOfRenewals) {
  TwoStores stores;
  ASSERT_TRUE(stores.open());
  SharedQueue* dead = stores.a->queue();
  dead->set_replica("dead-replica");
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  {
    JobStore::Transaction tx(*stores.a);
    v1::Job j;
    j.set_job_id("dead-1");
    j.set_state(v1::JOB_STATE_QUEUED);
    ASSERT_TRUE(tx.put_job(dead->next_job_seq(), j, &sc));
    ASSERT_TRUE(tx.commit());
  }
  ASSERT_TRUE(dead->claim(true, 0.001)) << "its lease lapses at once";
  JobManagerOptions o = options(1);
  o.lease_seconds = 30;
  JobManager b(*stores.b, o);
  b.start();
  std::this_thread::sleep_for(3s);  // b's lease rounds: every min(1 s, lease / 3)
  v1::Job seen;
  ASSERT_TRUE(b.get("dead-1", seen).ok());
  EXPECT_EQ(seen.state(), v1::JOB_STATE_RUNNING) << "taken back (and run) before b had renewed for a lease";
  b.drain(0ms);
}

// --queue-capacity bounds the database's queue: every replica's queued
// jobs count, for single jobs and for sweeps, and queued() says how many
// there are at every replica.
TEST(JobManagerReplicas, TheQueueBoundCountsEveryReplicasJobs) {
  TwoStores stores;
  ASSERT_TRUE(stores.open());
  JobManager a(*stores.a, options(1, 3)), b(*stores.b, options(1, 3));
  a.start();
  b.start();
  std::vector<std::string> ids;
  // Paced to real time (500 s), the first two hold the one worker of each
  // replica until they are cancelled, so that the others stay queued.
  v1::Scenario paced = long_proto();
  paced.mutable_stream()->set_realtime_factor(1);
  auto submit = [&](JobManager& at) {
    v1::Job job;
    const Status st = at.submit(ids.size() < 2 ? paced : long_proto(), "", job);
    if (st.ok()) ids.push_back(job.job_id());
    return st;
  };
  // One running at each replica, then three queued.
  ASSERT_TRUE(submit(a).ok());
  ASSERT_TRUE(submit(b).ok());
  for (const std::string& id : ids) wait_running(a, id);
  ASSERT_TRUE(submit(a).ok());
  ASSERT_TRUE(submit(b).ok());
  ASSERT_TRUE(submit(a).ok());
  EXPECT_EQ(a.queued(), 3u);
  EXPECT_EQ(b.queued(), 3u);
  const Status full = submit(b);
  EXPECT_EQ(full.code, Code::resource_exhausted);
  EXPECT_NE(full.message.find("the job queue is full (3 queued, --queue-capacity 3, counted over every replica)"),
            std::string::npos)
      << full.message;
  // A sweep is counted as a whole, against the same queue.
  v1::SubmitSweepRequest sweep_req;
  *sweep_req.mutable_scenario() = long_proto();
  v1::SweepAxis* dt = sweep_req.add_axes();
  dt->set_path("simulation.dt");
  dt->add_values("0.001");
  v1::Sweep sweep;
  EXPECT_EQ(b.submit_sweep(sweep_req, sweep).code, Code::resource_exhausted);
  // A cancelled queued job makes room, at whichever replica asks.
  v1::Job now;
  ASSERT_TRUE(b.cancel(ids[2], now).ok());
  EXPECT_EQ(a.queued(), 2u);
  const Status fits = b.submit_sweep(sweep_req, sweep);
  EXPECT_TRUE(fits.ok()) << fits.message;
  EXPECT_EQ(a.queued(), 3u);
  EXPECT_EQ(submit(a).code, Code::resource_exhausted);
  for (const auto& row : sweep.rows()) ids.push_back(row.job_id());
  // The queued ones first: a worker freed by a cancelled paced job would
  // claim one and might finish it before its cancel.
  for (auto id = ids.rbegin(); id != ids.rend(); ++id) b.cancel(*id, now);
  for (const std::string& id : ids) EXPECT_EQ(wait_terminal(a, id).state(), v1::JOB_STATE_CANCELLED) << id;
  EXPECT_EQ(b.queued(), 0u);
  a.drain(1000ms);
  b.drain(1000ms);
}

// Retention on a shared store: the database's finished jobs go by age, at
// every replica (enforce_retention() runs it; the janitor once a minute).
TEST(JobManagerReplicas, RetentionOnASharedStore) {
  TwoStores stores;
  ASSERT_TRUE(stores.open());
  JobManagerOptions o = options(2);
  o.retain_seconds = 0.5;
  o.retain_bytes = 0;
  JobManager a(*stores.a, o), b(*stores.b, o);
  a.start();
  b.start();
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    v1::Job job;
    ASSERT_TRUE(a.submit(paper_proto(core::Preset::baseline), "k" + std::to_string(i), job).ok());
    ids.push_back(job.job_id());
  }
  for (const std::string& id : ids) ASSERT_EQ(wait_terminal(b, id).state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(b.enforce_retention(), 0u) << "finished less than 0.5 s ago";
  std::this_thread::sleep_for(800ms);
  EXPECT_EQ(b.enforce_retention(), 3u);
  v1::Job gone;
  for (const std::string& id : ids) {
    EXPECT_EQ(a.get(id, gone).code, Code::not_found) << id;
    EXPECT_EQ(b.get(id, gone).code, Code::not_found) << id;
  }
  v1::Job again;
  ASSERT_TRUE(b.submit(paper_proto(core::Preset::min_norm), "k0", again).ok()) << "a freed key is a new job";
  EXPECT_NE(again.job_id(), ids[0]);
  a.drain(1000ms);
  b.drain(1000ms);
}

}  // namespace
}  // namespace impactsim::server
