// The job manager: the job state machine (QUEUED → RUNNING → SUCCEEDED |
// FAILED | CANCELLED) over a bounded FIFO queue and a pool of workers that
// run core::Simulator, with cancellation through the core's observer. Its
// parts are their own components: request checks (request_checks.hpp), the
// sweep planner (sweep_planner.hpp), the job observer (job_observer.hpp) and
// the store writer (store_writer.hpp); on a shared store (replicas),
// job_manager_shared.cpp. No gRPC here.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "impactsim/core/result.hpp"
#include "impactsim/core/scenario.hpp"
#include "impactsim/v1/service.pb.h"
#include "job_store.hpp"
#include "log.hpp"
#include "request_checks.hpp"
#include "shared_queue.hpp"
#include "status.hpp"
#include "store_writer.hpp"
#include "running_marks.hpp"
#include "sweep_planner.hpp"

namespace impactsim::server {

enum class OnRestart {
  requeue,  // jobs that were QUEUED or RUNNING when the server died run again
  fail,     // they end FAILED with error "interrupted"
};

struct JobManagerOptions {
  int workers = 0;  // 0: hardware threads
  std::size_t queue_capacity = 1000;
  Limits limits;
  OnRestart on_restart = OnRestart::requeue;
  // A job lost with its server this many times (v1::Job.interrupted_runs:
  // RUNNING when the server died, or its replica's lease expired) ends
  // FAILED instead of running again. At least 1.
  int max_interrupted_runs = 3;
  // CPU budget. A job that runs longer than this of wall time ends FAILED
  // ("time limit"), its partial result kept as for a cancellation; 0: none.
  double max_job_seconds = 0.0;
  // Paced jobs (stream.realtime_factor > 0) run on at most this many workers
  // at once, so that ordinary jobs always progress; 0: half the workers, at
  // least one.
  int max_paced_workers = 0;
  // Memory budget: finished results kept in memory after they are
  // persisted, at most this many bytes of them (serialized), newest first.
  std::size_t result_cache_bytes = std::size_t{256} << 20;
  // Retention: finished jobs (and their results) are evicted, oldest first,
  // once they finished longer ago than this (0: kept for ever) ...
  double retain_seconds = 30 * 86400.0;
  // ... or while their stored results take more than this many bytes in
  // all (0: no limit). Unfinished jobs are never evicted.
  std::size_t retain_bytes = std::size_t{4} << 30;
  // ... or while more than this many finished jobs are kept (0: no limit):
  // what bounds their records' memory, ~3-10 KB each (a summaries job's
  // 9.6 KB with its cached result), which the other two rules leave to
  // time and disk (4 GiB of 1.4 KB summaries is ~3 million jobs).
  std::size_t retain_jobs = 100000;
  // With a shared store (PostgreSQL, replicas): a claimed job's lease. Its
  // replica renews it every min(1 s, lease / 3); a replica that stops
  // renewing for this long has its running jobs re-queued by the others.
  double lease_seconds = 10.0;
  // With a shared store: a job whose end the database refused this many
  // times at this replica ends FAILED without its result (not run for ever).
  int max_refused_ends = 3;
  // GetSweep with include_jobs: about this many bytes of jobs per response,
  // well under gRPC's 4 MiB message limit beside the rows themselves.
  std::size_t sweep_page_bytes = std::size_t{1} << 20;
  // The longest a deferred store write (a RUNNING state, a sweep point's
  // end) waits for another write's commit; StoreWriter::kLazyDelay but in
  // tests.
  std::chrono::milliseconds deferred_write_delay = StoreWriter::kLazyDelay;
  // What the manager cannot return to a caller (a failed store write, jobs
  // the drain cancelled) and, at debug, each job's states. nullptr: stderr,
  // at info.
  const Logger* log = nullptr;
};

// Hooks for live state (the DDS publisher). Called on worker threads; must
// not block.
class JobListener {
 public:
  virtual ~JobListener() = default;
  virtual void on_job(const v1::Job& /*job*/) {}  // every state change and progress update
  virtual void on_sample(const std::string& /*job_id*/, const v1::Scenario& /*scenario*/,
                         std::int64_t /*sequence*/, const core::Sample& /*sample*/,
                         double /*progress*/) {}
  virtual void on_impact(const std::string& /*job_id*/, const core::ImpactEvent& /*event*/) {}
};

class JobManager {
 public:
  JobManager(JobStore& store, JobManagerOptions options, JobListener* listener = nullptr);
  ~JobManager();
  JobManager(const JobManager&) = delete;
  JobManager& operator=(const JobManager&) = delete;

