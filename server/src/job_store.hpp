// The job store: jobs, their scenarios and results in SQLite (WAL mode), so
// that finished results survive a restart unchanged and interrupted jobs are
// found again. One connection, serialized by a mutex; the job manager does
// its writes from a single writer thread.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "impactsim/v1/service.pb.h"

struct sqlite3;

namespace impactsim::server {

struct StoredJob {
  std::int64_t seq = 0;
  v1::Job job;
  v1::Scenario scenario;
  // The row is there but does not parse: only `seq` and job.job_id() are
  // known. Its job answers DATA_LOSS; it is never skipped.
  bool damaged = false;
};

class JobStore {
 public:
  // `path` is a file (its directory is created) or ":memory:". Returns
  // nullptr and sets `error`, naming the file and the reason, if the store
  // cannot be opened, is held by another server (an exclusive lock on
  // PATH.lock, which names the holder's pid), fails PRAGMA quick_check, or
  // cannot be written (a write probe at open: a read-only file is refused,
  // not served until the first submit fails).
  static std::unique_ptr<JobStore> open(const std::string& path, std::string& error);
  ~JobStore();
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  // Stable per store: chosen at creation, part of every job id.
  const std::string& server_id() const { return server_id_; }
  std::int64_t max_seq() const { return max_seq_; }

  std::vector<StoredJob> load_jobs();
  std::vector<v1::Sweep> load_sweeps();
  // Bytes of each stored result, by job id (for the retention budget).
  std::map<std::string, std::size_t> load_result_sizes();

  // Several writes in one transaction (group commit). The callbacks run with
  // the store locked; each returns false on an SQLite error (see last_error()).
  class Transaction {
   public:
    explicit Transaction(JobStore& store);
    ~Transaction();  // rolls back unless committed
    bool put_job(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario);
    bool put_result(const std::string& job_id, const v1::Result& result);
    bool put_sweep(const v1::Sweep& sweep);
    // Retention: the job's row and its result's go.
    bool delete_job(const std::string& job_id);
    // False, rolling back, if any put failed: a transaction is all or nothing.
    bool commit();

   private:
    // After a failed statement: no further statement runs in this
    // transaction. SQLite rolls a transaction back by itself on some errors
    // (SQLITE_FULL, SQLITE_IOERR, ...); statements after that would run in
    // autocommit mode and persist on their own.
    bool fail();
    JobStore& store_;
    std::unique_lock<std::mutex> lock_;
    bool open_ = false;
    bool failed_ = false;
  };

  // nullopt if the job has no result; with `damaged`, also when its row
  // does not parse (then *damaged is true).
  std::optional<v1::Result> get_result(const std::string& job_id, bool* damaged = nullptr);
  // The scenario a job was submitted with (the job manager keeps only
  // unfinished jobs' scenarios in memory).
  std::optional<v1::Scenario> get_scenario(const std::string& job_id);
  // The last SQLite error; safe to call at any time, also inside a Transaction.
  std::string last_error() const;

 private:
  JobStore() = default;
  bool exec(const char* sql);
  std::string sqlite_error() const;
  void set_error(std::string e);

  sqlite3* db_ = nullptr;
  int lock_fd_ = -1;  // flock()ed PATH.lock; -1 for :memory:
  mutable std::mutex mutex_;
  std::string server_id_;
  std::int64_t max_seq_ = 0;
  mutable std::mutex error_mutex_;  // apart from mutex_: readable inside a Transaction
  std::string last_error_;
};

}  // namespace impactsim::server
