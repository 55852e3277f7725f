// The PostgreSQL job store (libpq): `--store postgresql://user@host:port/db`.
// One server per database for now, held by a session advisory lock that
// goes with the holder's connection (a second server is refused, naming the
// holder); the job queue in the database, for replicas that share one, is
// not built yet (docs/roadmap.md).
// the password never on the command line: libpq takes it from PGPASSWORD or
// a password file (PGPASSFILE, ~/.pgpass, or passfile=... in the URI).
//
// The server creates and migrates the schema itself (the schema_version
// table says which version a database has; a database newer than this
// server is refused). One connection, serialized by a mutex; a broken
// connection (a PostgreSQL restart) is re-established at the next use, and
// a read that failed on it is tried once more.
#pragma once

#include <memory>
#include <mutex>
#include <string>

#include "job_store.hpp"

struct pg_conn;

namespace impactsim::server {

class PgStore final : public JobStore {
 public:
  // The schema version this server writes.
  static constexpr int kSchemaVersion = 1;

  // Returns nullptr and sets `error`, naming the database and the reason,
  // if the URI carries a password, the server cannot be reached or refuses
  // the login, another server holds the database, the schema is newer than
  // this server's, or the database cannot be written.
  static std::unique_ptr<PgStore> open(const std::string& uri, std::string& error);
  ~PgStore() override;

  std::string describe() const override { return "PostgreSQL " + where_; }
  bool unreachable() override;
  std::vector<StoredJob> load_jobs() override;
  std::vector<v1::Sweep> load_sweeps() override;
  std::map<std::string, std::size_t> load_result_sizes() override;
  std::optional<v1::Result> get_result(const std::string& job_id, bool* damaged = nullptr) override;
  std::optional<v1::Scenario> get_scenario(const std::string& job_id) override;

 protected:
  std::unique_ptr<Batch> begin() override;

 private:
  class PgBatch;
  class Query;
  PgStore() = default;
  // mutex_ held. Re-establishes a broken connection; false (error set) if
  // it cannot.
  bool connected();
  // mutex_ held. Takes the server lock; else `error` says who holds it.
  bool lock(std::string& error);
  bool migrate(std::string& error);

  std::string uri_;
  std::string where_;  // db@host:port, no credentials
  pg_conn* conn_ = nullptr;
  std::mutex mutex_;
};

}  // namespace impactsim::server