  // Loads the store (re-queueing or failing interrupted jobs) and starts the
  // workers. Returns a message for the log.
  std::string start();

  // A sweep point's result is kept in the result cache only up to this size
  // (a summary and a few samples); larger ones are read from the store.
  static constexpr std::size_t kMaxCachedSweepResult = std::size_t{64} << 10;

  Status submit(const v1::Scenario& scenario, const std::string& idempotency_key, v1::Job& job);
  Status get(const std::string& job_id, v1::Job& job) const;
  Status cancel(const std::string& job_id, v1::Job& job);
  // A page of jobs (without summaries), oldest first or newest first, of at
  // most kMaxPageSize (a larger page_size is capped; out.page_size() says
  // what was used). The page token is the last listed job's sequence number.
  static constexpr int kMaxPageSize = 1000;
  // A whole sweep's read (get_sweep() without a page) copies this many
  // rows under the manager's lock at a time.
  static constexpr int kRowsPerLock = 256;
  Status list(v1::JobState state, int page_size, const std::string& page_token,
              v1::ListJobsResponse& out, bool newest_first = false) const;
  // The finished job's result, from memory or the store: summary, impacts
  // and the samples as `columns`.
  Status result(const std::string& job_id, std::shared_ptr<const v1::Result>& out) const;
  // The scenario the job was submitted with: from memory while the job is
  // unfinished, from the store once its end is persisted.
  Status scenario(const std::string& job_id, v1::Scenario& out) const;
  // Jobs whose scenario is held in memory (the unfinished ones, and finished
  // ones whose end is not persisted yet).
  std::size_t scenarios_in_memory() const;

  // Blocks until the job changes after `version` or `timeout` passes. Fills
  // `job`, the impacts after `impacts_seen` (at most `max_new_impacts` of
  // them, `impacts_seen` advanced past those) and the new version. Returns
  // false if the job is unknown.
  bool wait_for_change(const std::string& job_id, std::uint64_t& version,
                       std::size_t& impacts_seen, std::chrono::milliseconds timeout,
                       v1::Job& job, std::vector<v1::ImpactEvent>& new_impacts,
                       std::size_t max_new_impacts = SIZE_MAX) const;
  // For watchers that do not block in wait_for_change() (the streams'
  // pump): `hook` is called with the id of a job that changed here, or that
  // a replica says changed (an empty id: any job may have). It is called
  // under the manager's lock, so it must not block or call the manager;
  // once set_change_hook() returns, the previous hook is not called again.
  void set_change_hook(std::function<void(const std::string& job_id)> hook);

  Status submit_sweep(const v1::SubmitSweepRequest& request, v1::Sweep& sweep);
  // With `jobs_from`: rows from there on carry their finished job in full,
  // up to options().sweep_page_bytes of jobs; sweep.jobs_end says where they
  // stopped. With `progress_only`: finished and total only, no rows (on
  // SQLite without copying the sweep; a shared store reads every point as
  // for the rows). With `page_only` (and `jobs_from`): the page's rows
  // alone, sweep.rows_from the index of the first (on SQLite only those
  // rows are copied).
  Status get_sweep(const std::string& sweep_id, v1::Sweep& sweep, std::optional<int> jobs_from = std::nullopt,
                   bool progress_only = false, bool page_only = false) const;

