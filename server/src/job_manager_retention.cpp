// The job manager's retention (--retain-seconds, --retain-bytes,
// --retain-jobs) and its janitor thread: finished jobs and their results
// evicted by age, size and count, from memory and the store; on a shared
// store, in the database.
#include "job_manager.hpp"

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <map>
#include <set>

#include "job_record.hpp"
#include "timestamp.hpp"

namespace impactsim::server {

using google::protobuf::util::TimeUtil;
using namespace job_detail;

namespace {
// To the nanosecond (TimeUtil::DurationToSeconds truncates to whole seconds:
// a retention under a second was a second).
double seconds_between(const google::protobuf::Timestamp& from, const google::protobuf::Timestamp& to) {
  return static_cast<double>(TimeUtil::DurationToNanoseconds(to - from)) * 1e-9;
}
}  // namespace

std::size_t JobManager::retained_bytes() const {
  std::lock_guard<std::mutex> lock(mu_);
  return retained_bytes_;
}

std::size_t JobManager::cached_result_bytes() const {
  std::lock_guard<std::mutex> lock(mu_);
  return cached_bytes_;
}

std::size_t JobManager::cached_results() const {
  std::lock_guard<std::mutex> lock(mu_);
  return cached_.size();
}

std::size_t JobManager::enforce_retention() {
  if (shared_) {
    // In the database, for every replica's jobs, one replica at a time, in
    // batches with a lease round between them (on the janitor's thread: the
    // only caller on a shared store). Review: 300,000 jobs evicted in one
    // transaction held the connection for 16 s, past the leases, and this
    // replica's running job was re-run elsewhere.
    std::size_t total = 0;
    while (true) {
      const int n = shared_->evict(options_.retain_seconds, options_.retain_bytes, SharedQueue::kEvictBatch,
                                   options_.retain_jobs);
      if (n < 0) log().warn("retention: the store could not be cleaned: " + store_.last_error());
      if (n > 0) total += static_cast<std::size_t>(n);
      if (n < SharedQueue::kEvictBatch || draining_) break;
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (stopping_) break;
      }
      shared_tick();
    }
    if (total > 0 && log().enabled(LogLevel::debug))
      log().debug("retention: " + std::to_string(total) + " finished job(s) evicted");
    return total;
  }
  std::vector<std::string> evicted;
  std::map<std::string, v1::Sweep> sweeps;  // to store again: rows filled or dated
  std::set<std::string> to_store;
  std::vector<std::string> emptied;  // whose last job in memory is evicted
  std::vector<std::string> gone_sweeps;     // whose every job is evicted: they go with the last
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_ || !retention_ready_) return 0;
    const google::protobuf::Timestamp now = now_timestamp();
    // Oldest first by the order their ends were stored, and only jobs whose
    // end is (by_end_: a job's end and its eviction reach the store in that
    // order). The scan stops at the first finished job that may stay: what
    // follows ended later.
    std::size_t passed = 0;  // finished jobs the scan left in place (a sweep's still being submitted)
    for (auto it = by_end_.begin(); it != by_end_.end();) {
      Record& r = *it->second;
      // Not a job of a sweep still being submitted: its row is not there yet
      // to keep what the job said (submit_sweep runs the rules again once
      // it is). Nor counted, for the jobs after it.
      if (!r.job.sweep_id().empty() && pending_sweeps_.count(r.job.sweep_id())) {
        ++passed;
        ++it;
        continue;
      }
      const bool over_bytes = options_.retain_bytes > 0 && retained_bytes_ > options_.retain_bytes;
      const bool over_count = options_.retain_jobs > 0 && by_end_.size() - passed > options_.retain_jobs;
      const bool too_old = options_.retain_seconds > 0 && r.job.has_finished_at() &&
                           seconds_between(r.job.finished_at(), now) > options_.retain_seconds;
      if (!over_bytes && !too_old && !over_count) break;
      evicted.push_back(r.job.job_id());
      r.changed.notify_all();  // its watchers see it gone
      if (change_hook_) change_hook_(r.job.job_id());
      // Its rows keep what it said: filled when its sweep was stored
      // finished (below), unless the job ended otherwise since (its end
      // was not durable then, and it ran again after a restart); filled and
      // stored now if not.
      for (const Record::SweepRowRef& ref : r.in_sweeps) {
        auto sw = sweeps_.find(ref.sweep_id);
        if (sw == sweeps_.end() || ref.row >= sw->second.rows_size()) continue;
        v1::SweepRow& row = *sw->second.mutable_rows(ref.row);
        if (row.job_id() != r.job.job_id()) continue;
        if (!filled_from(row, r.job)) {
          fill_row(r.job, row);
          to_store.insert(ref.sweep_id);
        }
        auto t = sweep_tally_.find(ref.sweep_id);
        if (t != sweep_tally_.end() && --t->second.in_memory == 0) emptied.push_back(ref.sweep_id);
      }
      by_id_.erase(r.job.job_id());
      by_seq_.erase(r.seq);
      if (!r.job.idempotency_key().empty()) {
        auto k = by_key_.find(r.job.idempotency_key());
        if (k != by_key_.end() && k->second.get() == &r) by_key_.erase(k);
      }
      // In the cache: near its front, as the oldest jobs go first (a look
      // through all of it, ~180,000 summaries at its default, was each
      // evicted job's when most had left the cache long before).
      if (r.in_cache) {
        auto c = std::find(cached_.begin(), cached_.end(), it->second);
        if (c != cached_.end()) {
          cached_bytes_ -= r.cached_bytes;
          r.in_cache = false;
          cached_.erase(c);
        }
      }
      retained_bytes_ -= std::min(retained_bytes_, r.stored_bytes);
      r.end_order = 0;
      it = by_end_.erase(it);
    }
    // A sweep whose jobs are all gone keeps its rows, and goes
    // --retain-seconds after its last row's end (review: sweeps were kept
    // for ever, 67 bytes a point, whatever the retention).
    for (const std::string& id : emptied)
      if (note_if_jobless(id)) to_store.insert(id);  // with its rows' new dates
    // A sweep whose last row finished since the last pass is stored with
    // every row filled from its job whose end is durable (a job's end that
    // is not, a cancel's or one whose write failed, fills its row when it
    // is evicted, which waits for it).
    for (const std::string& id : sweeps_to_store_) {
      auto sw = sweeps_.find(id);
      if (sw == sweeps_.end()) continue;
      for (v1::SweepRow& row : *sw->second.mutable_rows()) {
        const std::shared_ptr<Record> rec = find(row.job_id());
        if (rec && terminal(rec->job.state()) && rec->scenario_in_store_only && !filled_from(row, rec->job))
          fill_row(rec->job, row);
      }
      to_store.insert(id);
    }
    sweeps_to_store_.clear();
    for (const std::string& id : to_store)
      if (auto sw = sweeps_.find(id); sw != sweeps_.end()) sweeps[id] = sw->second;
    // Jobless sweeps, oldest first: past the age, or while their rows are
    // more than --retain-jobs.
    while (!jobless_by_end_.empty()) {
      const auto oldest = jobless_by_end_.begin();
      const std::string id = oldest->second;
      const bool too_old =
          options_.retain_seconds > 0 &&
          static_cast<double>(TimeUtil::TimestampToNanoseconds(now) - oldest->first) * 1e-9 > options_.retain_seconds;
      const bool too_many = options_.retain_jobs > 0 && jobless_rows_ > options_.retain_jobs;
      if (!too_old && !too_many) break;
      auto sw = sweeps_.find(id);
      jobless_rows_ -= std::min<std::size_t>(jobless_rows_, sw == sweeps_.end() ? 0 : sw->second.rows_size());
      if (sw != sweeps_.end()) sweeps_.erase(sw);
      sweep_tally_.erase(id);
      sweeps.erase(id);
      gone_sweeps.push_back(id);
      jobless_sweeps_.erase(id);
      jobless_by_end_.erase(oldest);
    }
  }
  if (evicted.empty() && gone_sweeps.empty() && sweeps.empty()) return 0;
  if (!evicted.empty()) changed_.notify_all();  // watchers of an evicted job see it gone
  // The rows first, then the jobs they keep (a crash between two commits
  // keeps a row and its job, not neither). A sweep whose write failed is
  // stored again at the next pass. Deferred: they ride with the next
  // commit (of the jobs' ends that come, at most StoreWriter::kLazyDelay
  // later), not a commit of their own after each pass at the bound.
  for (auto& [id, sweep] : sweeps) {
    auto sw = std::make_shared<StoreWrite>();
    sw->sweep = std::move(sweep);
    sw->timing = StoreWrite::Timing::deferred;
    sw->after_write = [this, id = id](bool committed) {
      if (committed) return;
      std::lock_guard<std::mutex> lock(mu_);
      sweeps_to_store_.push_back(id);
    };
    writer_.post(sw);
  }
  const std::size_t gone_sweeps_count = gone_sweeps.size();
  if (!evicted.empty() || !gone_sweeps.empty()) {
    auto w = std::make_shared<StoreWrite>();
    w->evict = evicted;
    w->evict_sweeps = std::move(gone_sweeps);
    w->timing = StoreWrite::Timing::deferred;
    writer_.post(w);
  }
  if (log().enabled(LogLevel::debug))
    log().debug("retention: " + std::to_string(evicted.size()) + " finished job(s) evicted" +
                (evicted.empty() ? "" : ", oldest " + evicted.front()) + ", " + std::to_string(gone_sweeps_count) +
                " sweep(s) whose jobs were all gone");
  return evicted.size();
}

