// The SQLite store's checkpoints (sqlite_store.hpp): the thread that moves
// the WAL into the file on a connection of its own, the bound a commit
// enforces itself, and the removals of result files that wait for a
// checkpoint to put their commits on disk.
#include <sqlite3.h>

#include <algorithm>
#include <string>
#include <system_error>
#include <vector>

#include "sqlite_store.hpp"

namespace impactsim::server {

void SqliteStore::defer_removals(std::vector<std::string>& names) {
  if (names.empty()) return;
  bool ask = false;
  {
    std::lock_guard<std::mutex> lock(removals_mu_);
    for (std::string& name : names) removals_.push_back(std::move(name));
    ask = removals_.size() >= kRemovalsPerCheckpoint;
  }
  names.clear();
  if (ask && checkpoint_db_ != nullptr) {
    {
      std::lock_guard<std::mutex> lock(checkpoint_mu_);
      checkpoint_due_ = true;
    }
    checkpoint_cv_.notify_one();
  }
}

std::vector<std::string> SqliteStore::take_removals() {
  std::lock_guard<std::mutex> lock(removals_mu_);
  std::vector<std::string> taken;
  taken.swap(removals_);
  return taken;
}

void SqliteStore::finish_removals(std::vector<std::string>& taken, bool durable) {
  if (durable) {
    for (const std::string& name : taken) files_->remove(name);
    return;
  }
  std::lock_guard<std::mutex> lock(removals_mu_);
  for (std::string& name : taken) removals_.push_back(std::move(name));
}

std::size_t SqliteStore::pending_removals() {
  std::lock_guard<std::mutex> lock(removals_mu_);
  return removals_.size();
}

bool SqliteStore::checkpoint() {
  if (!files_) return true;
  std::lock_guard<std::mutex> lock(mutex_);
  std::lock_guard<std::mutex> running(checkpointing_);
  std::vector<std::string> taken = take_removals();
  int log = 0, done = 0;
  const bool complete =
      sqlite3_wal_checkpoint_v2(db_, "main", SQLITE_CHECKPOINT_PASSIVE, &log, &done) == SQLITE_OK && done == log;
  finish_removals(taken, complete);
  return complete;
}

// The WAL's checkpoints. SQLite's own (wal_autocheckpoint) run in the commit
// that crosses the size, on the writer's thread: a copy of the WAL into the
// file and two fsyncs, ~3.4 ms every 4 MiB here, in which no job's end is
// written nor reported. 300 full results through the server ran at 730-980
// jobs/s with them and at 1370-1380 with none at all (2026-12-22). Here a
// thread of its own checkpoints on a second connection, concurrently with
// the commits (PASSIVE: what was committed when it began), and a commit
// that finds the WAL at the bound checkpoints it first itself.
bool SqliteStore::start_checkpointer(std::string& error) {
  std::int64_t page_size = 0;
  sqlite3_stmt* ps = nullptr;
  if (sqlite3_prepare_v2(db_, "PRAGMA page_size", -1, &ps, nullptr) == SQLITE_OK && sqlite3_step(ps) == SQLITE_ROW)
    page_size = sqlite3_column_int64(ps, 0);
  sqlite3_finalize(ps);
  if (page_size <= 0) {
    error = "cannot initialise the store " + path_ + ": no page size (" + sqlite_error() + ")";
    return false;
  }
  // In pages, whatever the file's page size (an older store's are 4 KiB).
  checkpoint_pages_ = std::max<std::int64_t>(1, options_.checkpoint_bytes / page_size);
  wal_limit_pages_ = std::max<std::int64_t>(checkpoint_pages_, options_.wal_limit_bytes / page_size);
  // Replaces SQLite's automatic checkpoints (wal_autocheckpoint) on this connection.
  sqlite3_wal_hook(db_, &SqliteStore::on_commit, this);
  bound_at_ = wal_limit_pages_;
  // A WAL left behind (a crash) is checkpointed now, and counted.
  int log = 0, done = 0;
  const int rc = sqlite3_wal_checkpoint_v2(db_, "main", SQLITE_CHECKPOINT_PASSIVE, &log, &done);
  if (rc == SQLITE_OK && log > 0) wal_frames_ = log;
  opened_durable_ = rc == SQLITE_OK && done == log;
  // After a restart the WAL file is cut back to the bound (it keeps its
  // size otherwise, and is written over from its beginning).
  if (!exec(("PRAGMA journal_size_limit=" + std::to_string(wal_limit_pages_ * page_size)).c_str())) {
    error = "cannot initialise the store " + path_ + ": " + last_error();
    return false;
  }
  if (!options_.background) return true;
  if (sqlite3_open_v2(path_.c_str(), &checkpoint_db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, nullptr) !=
          SQLITE_OK ||
      sqlite3_exec(checkpoint_db_, "PRAGMA synchronous=NORMAL", nullptr, nullptr, nullptr) != SQLITE_OK) {
    error = "cannot open the store " + path_ + " a second time, for its checkpoints: " +
            (checkpoint_db_ ? sqlite3_errmsg(checkpoint_db_) : "out of memory");
    return false;
  }
  try {
    checkpointer_ = std::thread([this] { checkpoint_loop(); });
  } catch (const std::system_error& e) {
    error = "cannot start the thread that checkpoints the store " + path_ + ": " + e.what();
    return false;
  }
  return true;
}

int SqliteStore::on_commit(void* self, sqlite3* /*db*/, const char* /*name*/, int frames) {
  auto* store = static_cast<SqliteStore*>(self);
  if (frames < store->wal_frames_) {  // the WAL started again
    store->bound_at_ = store->wal_limit_pages_;
    store->background_at_ = 0;
  }
  store->wal_frames_ = frames;
  store->frames_seen_ = frames;
  if (frames >= std::max(store->checkpoint_pages_, store->background_at_.load()) && store->checkpoint_db_ != nullptr) {
    {
      std::lock_guard<std::mutex> lock(store->checkpoint_mu_);
      store->checkpoint_due_ = true;
    }
    store->checkpoint_cv_.notify_one();
  }
  return SQLITE_OK;
}

void SqliteStore::checkpoint_loop() {
  std::unique_lock<std::mutex> lock(checkpoint_mu_);
  while (true) {
    checkpoint_cv_.wait(lock, [&] { return stopping_ || checkpoint_due_; });
    if (stopping_) return;
    checkpoint_due_ = false;
    lock.unlock();
    // Busy (the bound's checkpoint is at work) or failed: the next commit
    // over the size asks again, and the bound holds either way.
    {
      std::lock_guard<std::mutex> running(checkpointing_);
      // Removals asked for before this pass began: their commits are in the
      // WAL it syncs, when it copies all of it.
      std::vector<std::string> removals = take_removals();
      int log = 0, done = 0;
      const int rc = sqlite3_wal_checkpoint_v2(checkpoint_db_, "main", SQLITE_CHECKPOINT_PASSIVE, &log, &done);
      finish_removals(removals, rc == SQLITE_OK && done == log);
      if (rc == SQLITE_OK) {
        // `done` counts every frame checkpointed since the WAL started, this
        // pass's and the earlier ones'.
        if (log < last_log_ ? done > 0 : done > last_done_) ++background_checkpoints_;
        last_log_ = log;
        last_done_ = done;
      } else if (rc != SQLITE_BUSY) {
        // Failed (a full disk): not again at every commit, only once the
        // WAL has grown by another checkpoint's worth.
        background_at_ = frames_seen_.load() + checkpoint_pages_;  // SQLite's log count is -1 on an error
        ++failed_checkpoints_;
      }
    }
    lock.lock();
  }
}

void SqliteStore::bound_wal() {
  if (wal_limit_pages_ == 0 || wal_frames_ < bound_at_) return;
  // After a background pass at work: RESTART copies the rest, and the next
  // transaction writes the WAL from its start (no reader holds it: readers
  // share this connection and its mutex). Another process's reader (the
  // sqlite3 shell, a backup) is not waited for: the RESTART then copies
  // what it can, and is tried again only once the WAL has grown by another
  // checkpoint's worth, not at every commit.
  std::lock_guard<std::mutex> running(checkpointing_);
  std::vector<std::string> removals = take_removals();
  sqlite3_busy_timeout(db_, 0);
  int log = 0, done = 0;
  const int rc = sqlite3_wal_checkpoint_v2(db_, "main", SQLITE_CHECKPOINT_RESTART, &log, &done);
  sqlite3_busy_timeout(db_, kBusyTimeoutMs);
  finish_removals(removals, rc == SQLITE_OK);
  if (rc == SQLITE_OK) {
    wal_frames_ = 0;
    bound_at_ = wal_limit_pages_;
    ++bound_checkpoints_;
  } else {
    bound_at_ = wal_frames_ + checkpoint_pages_;
    ++failed_checkpoints_;
  }
}

}  // namespace impactsim::server