  // Validation and the server limits, without submitting.
  Status check(const v1::Scenario& scenario, core::Scenario* converted = nullptr) const;
  // What submit() checks before it queues: the idempotency key, then check().
  Status check_submit(const v1::Scenario& scenario, const std::string& idempotency_key,
                      core::Scenario* converted = nullptr) const;
  // What submit_sweep() checks before it queues anything: the axes, the grid
  // size and every point (as check_submit() will see it).
  Status plan_sweep(const v1::SubmitSweepRequest& request, SweepPlan& plan) const;

  // Graceful shutdown: refuse new work, give running jobs `grace` to finish,
  // cancel the rest, persist everything, stop the threads.
  void drain(std::chrono::milliseconds grace);
  bool draining() const { return draining_.load(); }

  std::size_t queued() const;
  std::size_t running() const;
  // Finished jobs' stored result bytes, in all (what --retain-bytes bounds).
  std::size_t retained_bytes() const;
  // The result cache: the memory its results take (what --result-cache-bytes
  // bounds), and how many it holds.
  std::size_t cached_result_bytes() const;
  std::size_t cached_results() const;
  // Evicts what the retention rules say must go (also run after every store
  // commit that holds a job's end, and once a minute). Returns how many jobs went.
  std::size_t enforce_retention();

 private:
  struct Record;

  // submit() without waiting for the store when `wait` is false (sweeps
  // wait once for all their jobs). `checked`: the scenario passed check()
  // already (a sweep's point, in its plan), with this hash and name.
  // `reserved`: the caller's places in the queue (reserved_, a sweep's):
  // a new job takes one of them instead of checking the queue's room, and
  // counts it down.
  Status enqueue(v1::Scenario scenario, const std::string& key, bool wait,
                 const std::string& sweep_id, v1::Job& job, const CheckedPoint* checked = nullptr,
                 std::size_t* reserved = nullptr);
  Status enqueue_shared(v1::Scenario scenario, const std::string& name,
                        const std::string& hash, const std::string& key, bool wait,
                        const std::string& sweep_id, v1::Job& job);
  void worker_loop(int slot);
  // The first queued job a worker may take (mu_ held): the oldest, but for
  // paced jobs once max_paced_workers of them run. queue_.end() if none.
  std::deque<std::shared_ptr<Record>>::iterator next_job();
  void run(const std::shared_ptr<Record>& rec);
  // Queues a store write; with `wait`, blocks until it is committed.
  // `after_write` runs on the writer thread once it is done (committed or not).
  // `guard`: the claim a shared queue's job is written under. `timing`: see
  // StoreWrite::timing (lazy: a RUNNING state nobody waits for; deferred: a
  // sweep point's end). A write that is waited for, or inserts, is never
  // deferred.
  bool persist(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario,
               std::shared_ptr<const v1::Result> result, const v1::Sweep* sweep, bool wait,
               std::function<void(bool)> after_write = nullptr, JobStore::Guard guard = JobStore::Guard(),
               StoreWrite::Timing timing = StoreWrite::Timing::now);
  // A persisted result stays in memory among the most recent ones.
  void cache_result(const std::shared_ptr<Record>& rec);
  // A job whose end is persisted gives its scenario back (mu_ held).
  void release_scenario(Record& rec);
  void janitor_loop();
  // With a shared store: claims jobs from it instead of the memory queue.
  void shared_worker_loop();
  // With a shared store: one lease round (renew, cancels asked for at other
  // replicas, progress, expired leases of others re-queued).
  void shared_tick();
  // A job this replica does not hold, as the shared store has it.
  Status shared_get(const std::string& job_id, StoredJob& out) const;
  // wait_for_change() and result() for a job this replica does not run
  // (mu_ held by `lock` for the first).
  bool wait_for_shared_change(std::unique_lock<std::mutex>& lock, const std::string& job_id, std::uint64_t& version,
                              std::chrono::milliseconds timeout, v1::Job& job) const;
  Status shared_result(const std::string& job_id, std::shared_ptr<const v1::Result>& out) const;
  void bump(Record& rec);  // mu_ held: new version, wake that job's watchers
  Status queue_full(std::size_t queued) const;  // RESOURCE_EXHAUSTED, naming --queue-capacity
  std::shared_ptr<Record> find(const std::string& job_id) const;  // mu_ held
  const Logger& log() const;

