// The job manager's read side: a job, a page of jobs, a result, a
// scenario, a watcher's wait for a change, and the counters; on a shared
// store what this replica does not hold is read from the database
// (job_manager_shared.cpp). The state machine is job_manager.cpp.
#include "job_manager.hpp"

#include <algorithm>
#include <charconv>

#include "job_record.hpp"

namespace impactsim::server {

using namespace job_detail;

Status JobManager::get(const std::string& job_id, v1::Job& job) const {
  std::unique_lock<std::mutex> lock(mu_);
  auto rec = find(job_id);
  if (!rec && shared_) {
    lock.unlock();
    StoredJob j;
    if (Status st = shared_get(job_id, j); !st.ok()) return st;
    job = std::move(j.job);
    return {};
  }
  if (!rec) return Status::error(Code::not_found, "no job " + quoted(job_id));
  if (rec->damaged) return Status::error(Code::data_loss, rec->job.error());
  job = rec->job;
  if (shared_ && !terminal(job.state())) {
    // Running here, and its end maybe just committed (the database is told
    // before this replica's memory): never older than what others read.
    lock.unlock();
    StoredJob j;
    if (shared_get(job_id, j).ok() && terminal(j.job.state())) job = std::move(j.job);
  }
  return {};
}

Status JobManager::list(v1::JobState state, int page_size, const std::string& page_token,
                        v1::ListJobsResponse& out, bool newest_first) const {
  if (page_size < 0)
    return {Code::invalid_argument, "invalid request",
            {{"page_size", "must be 0 (50) or more, got " + std::to_string(page_size)}}};
  if (!v1::JobState_IsValid(state))
    return {Code::invalid_argument, "invalid request",
            {{"state", "unknown value " + std::to_string(state)}}};
  if (page_size == 0) page_size = 50;
  page_size = std::min(page_size, kMaxPageSize);  // capped, and the reply says so
  out.set_page_size(page_size);
  long long from = 0;  // the last job of the previous page
  if (!page_token.empty()) {
    // Exactly the digits list() wrote: no sign, spaces or overflow.
    const char* end = page_token.data() + page_token.size();
    const auto [ptr, ec] = std::from_chars(page_token.data(), end, from);
    if (ec != std::errc() || ptr != end || from < 0)
      return {Code::invalid_argument, "invalid request",
              {{"page_token", "is not a token this server returned"}}};
  }
  if (shared_) {
    // The database's jobs, every replica's: one more than the page, to know
    // whether there is a next one.
    std::vector<StoredJob> rows;
    if (!shared_->list(state, from, page_size + 1, newest_first, rows))
      return Status::error(Code::unavailable, "the job store cannot be read: " + store_.last_error());
    for (std::size_t i = 0; i < rows.size() && static_cast<int>(i) < page_size; ++i) {
      v1::Job* copy = out.add_jobs();
      *copy = std::move(rows[i].job);
      copy->clear_summary();
    }
    if (static_cast<int>(rows.size()) > page_size) out.set_next_page_token(std::to_string(rows[page_size - 1].seq));
    return {};
  }
  std::lock_guard<std::mutex> lock(mu_);
  std::int64_t last_seq = 0;
  // false: the page is full and one more job exists.
  auto add = [&](std::int64_t seq, const v1::Job& j) {
    if (state != v1::JOB_STATE_UNSPECIFIED && j.state() != state) return true;
    if (out.jobs_size() == page_size) {
      out.set_next_page_token(std::to_string(last_seq));
      return false;
    }
    v1::Job* copy = out.add_jobs();
    *copy = j;
    copy->clear_summary();
    last_seq = seq;
    return true;
  };
  if (newest_first) {
    auto it = page_token.empty() ? by_seq_.end() : by_seq_.lower_bound(from);
    while (it != by_seq_.begin()) {
      --it;
      if (!add(it->first, it->second->job)) break;
    }
  } else {
    for (auto it = by_seq_.upper_bound(from); it != by_seq_.end(); ++it)
      if (!add(it->first, it->second->job)) break;
  }
  return {};
}

Status JobManager::scenario(const std::string& job_id, v1::Scenario& out) const {
  {
    std::lock_guard<std::mutex> lock(mu_);
    const std::shared_ptr<Record> rec = find(job_id);
    if (!rec && !shared_) return Status::error(Code::not_found, "no job " + quoted(job_id));
    if (rec && rec->damaged) return Status::error(Code::data_loss, rec->job.error());
    if (rec && !rec->scenario_in_store_only) {
      out = rec->scenario;
      return {};
    }
  }
  if (shared_) {
    StoredJob j;
    if (Status st = shared_get(job_id, j); !st.ok()) return st;
  }
  std::optional<v1::Scenario> stored = store_.get_scenario(job_id);
  if (!stored)
    return Status::error(Code::internal, "the scenario of job " + quoted(job_id) + " cannot be read from the store: " +
                                             store_.last_error());
  out = std::move(*stored);
  return {};
}

Status JobManager::result(const std::string& job_id, std::shared_ptr<const v1::Result>& out) const {
  std::shared_ptr<Record> rec;
  {
    std::lock_guard<std::mutex> lock(mu_);
    rec = find(job_id);
  }
  bool running_here = false;
  if (rec && shared_) {
    std::lock_guard<std::mutex> lock(mu_);
    running_here = !terminal(rec->job.state());
  }
  if (shared_ && (!rec || running_here)) return shared_result(job_id, out);
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!rec) return Status::error(Code::not_found, "no job " + quoted(job_id));
    if (rec->damaged) return Status::error(Code::data_loss, rec->job.error());
    if (!terminal(rec->job.state()))
      return Status::error(Code::failed_precondition,
                           "job " + quoted(job_id) + " is " + state_name(rec->job.state()) +
                               ": its result exists once it has finished (WatchJob tells when)");
    out = rec->result;
    if (out) return {};
    out = rec->loaded.lock();  // another reader's copy, still in use
    if (out) return {};
  }
  std::string damage;
  std::optional<v1::Result> stored = store_.get_result(job_id, &damage);
  if (!damage.empty())
    return Status::error(Code::data_loss, "the result of job " + quoted(job_id) + " is in the store but damaged (" +
                                              damage + "): it is lost");
  if (!stored) {
    std::lock_guard<std::mutex> lock(mu_);
    if (rec->stored_bytes > 0) {
      // It has one in the store, which did not give it: evicted by
      // retention meanwhile, or a read error. Never an empty result.
      if (!find(job_id))
        return Status::error(Code::not_found, "no job " + quoted(job_id) + " (retention evicted it as it was read)");
      return Status::error(Code::unavailable, "the job store could not give the result of job " + quoted(job_id) +
                                                  ": " + store_.last_error());
    }
    // Cancelled before it ran: an empty result with the job's summary.
    auto empty = std::make_shared<v1::Result>();
    *empty->mutable_summary() = rec->job.summary();
    out = empty;
    return {};
  }
  auto loaded = std::make_shared<const v1::Result>(std::move(*stored));
  std::lock_guard<std::mutex> lock(mu_);
  out = rec->loaded.lock();  // loaded meanwhile by another reader: share that one
  if (!out) {
    out = loaded;
    rec->loaded = loaded;
  }
  return {};
}

