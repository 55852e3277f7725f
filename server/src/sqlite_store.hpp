// The SQLite job store (WAL mode): the embedded default for one server. One
// connection, serialized by a mutex, reads and writes; a file store's WAL is
// checkpointed into the file by a thread of its own, on a second connection,
// so that no commit waits for a checkpoint's copy and fsyncs. A file store's
// big results (a run with every sample) are files of their own in the
// folder PATH.results/ (result_files.hpp), each written once instead of
// twice through the WAL; the database names each file, with its size and
// checksum, in the same transaction as the job. A file serves one server
// only: an exclusive lock on PATH.lock, which names the holder's pid.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "job_store.hpp"
#include "result_files.hpp"

struct sqlite3;
struct sqlite3_stmt;

namespace impactsim::server {

class SqliteStore final : public JobStore {
 public:
  // Where a file store's results go, and how its write-ahead log is moved
  // into the file.
  struct Options {
    // A result of at least this many bytes, serialized, is a file in
    // PATH.results/; a smaller one a row of the database (a summary: a file
    // each would cost a create and a removal per job). SIZE_MAX: every
    // result in the database (tests of the WAL). A memory store keeps all
    // its results in the database.
    std::size_t result_file_bytes = std::size_t{64} << 10;
    // The background checkpointer starts once the WAL holds this much
    // (SQLite's own default, 1000 pages of 4 KiB, whatever the page size).
    std::int64_t checkpoint_bytes = std::int64_t{4} << 20;
    // The bound: a commit that finds the WAL this big checkpoints it first
    // itself, waiting for the checkpointer if it is at work, and the WAL
    // starts again from its beginning (under a steady stream of commits
    // the background checkpoints, each of what was committed when it
    // began, never catch up with the last commit, which a restart needs).
    std::int64_t wal_limit_bytes = std::int64_t{16} << 20;
    bool background = true;  // false: only the bound's checkpoints (tests)
    // The connection's page cache, at most (PRAGMA cache_size, set after
    // the page size). SQLite's own default, 2000 KiB, it counts in pages of
    // the size it knows at the first read: a new file's quick_check read
    // 4 KiB ones, and the 64 KiB pages of the stores made from 2026-12-22
    // to 12-25 then filled ~30 MB of cache (a whole store, 3.4 MB of new
    // memory every 1000 jobs).
    std::int64_t page_cache_bytes = std::int64_t{8} << 20;
  };

  // `path` is a file (its directory is created) or ":memory:". Returns
  // nullptr and sets `error`, naming the file and the reason, if the store
  // cannot be opened, is held by another server, fails PRAGMA quick_check,
  // or cannot be written (a write probe at open: a read-only file or result
  // folder is refused, not served until the first submit fails). At open,
  // result files that no row names are removed (left by a crash).
  static std::unique_ptr<SqliteStore> open(const std::string& path, std::string& error) {
    return open(path, error, Options());
  }
  static std::unique_ptr<SqliteStore> open(const std::string& path, std::string& error, const Options& options);
  ~SqliteStore() override;

  // Checkpoints so far: the background thread's that copied something
  // (each a pass over what the WAL held when it began), the commits' at the
  // bound, and those that could not finish (the bound's: another process
  // reading the file, a full disk; a background pass's: a full disk).
  std::uint64_t background_checkpoints() const { return background_checkpoints_.load(); }
  std::uint64_t bound_checkpoints() const { return bound_checkpoints_.load(); }
  std::uint64_t failed_checkpoints() const { return failed_checkpoints_.load(); }

  // Result files whose rows a committed transaction replaced or deleted are
  // removed only after a checkpoint that copied the whole WAL (so synced
  // it): at synchronous=NORMAL a commit reaches the disk with the next
  // checkpoint, and a power cut before it would bring back rows naming
  // them. From kRemovalsPerCheckpoint waiting on, a commit asks the
  // checkpointer for a pass (retention's deletions would otherwise wait
  // for 4 MiB of WAL, holding their disk space). What is still waiting at
  // close is removed by the next open's sweep.
  static constexpr std::size_t kRemovalsPerCheckpoint = 32;
  std::size_t pending_removals();
  // A PASSIVE checkpoint now, on the store's connection, with the removals
  // it makes safe; true if it copied the whole WAL (tests, tools).
  bool checkpoint();
  // Files the open removed because no row named them.
  std::size_t swept_files() const { return swept_files_; }
  // The heap the connection's page cache holds now (SQLITE_DBSTATUS_CACHE_USED).
  std::int64_t page_cache_used() const;

