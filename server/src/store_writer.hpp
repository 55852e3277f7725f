// The one thread that writes to the JobStore: every write queued since the
// last commit goes in one transaction (a group commit), so store writes
// never stall the workers; if a batch fails, each write is retried alone, so
// that one bad write fails only itself, and a write that failed because the
// store was unreachable (a PostgreSQL restart) is tried again for a while.
//
// A deferred write (the end of a sweep's point, which the sweep's client
// reads in pages, not one by one) does not wake the writer: it goes into
// the next commit of a write that does, or, if none comes, into a commit
// of its own kLazyDelay after it was queued. Its after_write (the job's end
// reported) runs after that commit, as for any write: deferred changes when
// the end is durable and reported, never the order. A sweep's points thus
// share commits (a 2000-point summaries-only sweep: about one commit per
// 20 ms instead of one per job).
//
// A lazy write (a job's RUNNING state, which nobody waits for) is deferred
// and more: a lazy update of a job followed in the same commit by a later
// write of the same job under the same guard is not written at all; the
// later one replaces it in the same transaction. So a job costs two
// commits, not three, and its RUNNING row is durable at most kLazyDelay
// late (after a crash in between, the job reads QUEUED, which a restart
// treats as it treats RUNNING).
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "impactsim/v1/service.pb.h"
#include "job_store.hpp"
#include "log.hpp"

namespace impactsim::server {

struct StoreWrite {
  std::int64_t seq = 0;  // > 0: the job (and its scenario, result) is written
  v1::Job job;
  std::optional<v1::Scenario> scenario;  // set: insert
  std::shared_ptr<const v1::Result> result;
  // `result` serialized by whoever queues it (a worker), not by the store's
  // one writer thread; empty: the writer serializes it.
  std::string result_bytes;
  std::optional<v1::Sweep> sweep;
  std::vector<std::string> evict;  // jobs (and results) to delete: retention
  std::vector<std::string> evict_sweeps;  // sweeps to delete (after `sweep`, if both)
  // The claim it is written under (a shared queue's job), and whether a
  // write refused as late is no error (a running job's progress, which its
  // end may overtake).
  JobStore::Guard guard;
  // Run on the writer thread once this write is done, committed or not
  // (then the writer has logged why) ...
  std::function<void(bool committed)> after_write;
  // ... and then, only if it was committed.
  std::function<void()> after_commit;
  // See the top of this file. now: committed as soon as the writer is
  // free; deferred: rides with the next commit (kLazyDelay at most); lazy:
  // deferred, and a later write of the same job in that commit replaces
  // it. Only an update (no scenario) may be lazy.
  enum class Timing { now, deferred, lazy };
  Timing timing = Timing::now;
  // Made by queue() for the future it returns; post() makes none. Setting
  // one costs a futex wake-up (its call_once), a syscall per write: 2000
  // of them in a 1000-point sweep whose inserts and ends nobody waits for.
  std::optional<std::promise<bool>> done;
};

class StoreWriter {
 public:
  // Tries of a write while the store is unreachable (StoreWriter::loop).
  static constexpr int kRetries = 8;
  // The longest a deferred (or lazy) write waits for another write's commit.
  static constexpr std::chrono::milliseconds kLazyDelay{20};
  // Failed writes are logged as errors on `log`.
  // `delay`: kLazyDelay but in tests.
  StoreWriter(JobStore& store, const Logger& log, std::chrono::milliseconds delay = kLazyDelay)
      : store_(store), log_(log), delay_(delay) {}
  ~StoreWriter() { stop(); }
  StoreWriter(const StoreWriter&) = delete;
  StoreWriter& operator=(const StoreWriter&) = delete;

  void start();
  // Writes what is queued, then ends the thread.
  void stop();
  // Resolves to whether the write was committed; writes commit in the order
  // they were queued (or posted).
  std::future<bool> queue(const std::shared_ptr<StoreWrite>& write);
  // The same write, for a caller that does not wait for it: its after_write
  // and after_commit say what became of it.
  void post(const std::shared_ptr<StoreWrite>& write);
  // Run on the writer thread after each batch, once every write's
  // after_write and after_commit have run and before any write's future
  // resolves (the job manager's retention: once a commit, not once a job
  // end, which made a retention tighter than a sweep store the sweep at
  // every point). Set before start().
  void set_after_batch(std::function<void()> hook) { after_batch_ = std::move(hook); }

 private:
  void loop();
  bool apply(const std::deque<std::shared_ptr<StoreWrite>>& writes);

  JobStore& store_;
  const Logger& log_;
  const std::chrono::milliseconds delay_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::shared_ptr<StoreWrite>> writes_;
  std::size_t urgent_ = 0;  // writes_ to commit now
  std::chrono::steady_clock::time_point lazy_since_{};  // when writes_ last became non-empty
  bool stop_ = false;
  std::function<void()> after_batch_;
  std::thread thread_;
};

}  // namespace impactsim::server