void JobManager::retention_after_batch() {
  // After every commit that holds a job's end: one pass for all of them. A
  // pass for each end stored a sweep that still ran once for each of its
  // points that retention took (3000 points at --retain-bytes 1: 776 jobs/s).
  if (!retention_due_) return;
  retention_due_ = false;
  enforce_retention();
}

void JobManager::note_ended(const std::shared_ptr<Record>& rec) {
  if (shared_ || rec->end_order != 0 || rec->damaged || !terminal(rec->job.state())) return;
  auto it = by_id_.find(rec->job.job_id());
  if (it == by_id_.end() || it->second != rec) return;
  rec->end_order = next_end_++;
  by_end_.emplace(rec->end_order, rec);
}

void JobManager::note_found_ends() {
  std::vector<std::shared_ptr<Record>> ended;
  for (const auto& [seq, rec] : by_seq_)
    if (terminal(rec->job.state()) && rec->scenario_in_store_only) ended.push_back(rec);
  std::stable_sort(ended.begin(), ended.end(), [](const auto& a, const auto& b) {
    return TimeUtil::TimestampToNanoseconds(a->job.finished_at()) <
           TimeUtil::TimestampToNanoseconds(b->job.finished_at());
  });
  for (const auto& rec : ended) note_ended(rec);
}