  // "SQLite PATH", and for a file store where its big results are and how
  // many files no row named its open removed (if any).
  std::string describe() const override;
  std::string running_marks_path() const override { return marks_path_; }
  std::vector<StoredJob> load_jobs() override;
  std::vector<v1::Sweep> load_sweeps() override;
  std::map<std::string, std::size_t> load_result_sizes() override;
  std::optional<v1::Result> get_result(const std::string& job_id, std::string* damage = nullptr) override;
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
  std::string full_disk_reason() const;
  // The WAL's checkpoints: starts the thread, on a connection of its own.
  bool start_checkpointer(std::string& error);
  void checkpoint_loop();
  // After every commit (sqlite3_wal_hook, mutex_ held): `frames` in the WAL.
  static int on_commit(void* self, sqlite3* db, const char* name, int frames);
  // Before a transaction (mutex_ held): the bound's checkpoint, if due.
  void bound_wal();
  // The result files of the open: see swept_files().
  void sweep_result_files();
  // The deferred removals (see kRemovalsPerCheckpoint): queued by a commit,
  // taken by a checkpoint before it starts, done or put back after it.
  void defer_removals(std::vector<std::string>& names);
  std::vector<std::string> take_removals();
  void finish_removals(std::vector<std::string>& taken, bool durable);

  // How long a statement waits for another connection's lock, ms.
  static constexpr int kBusyTimeoutMs = 5000;

  std::string path_;
  std::string marks_path_;  // PATH.running beside the lock; empty for :memory:
  sqlite3* db_ = nullptr;
  int lock_fd_ = -1;       // flock()ed PATH.lock; -1 for :memory:
  int file_lock_fd_ = -1;  // the database file itself, flock()ed; -1 for :memory:
  std::mutex mutex_;
  std::unordered_map<const char*, sqlite3_stmt*> prepared_;

  Options options_;
  std::unique_ptr<ResultFiles> files_;  // nullptr for :memory:
  bool opened_durable_ = false;         // the open's checkpoint copied the whole WAL
  std::size_t swept_files_ = 0;
  std::mutex removals_mu_;               // after mutex_ and checkpointing_, never before
  std::vector<std::string> removals_;   // removals_mu_
  std::int64_t checkpoint_pages_ = 0, wal_limit_pages_ = 0;  // 0: no checkpointer (:memory:)
  std::int64_t wal_frames_ = 0;  // in the WAL after the last commit (mutex_)
  std::int64_t bound_at_ = 0;    // the bound's next checkpoint at this many (mutex_)
  // A background pass is asked for from this many frames on (raised after
  // a failed pass; set from the checkpointer's thread, read in on_commit).
  std::atomic<std::int64_t> background_at_{0};
  std::atomic<std::int64_t> frames_seen_{0};  // wal_frames_, for the checkpointer's thread
  int last_log_ = 0, last_done_ = 0;  // the checkpointer's last pass (its thread)
  sqlite3* checkpoint_db_ = nullptr;
  std::thread checkpointer_;
  std::mutex checkpoint_mu_;
  std::condition_variable checkpoint_cv_;
  // Held by whoever checkpoints (SQLite refuses a second at once, SQLITE_BUSY,
  // without a wait): the bound's waits for the background pass here.
  std::mutex checkpointing_;
  bool checkpoint_due_ = false, stopping_ = false;  // checkpoint_mu_
  std::atomic<std::uint64_t> background_checkpoints_{0}, bound_checkpoints_{0}, failed_checkpoints_{0};
};

}  // namespace impactsim::server
