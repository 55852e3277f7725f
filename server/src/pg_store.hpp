// The PostgreSQL job store (libpq): `--store postgresql://user@host:port/db`,
// one database that any number of impactsim-server replicas share, with the
// job queue in it (shared_queue.hpp).
// the password never on the command line: libpq takes it from PGPASSWORD or
// a password file (PGPASSFILE, ~/.pgpass, or passfile=... in the URI).
//
// The server creates and migrates the schema itself (the schema_version
// table says which version a database has; a database newer than this
// server is refused). Three connections: one for writes (batches, claims,
// lease rounds), serialized by a mutex; one for reads, serialized by its
// own; and one that LISTENs for the other replicas' changes. A broken
// connection (a PostgreSQL restart) is re-established at its next use, and
// a read that failed on it is tried once more.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "job_store.hpp"
#include "shared_queue.hpp"

struct pg_conn;

namespace impactsim::server {

namespace pg {
struct Param;
class Query;
}  // namespace pg

class PgStore final : public JobStore, public SharedQueue {
 public:
  // The schema version this server writes.
  static constexpr int kSchemaVersion = 2;

  // Returns nullptr and sets `error`, naming the database and the reason,
  // if the URI carries a password, the server cannot be reached or refuses
  // the login, the schema is newer than this server's, or the database
  // cannot be written. Every connection has TCP keepalives (a peer gone
  // without a word is noticed within ~11 s), and the main and read ones
  // PostgreSQL's statement_timeout at `statement_timeout_seconds` (SET in
  // the session; 0: the database's own setting is left).
  static std::unique_ptr<PgStore> open(const std::string& uri, std::string& error,
                                       double statement_timeout_seconds = kStatementTimeoutSeconds);
  ~PgStore() override;

  std::string describe() const override { return "PostgreSQL " + where_; }
  bool unreachable() override;
  bool held_up() const override { return held_up_; }
  std::vector<StoredJob> load_jobs() override;
  std::vector<v1::Sweep> load_sweeps() override;
  std::map<std::string, std::size_t> load_result_sizes() override;
  std::optional<v1::Result> get_result(const std::string& job_id, std::string* damage = nullptr) override;
  std::optional<v1::Scenario> get_scenario(const std::string& job_id) override;
  SharedQueue* queue() override { return this; }

  // SharedQueue
  void set_replica(const std::string& replica) override;
  const std::string& replica() const override { return replica_; }
  std::int64_t next_job_seq() override;
  std::int64_t queued_count() override;
  std::int64_t next_sweep_seq() override;
  std::optional<StoredJob> claim(bool paced_ok, double lease_seconds, bool suspect_ok = true) override;
  std::optional<std::vector<Held>> renew(double lease_seconds, const std::vector<std::int64_t>& claims) override;
  int requeue_expired(int max_interrupted_runs) override;
  int give_back(std::int64_t claim) override;
  int release_mine() override;
  std::optional<StoredJob> get_job(const std::string& job_id) override;
  std::optional<StoredJob> find_by_key(const std::string& idempotency_key) override;
  bool list(v1::JobState state, std::int64_t from, int limit, bool newest_first,
            std::vector<StoredJob>& out) override;
  std::optional<v1::Sweep> get_sweep(const std::string& sweep_id) override;
  std::optional<std::vector<v1::Job>> sweep_jobs(const std::string& sweep_id) override;
  Cancel cancel(const std::string& job_id, v1::Job& job) override;
  bool release_key(const std::string& job_id) override;
  int evict(double retain_seconds, std::size_t retain_bytes, int max_jobs = kEvictBatch,
            std::size_t retain_jobs = 0) override;
  void on_change(std::function<void(const std::vector<Change>&)> wake) override;

 protected:
  std::unique_ptr<Batch> begin() override;

 private:
  class PgBatch;
  PgStore() = default;
  // mutex_ held. Re-establishes a broken connection; false (error set) if
  // it cannot.
  bool connected();
  // Either connection (`main`: conn_, mutex_ held; else read_conn_,
  // read_mutex_ held).
  bool connect(pg_conn*& conn, bool main);
  bool migrate(std::string& error);
  // A read: the statement, tried once more on a new connection if the old
  // one broke; `use` gets its result. False (the error set) if it failed.
  bool read(const char* sql, const std::vector<pg::Param>& params, const std::function<void(const pg::Query&)>& use);
  std::int64_t next_value(const char* sequence);
  // One job row (seq, job, job_id, state) as readers see it.
  std::optional<StoredJob> job_where(const char* sql, const std::string& arg);
  void listen_loop();
  // mutex_ held, inside a transaction. Puts the running jobs that `where`
  // selects back in the queue, or ends them CANCELLED if a cancel was asked
  // for; how many (-1 on a store error).
  // Running jobs matching `where` back to the queue (CANCELLED where a
  // cancel was asked for). `lost_runs_up_to` > 0: their runs were lost (an
  // expired lease), counted in interrupted_runs, and a job at that count
  // ends FAILED instead (count_interrupted_run).
  int requeue_where(const std::string& where, const std::vector<std::string>& params, int lost_runs_up_to = 0);

  std::string uri_;
  std::atomic<bool> held_up_{false};  // see held_up(); set by a batch
  long statement_timeout_ms_ = 0;  // SET in every session of the main and read connections; 0: not set
  std::string where_;  // db@host:port, no credentials
  std::string replica_;  // set: this store is a replica's, and writes only the jobs it claimed
  pg_conn* conn_ = nullptr;  // writes, claims, lease rounds
  std::mutex mutex_;
  pg_conn* read_conn_ = nullptr;  // read(): reads, on their own connection
  std::mutex read_mutex_;
  // The listener: its own connection, its own thread.
  std::function<void(const std::vector<Change>&)> wake_;
  std::atomic<bool> stop_listening_{false};
  std::thread listener_;
};

}  // namespace impactsim::server