bool JobManager::note_if_jobless(const std::string& sweep_id) {
  auto it = sweeps_.find(sweep_id);
  if (it == sweeps_.end()) return false;
  v1::Sweep& sweep = it->second;
  const auto& rows = sweep.rows();
  if (rows.empty() ||
      std::any_of(rows.begin(), rows.end(), [&](const v1::SweepRow& row) { return by_id_.count(row.job_id()); }))
    return false;
  // A row without an end on record (written before rows kept it, or a
  // damaged job's) is dated now, and the date kept: counted from every
  // start instead, a server restarted more often than the retention would
  // never delete it (review).
  bool dated = false;
  const google::protobuf::Timestamp now = now_timestamp();
  for (v1::SweepRow& row : *sweep.mutable_rows())
    if (!row.has_finished_at()) {
      *row.mutable_finished_at() = now;
      dated = true;
    }
  if (jobless_sweeps_.insert(sweep_id).second) {
    jobless_by_end_.emplace(TimeUtil::TimestampToNanoseconds(last_row_end(sweep)), sweep_id);
    jobless_rows_ += static_cast<std::size_t>(sweep.rows_size());
  }
  return dated;
}

void JobManager::janitor_loop() {
  // Retention once a minute; with a shared store, a lease round every
  // min(1 s, lease / 3).
  const auto period = shared_ ? std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::duration<double>(
                                    std::min(1.0, options_.lease_seconds / 3)))
                              : std::chrono::milliseconds(60000);
  auto last_retention = std::chrono::steady_clock::now();
  while (true) {
    {
      std::unique_lock<std::mutex> lock(mu_);
      janitor_wake_.wait_for(lock, period, [&] { return stopping_; });
      if (stopping_) return;
    }
    if (shared_) {
      shared_tick();
      // Retention once a minute (not after every job: the query reads every
      // finished job's size).
      if (std::chrono::steady_clock::now() - last_retention < std::chrono::seconds(60)) continue;
      last_retention = std::chrono::steady_clock::now();
    }
    enforce_retention();  // age: also when no job finishes
  }
}

}  // namespace impactsim::server
