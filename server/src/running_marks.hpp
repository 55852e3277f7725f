// Which jobs a server's workers are running, in a small file beside its
// SQLite store (PATH.running): one fixed slot per worker, written without
// fsync at each job's start and cleared at its end.
//
// A job's RUNNING row is written lazily (store_writer.hpp: up to kLazyDelay
// late), so a job that takes its server down within that time reads QUEUED
// at the restart, and its lost run would not be counted
// (JobManagerOptions::max_interrupted_runs): such a job would crash the
// server at every restart. The slots survive a crash of the process (the
// kernel's page cache has them), not one of the machine, which a job does
// not cause. A shared store needs none: its claim is a committed RUNNING row
// before the job runs.
#pragma once

#include <set>
#include <string>

namespace impactsim::server {

class RunningMarks {
 public:
  static constexpr int kSlotBytes = 64;  // a job id of up to 63 bytes (ours are ~15)
  // What is read of a file a previous server left, at most: 16,384 workers.
  static constexpr long kMaxFileBytes = 16384L * kSlotBytes;

  RunningMarks() = default;
  ~RunningMarks();
  RunningMarks(const RunningMarks&) = delete;
  RunningMarks& operator=(const RunningMarks&) = delete;

  // Opens (creates) `path`, never through a symbolic link and only a
  // regular file, and reads the job ids a previous server left in it
  // (left_running()). Empty path: no file, nothing is ever marked. False,
  // with `error` naming the file and the reason, if it cannot be used.
  bool open(const std::string& path, std::string& error);
  const std::set<std::string>& left_running() const { return left_; }
  // Forgets what the previous server left (once its counts are durable).
  void reset();
  // Worker `slot` (0, 1, ...) runs `job_id` / runs nothing. Best effort: a
  // failed write loses only the count of a crash during that job.
  void mark(int slot, const std::string& job_id);
  void clear(int slot);

 private:
  int fd_ = -1;
  std::set<std::string> left_;
};

}  // namespace impactsim::server