  JobStore& store_;
  SharedQueue* const shared_;  // the store's queue (PostgreSQL), or nullptr
  JobManagerOptions options_;
  JobListener* listener_;

  mutable std::mutex mu_;
  // running_ went down (drain waits on it); each job has its own wait
  // list for its watchers (Record::changed, Watched::changed).
  mutable std::condition_variable changed_;
  std::condition_variable work_;
  std::unordered_map<std::string, std::shared_ptr<Record>> by_id_;
  std::map<std::int64_t, std::shared_ptr<Record>> by_seq_;
  // One server's store: its finished jobs whose end is durable (a damaged
  // row's never), in the order their ends were stored, oldest first:
  // retention deletes from its front, by age, bytes and count (by
  // submission order, a job that ran long was deleted as soon as it ended,
  // once as many later jobs had). Record::end_order is the key.
  std::map<std::int64_t, std::shared_ptr<Record>> by_end_;
  std::int64_t next_end_ = 1;
  // Puts `rec` at by_end_'s back, once (mu_ held).
  void note_ended(const std::shared_ptr<Record>& rec);
  std::unordered_map<std::string, std::shared_ptr<Record>> by_key_;
  std::deque<std::shared_ptr<Record>> queue_;
  // Places in the queue that sweeps being submitted have reserved for their
  // points (one server's queue): a sweep is queued whole or not at all.
  std::size_t reserved_ = 0;
  // Jobs admitted to the queue whose insert is being written (they join
  // queue_ after it): counted against its capacity like the queued ones.
  std::size_t entering_ = 0;
  std::map<std::string, v1::Sweep> sweeps_;
  // Each recorded sweep's rows (one server's store): how many are finished
  // and how many have their job in memory, counted once when it is recorded
  // (or loaded), then as its rows' jobs end (bump()) and are evicted
  // (enforce_retention()). A poll's count is not a look-up of every row
  // under mu_ (a 10,000-point sweep polled by 8 clients ran 4x slower that
  // way), nor is retention's test for a sweep whose jobs are all gone.
  struct SweepTally {
    int rows = 0;
    int finished = 0;
    int in_memory = 0;
  };
  std::unordered_map<std::string, SweepTally> sweep_tally_;
  // Sweeps the next retention pass stores, each row whose job's end is
  // durable filled from it: a sweep whose last row has finished (so that
  // evicting its jobs later writes no sweep: it rewrote the whole sweep, 70
  // bytes a row, at every evicted job), one found so at a start, and one
  // whose write failed (tried again).
  std::vector<std::string> sweeps_to_store_;
  // Retention waits for start() to have loaded and counted the sweeps: the
  // settled jobs' writes at a start run it on the writer's thread (review).
  bool retention_ready_ = false;
  // A job's end committed since the writer's last batch: retention runs
  // once that batch is done (the writer's thread alone reads and sets it).
  bool retention_due_ = false;
  // Counts `sweep`'s rows into sweep_tally_ and ties its rows' jobs to it
  // (mu_ held).
  void count_sweep(const v1::Sweep& sweep);
  // Sweeps whose every job is evicted, by when their last row ended (ns
  // since the epoch), oldest first, and their rows in all: they go
  // --retain-seconds after that end, or while their rows are more than
  // --retain-jobs (rows in memory, as the jobs they keep were)
  // (enforce_retention). jobless_sweeps_ says which sweeps are there.
  std::multimap<std::int64_t, std::string> jobless_by_end_;
  std::set<std::string> jobless_sweeps_;
  std::size_t jobless_rows_ = 0;
  // The after-batch hook of writer_: one retention pass if a job's end was
  // committed in the batch (the writer's thread).
  void retention_after_batch();
  // At a start (mu_ held): the finished jobs found, into by_end_ by their
  // end, then their submission.
  void note_found_ends();
  // mu_ held; true if it dated rows of the sweep (to be written).
  bool note_if_jobless(const std::string& sweep_id);
  // The lease round's give-back of claims in give_back_ that `held` says
  // this replica still holds.
  void give_back_unwritten(const std::vector<SharedQueue::Held>& held);
  // Frees a job's idempotency key (a refused sweep's point; best effort).
  void release_key(const std::string& job_id);
  std::set<std::string> pending_sweeps_;  // being submitted: not recorded in sweeps_ yet
  std::deque<std::shared_ptr<Record>> cached_;  // persisted results kept in memory, oldest first
  std::size_t cached_bytes_ = 0;
  std::size_t scenarios_in_memory_ = 0;
  std::size_t retained_bytes_ = 0;
  std::thread janitor_;
  std::condition_variable janitor_wake_;
  // The shared store's listener (mu_): a job queued anywhere (workers
  // claim), anything may have changed, and the changes of the jobs that
  // watchers here follow at other replicas (per job, so that a change wakes
  // that job's watchers to read it, not every watcher).
  std::uint64_t work_gen_ = 0, all_gen_ = 0;
  struct Watched {
    int watchers = 0;
    std::uint64_t gen = 0;  // its notifications
    // The last copy read, and the generations it was read at.
    std::shared_ptr<const v1::Job> copy;
    std::uint64_t copy_gen = 0, copy_all = 0, copy_version = 0;
    std::uint64_t read_ticket = 0, copy_ticket = 0;  // reads in order of their start
    std::chrono::steady_clock::time_point copy_read_at;
    std::chrono::steady_clock::time_point idle_since;  // since its last watcher left
    std::condition_variable changed;  // this job's watchers here
  };
  mutable std::unordered_map<std::string, Watched> watched_;
  // Results of jobs read from a shared store, while some reader holds them.
  mutable std::unordered_map<std::string, std::weak_ptr<const v1::Result>> shared_results_;
  // The janitor's (its thread only): since when this replica's lease rounds
  // have reached the database without a failure. Other replicas' expired
  // leases are taken back only after a whole lease of that: after an outage
  // of the database every replica first renews its own.
  std::chrono::steady_clock::time_point renewing_since_ = std::chrono::steady_clock::now();
  // Claims of jobs whose end could not be written: renewed, and given back
  // to the queue at the next lease round that reaches the database (not
  // left to expire, which would count them as lost runs). Under mu_.
  std::vector<std::int64_t> give_back_;
  // Refused ends of jobs here, by job id (options_.max_refused_ends). Under mu_.
  std::map<std::string, int> refused_ends_;
  void fail_unstorable(std::int64_t seq, std::int64_t claim, const v1::Job& ended);
  void on_shared_change(const std::vector<SharedQueue::Change>& changes);
  std::function<void(const std::string&)> change_hook_;  // mu_
  std::int64_t next_seq_ = 1;
  std::int64_t next_sweep_ = 1;
  std::size_t running_ = 0;
  std::size_t running_paced_ = 0;
  // Jobs with lost runs (interrupted_runs > 0) running here: at most one at
  // a time, so that a job that takes its server down does not count its
  // lost runs against the jobs that happen to run beside it (review).
  std::size_t running_suspects_ = 0;
  bool stopping_ = false;
  std::atomic<bool> draining_{false};
  std::vector<std::thread> workers_;

  StoreWriter writer_;
  RunningMarks marks_;  // the local workers' jobs, for a crash's count (running_marks.hpp)
};

}  // namespace impactsim::server
