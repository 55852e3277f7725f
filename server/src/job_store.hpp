// The job store: jobs, their scenarios and results, so that finished results
// survive a restart unchanged and interrupted jobs are found again. An
// interface with two backends:
//   - SQLite (sqlite_store.hpp), the embedded default: one file, one server;
//   - PostgreSQL (pg_store.hpp), `--store postgresql://...`: one database
//     that any number of replicas share, with the job queue in it
//     (queue(), shared_queue.hpp).
// The job manager writes from a single writer thread (store_writer.hpp), in
// transactions that are all or nothing on both backends.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "impactsim/v1/service.pb.h"

namespace impactsim::server {

struct StoredJob {
  std::int64_t seq = 0;
  std::int64_t claim = 0;  // a shared queue's claim of it (shared_queue.hpp); 0: none
  v1::Job job;
  v1::Scenario scenario;
  // The row is there but does not parse: only `seq` and job.job_id() are
  // known. Its job answers DATA_LOSS; it is never skipped.
  bool damaged = false;
};

class JobStore {
 public:
  // `spec` is a PostgreSQL connection URI (postgresql://... or
  // postgres://...) or a SQLite file (its directory is created) or
  // ":memory:". Returns nullptr and sets `error`, naming the store and the
  // reason, if it cannot be opened; see each backend for its checks.
  // `statement_timeout_seconds` (PostgreSQL only; 0: none) bounds every
  // statement the store runs: one held up longer (a lock another session
  // holds, an overloaded database) fails, and its caller says UNAVAILABLE.
  static std::unique_ptr<JobStore> open(const std::string& spec, std::string& error,
                                        double statement_timeout_seconds = kStatementTimeoutSeconds);
  // Under impactctl's 30 s call timeout with room for a queued write ahead,
  // so that a client sees UNAVAILABLE, not its own deadline (review: at 30 s
  // the client's deadline came first).
  static constexpr double kStatementTimeoutSeconds = 5.0;
  static bool is_postgresql(const std::string& spec);
  virtual ~JobStore() = default;
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  // Stable per store: chosen at creation, part of every job id.
  const std::string& server_id() const { return server_id_; }
  std::int64_t max_seq() const { return max_seq_.load(); }
  // What the store is, for the log: "SQLite /var/lib/x.db", "PostgreSQL db@host:port".
  virtual std::string describe() const = 0;

  virtual std::vector<StoredJob> load_jobs() = 0;
  virtual std::vector<v1::Sweep> load_sweeps() = 0;
  // Bytes of each stored result, by job id (for the retention budget).
  virtual std::map<std::string, std::size_t> load_result_sizes() = 0;

  // nullopt if the job has no result, and also when the stored result is
  // damaged: its row does not parse, or (SQLite) its file is missing, cut
  // short or altered. Then `damage`, if given, says what is wrong ("its row
  // does not parse", "its file F is missing"); it is empty otherwise.
  virtual std::optional<v1::Result> get_result(const std::string& job_id, std::string* damage = nullptr) = 0;
  // The scenario a job was submitted with (the job manager keeps only
  // unfinished jobs' scenarios in memory).
  virtual std::optional<v1::Scenario> get_scenario(const std::string& job_id) = 0;
  // The last error; safe to call at any time, also inside a Transaction.
  std::string last_error() const;
  // The job queue shared with other replicas, if this store has one
  // (PostgreSQL); nullptr: the job manager queues in memory (SQLite).
  virtual class SharedQueue* queue() { return nullptr; }
  // True while the store cannot be reached (a database server restarting):
  // a write that failed for that reason is worth retrying. Never for SQLite.
  virtual bool unreachable() { return false; }
  // True if the last transaction that failed failed because a statement of
  // it was held up (a statement timeout, a lock not had in time): its other
  // writes would wait as long (StoreWriter).
  virtual bool held_up() const { return false; }
  // The file beside the store in which its server marks the jobs it runs
  // (running_marks.hpp); empty: none (a memory store, a shared one).
  virtual std::string running_marks_path() const { return ""; }

  // An update of a job that a replica claimed from a shared queue: written
  // only while that claim still holds the job (else the write is refused,
  // "late"); with `may_miss`, a refused write is no error (a running job's
  // progress, which the job's end may overtake). claim 0: unconditional.
  struct Guard {
    std::int64_t claim = 0;
    bool may_miss = false;
  };

  // What a backend does inside one transaction; see Transaction.
  class Batch {
   public:
    virtual ~Batch() = default;
    virtual bool put_job(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario,
                         const Guard& guard) = 0;
    // `result`: a v1::Result, serialized.
    virtual bool put_result(const std::string& job_id, const std::string& result) = 0;
    virtual bool put_sweep(const v1::Sweep& sweep) = 0;
    virtual bool delete_job(const std::string& job_id) = 0;
    virtual bool delete_sweep(const std::string& sweep_id) = 0;
    virtual bool commit() = 0;
  };

  // Several writes in one transaction (group commit). Each call returns
  // false on a store error (see last_error()); after the first failure no
  // further statement runs in this transaction.
  class Transaction {
   public:
    explicit Transaction(JobStore& store) : batch_(store.begin()) {}
    // Inserts the job (with its scenario) or, with scenario == nullptr,
    // replaces the job of that sequence number.
    bool put_job(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario, const Guard& guard) {
      return batch_->put_job(seq, job, scenario, guard);
    }
    bool put_job(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario) {
      return batch_->put_job(seq, job, scenario, Guard());
    }
    // Inserts or replaces the job's result (or its serialized bytes, made
    // where the caller's thread is not the store's).
    bool put_result(const std::string& job_id, const v1::Result& result) {
      return batch_->put_result(job_id, result.SerializeAsString());
    }
    bool put_result(const std::string& job_id, const std::string& serialized) {
      return batch_->put_result(job_id, serialized);
    }
    bool put_sweep(const v1::Sweep& sweep) { return batch_->put_sweep(sweep); }
    // Retention: the job's row and its result's go.
    bool delete_job(const std::string& job_id) { return batch_->delete_job(job_id); }
    // Retention: a sweep whose every job is gone goes too.
    bool delete_sweep(const std::string& sweep_id) { return batch_->delete_sweep(sweep_id); }
    // False, rolling back, if any put failed: a transaction is all or
    // nothing. Destroyed without commit(), it rolls back.
    bool commit() { return batch_->commit(); }

   private:
    std::unique_ptr<Batch> batch_;
  };

 protected:
  JobStore() = default;
  // Starts a transaction; the batch holds the store's connection until it
  // is destroyed.
  virtual std::unique_ptr<Batch> begin() = 0;
  void set_error(std::string e);
  void note_seq(std::int64_t seq);  // a job with this seq was inserted

  std::string server_id_;

 private:
  mutable std::mutex error_mutex_;  // apart from any connection lock: readable inside a Transaction
  std::string last_error_;
  std::atomic<std::int64_t> max_seq_{0};
};

// Six random hex digits: a new store's id.
std::string new_store_id();

// A run of `job` (RUNNING) was lost with its server: counts it in
// interrupted_runs and, at `max_interrupted_runs`, ends the job FAILED
// (true) instead of letting it run again (false: the caller re-queues it).
bool count_interrupted_run(v1::Job& job, int max_interrupted_runs);
// Ends `job` FAILED as interrupted (its summary says so too: kind
// INTERRUPTED, `error` as its message).
void end_interrupted(v1::Job& job, const std::string& error);
// Puts `job` back to QUEUED as it was before its run began (no progress,
// no simulated time, no start).
void requeue(v1::Job& job);

}  // namespace impactsim::server
