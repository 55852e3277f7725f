// The job queue in a database that several impactsim-server replicas share
// (JobStore::queue(): the PostgreSQL store has one, SQLite none).
//
// Every replica inserts the jobs it is given as QUEUED rows; any replica's
// idle worker claims the oldest one (FOR UPDATE SKIP LOCKED: two replicas
// never take the same row) and holds it with a lease that the replica
// renews while the job runs. A replica that dies stops renewing; once its
// lease expires any other replica puts the job back in the queue. Every
// claim has its own number (StoredJob::claim), and a job's updates are
// written only under the claim that holds it (JobStore::Guard), so a late
// writer whose claim was lost loses and is told so, even against a later
// claim of the same job by the same replica. Job and sweep numbers come
// from database sequences, so ids are unique across replicas. A job whose
// cancel was asked for never goes back to the queue: it ends CANCELLED.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "impactsim/v1/service.pb.h"
#include "job_store.hpp"

namespace impactsim::server {

class SharedQueue {
 public:
  virtual ~SharedQueue() = default;

  // This replica's name in the database (owner of what it claims); set
  // before anything is claimed.
  virtual void set_replica(const std::string& replica) = 0;
  virtual const std::string& replica() const = 0;
  // The next job (or sweep) number, from the database; 0 if it cannot be read.
  virtual std::int64_t next_job_seq() = 0;
  virtual std::int64_t next_sweep_seq() = 0;
  // Jobs queued now, at every replica; -1 if it cannot be read.
  virtual std::int64_t queued_count() = 0;

  // Claims the oldest queued job (not a paced one unless `paced_ok`, nor
  // one with lost runs unless `suspect_ok`): it is RUNNING, this replica's,
  // leased for `lease_seconds`, with a new claim number. nullopt if none.
  virtual std::optional<StoredJob> claim(bool paced_ok, double lease_seconds, bool suspect_ok = true) = 0;
  struct Held {
    std::string job_id;
    std::int64_t claim = 0;
    bool cancel_requested = false;
  };
  // Renews the leases of `claims` (the ones this replica runs); which of
  // them it still holds (one missing was lost: its lease expired), and
  // whether a cancel was asked for at another replica. Any other claim of
  // this replica's (a claim whose answer the connection lost, a job whose
  // end could not be written) is not renewed, so it expires and goes back
  // to the queue. nullopt if the store failed.
  virtual std::optional<std::vector<Held>> renew(double lease_seconds, const std::vector<std::int64_t>& claims) = 0;
  // Puts running jobs whose lease expired back in the queue, each such run
  // counted in the job's interrupted_runs; a job that reaches
  // `max_interrupted_runs` ends FAILED instead. How many went back or ended.
  virtual int requeue_expired(int max_interrupted_runs) = 0;
  // Gives one claim, or all of this replica's (shutdown), back to the queue.
  virtual int give_back(std::int64_t claim) = 0;
  virtual int release_mine() = 0;

  // The job as the database has it now (the state column wins over the
  // blob's). nullopt if there is no such job.
  virtual std::optional<StoredJob> get_job(const std::string& job_id) = 0;
  virtual std::optional<StoredJob> find_by_key(const std::string& idempotency_key) = 0;
  // Jobs after (oldest first) or before (newest first) sequence `from` (0:
  // the start), at most `limit`, of `state` (UNSPECIFIED: any). false on a
  // store error.
  virtual bool list(v1::JobState state, std::int64_t from, int limit, bool newest_first,
                    std::vector<StoredJob>& out) = 0;
  virtual std::optional<v1::Sweep> get_sweep(const std::string& sweep_id) = 0;
  // The jobs of a sweep; nullopt if the store failed.
  virtual std::optional<std::vector<v1::Job>> sweep_jobs(const std::string& sweep_id) = 0;

  // Retention: deletes finished jobs (and their results) that finished
  // longer ago than `retain_seconds` (0: no age limit) or, oldest first,
  // while all finished jobs' results take more than `retain_bytes` (0: no
  // limit) or beyond the newest `retain_jobs` finished ones (0: no limit);
  // a sweep's rows keep what their deleted jobs said, and a sweep
  // whose jobs are all gone is deleted `retain_seconds` after its last
  // row's end. One replica at a time (the others skip the round). At most `max_jobs`, the oldest,
  // in one transaction (so that a large backlog never holds the connection
  // for long: the caller renews its leases between batches). How many
  // went; -1 on a store error.
  virtual int evict(double retain_seconds, std::size_t retain_bytes, int max_jobs = kEvictBatch,
                    std::size_t retain_jobs = 0) = 0;
  static constexpr int kEvictBatch = 1000;

  enum class Cancel { not_found, cancelled, requested, finished, failed };
  // A queued job is cancelled at once (`job` is what it became); a running
  // one gets its cancel_requested flag, which its replica reads at its next
  // renewal; a finished one is left alone.
  virtual Cancel cancel(const std::string& job_id, v1::Job& job) = 0;
  // Frees the job's idempotency key (column and record): a refused sweep's
  // point, so that the sweep's retry makes its points anew. False on a
  // store error.
  virtual bool release_key(const std::string& job_id) = 0;

  // Called (from the store's listener thread) when any replica queued,
  // claimed, re-queued, changed or deleted jobs: which, and their states now
  // (UNSPECIFIED: deleted). An empty list: anything may have changed (the
  // listener was away). nullptr stops the calls, and returns once none is
  // running.
  struct Change {
    std::string job_id;
    v1::JobState state = v1::JOB_STATE_UNSPECIFIED;
  };
  virtual void on_change(std::function<void(const std::vector<Change>&)> wake) = 0;
};

}  // namespace impactsim::server