bool JobManager::wait_for_change(const std::string& job_id, std::uint64_t& version,
                                 std::size_t& impacts_seen, std::chrono::milliseconds timeout,
                                 v1::Job& job, std::vector<v1::ImpactEvent>& new_impacts,
                                 std::size_t max_new_impacts) const {
  std::unique_lock<std::mutex> lock(mu_);
  auto rec = find(job_id);
  if (!rec && shared_) return wait_for_shared_change(lock, job_id, version, timeout, job);
  if (!rec) return false;
  rec->changed.wait_for(lock, timeout, [&] { return rec->version != version; });
  version = rec->version;
  job = rec->job;
  std::size_t i = impacts_seen;
  for (; i < rec->impacts.size() && new_impacts.size() < max_new_impacts; ++i) new_impacts.push_back(rec->impacts[i]);
  impacts_seen = i;
  return true;
}

std::size_t JobManager::queued() const {
  if (shared_) return static_cast<std::size_t>(std::max<std::int64_t>(0, shared_->queued_count()));
  std::lock_guard<std::mutex> lock(mu_);
  return queue_.size();
}

std::size_t JobManager::running() const {
  std::lock_guard<std::mutex> lock(mu_);
  return running_;
}

std::size_t JobManager::scenarios_in_memory() const {
  std::lock_guard<std::mutex> lock(mu_);
  return scenarios_in_memory_;
}

}  // namespace impactsim::server
