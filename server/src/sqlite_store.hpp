// The SQLite job store (WAL mode): the embedded default for one server. One
// connection, serialized by a mutex. A file serves one server only: an
// exclusive lock on PATH.lock, which names the holder's pid.
#pragma once

#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

#include "job_store.hpp"

struct sqlite3;
struct sqlite3_stmt;

namespace impactsim::server {

class SqliteStore final : public JobStore {
 public:
  // `path` is a file (its directory is created) or ":memory:". Returns
  // nullptr and sets `error`, naming the file and the reason, if the store
  // cannot be opened, is held by another server, fails PRAGMA quick_check,
  // or cannot be written (a write probe at open: a read-only file is
  // refused, not served until the first submit fails).
  static std::unique_ptr<SqliteStore> open(const std::string& path, std::string& error);
  ~SqliteStore() override;

  std::string describe() const override { return "SQLite " + path_; }
  std::vector<StoredJob> load_jobs() override;
  std::vector<v1::Sweep> load_sweeps() override;
  std::map<std::string, std::size_t> load_result_sizes() override;
  std::optional<v1::Result> get_result(const std::string& job_id, bool* damaged = nullptr) override;
  std::optional<v1::Scenario> get_scenario(const std::string& job_id) override;

 protected:
  std::unique_ptr<Batch> begin() override;

 private:
  class SqliteBatch;
  SqliteStore() = default;
  bool exec(const char* sql);
  // `sql` (a string literal) prepared once for this connection and kept
  // until the store closes; nullptr if it cannot be prepared. mutex_ held.
  sqlite3_stmt* prepared(const char* sql);
  std::string sqlite_error() const;

  std::string path_;
  sqlite3* db_ = nullptr;
  int lock_fd_ = -1;  // flock()ed PATH.lock; -1 for :memory:
  std::mutex mutex_;
  std::unordered_map<const char*, sqlite3_stmt*> prepared_;
};

}  // namespace impactsim::server
