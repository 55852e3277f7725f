// The job manager's sweeps: a sweep's grid planned (sweep_planner.hpp),
// checked against the queue's room, queued as one, and its rows read back.
#include "job_manager.hpp"

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <map>
#include <thread>

#include "job_record.hpp"

namespace impactsim::server {

using google::protobuf::util::TimeUtil;
using namespace job_detail;

Status JobManager::submit_sweep(const v1::SubmitSweepRequest& request, v1::Sweep& sweep) {
  if (draining_) return Status::draining();
  // The room in the queue first: a sweep that cannot fit is refused before
  // its scenarios are built.
  std::size_t room = 0;
  if (shared_) {
    // Every replica's queue; replicas that submit at once may overshoot the
    // bound by what they submit meanwhile (docs/replicas.md).
    const std::int64_t queued = shared_->queued_count();
    if (queued < 0) return Status::error(Code::unavailable, "the job store cannot be read: " + store_.last_error());
    room = options_.queue_capacity - std::min<std::size_t>(options_.queue_capacity, static_cast<std::size_t>(queued));
  } else {
    std::lock_guard<std::mutex> lock(mu_);
    room = options_.queue_capacity - std::min(options_.queue_capacity, queue_.size() + entering_ + reserved_);
  }
  SweepPlan plan;
  if (Status st = server::plan_sweep(request, options_.limits, plan, room); !st.ok()) return st;
  const std::vector<schema::Axis>& axes = plan.axes;
  const std::vector<schema::GridPoint>& grid = plan.grid;
  std::vector<v1::Scenario>& scenarios = plan.scenarios;  // each moved into its job
  if (plan.checked.size() != scenarios.size())
    return Status::error(Code::internal, "the sweep's plan has " + std::to_string(plan.checked.size()) +
                                             " checked points for " + std::to_string(scenarios.size()) + " scenarios");
  // One server's queue: the sweep is queued whole or refused before any of
  // its points is. Its points' idempotency keys are checked first, and the
  // places its new points need are reserved (others' submissions meanwhile
  // find them taken); whatever fails after that cancels the points it
  // queued (below).
  struct Reservation {
    JobManager& m;
    std::size_t left = 0;
    ~Reservation() {
      std::lock_guard<std::mutex> lock(m.mu_);
      m.reserved_ -= left;
    }
  } reservation{*this};
  // A retried SubmitSweep whose first attempt was recorded (its answer lost
  // on the way) is answered with that sweep, not made again over the same
  // points (review: a second sweep whose rows were all the first one's
  // jobs, which retention never filled, dated or deleted).
  std::string earlier;
  auto answer_with_earlier = [&]() -> Status {
    if (Status st = get_sweep(earlier, sweep); !st.ok()) return st;
    if (sweep.total() != static_cast<int>(grid.size()))
      return Status::error(Code::failed_precondition,
                           "idempotency key " + quoted(request.idempotency_key()) + " was used for sweep " + earlier +
                               " of " + std::to_string(sweep.total()) + " points; this one has " +
                               std::to_string(grid.size()));
    return {};
  };
  if (!shared_) {
    std::lock_guard<std::mutex> lock(mu_);  // again: others may have queued meanwhile
    std::size_t fresh = 0;
    for (std::size_t p = 0; p < grid.size(); ++p) {
      if (!request.idempotency_key().empty()) {
        const std::string key = request.idempotency_key() + "/" + std::to_string(p);
        auto it = by_key_.find(key);
        if (it != by_key_.end()) {
          if (Status st = same_scenario_for_key(key, it->second->job, plan.checked[p].hash); !st.ok()) return st;
          const std::string& of = it->second->job.sweep_id();
          if (earlier.empty() && !of.empty() && sweeps_.count(of)) earlier = of;
          continue;  // that job is the point's (a retried submission)
        }
      }
      ++fresh;
    }
    if (!earlier.empty()) fresh = 0;  // nothing new is queued
    const std::size_t taken = queue_.size() + entering_ + reserved_;
    if (taken + fresh > options_.queue_capacity)
      return Status::error(Code::resource_exhausted,
                           "the sweep's " + std::to_string(fresh) + " jobs do not fit in the "
                           "queue (" + std::to_string(taken) + " of " +
                           std::to_string(options_.queue_capacity) + " taken); retry later");
    reserved_ += fresh;
    reservation.left = fresh;
  }
  if (!earlier.empty()) return answer_with_earlier();
  // A replica: the same check of its points' keys in the database, before
  // any is inserted (review: a taken point key refused the sweep after its
  // earlier points were queued, and they ran). A key taken by the same
  // scenario is that point's job already (a retried submission). Two
  // submissions racing for one key can still both pass here; the insert's
  // unique key then refuses the later one, whose queued points are
  // cancelled (below).
  std::vector<std::string> existing(grid.size());
  if (shared_ && !request.idempotency_key().empty()) {
    std::set<std::string> looked_at;  // sweeps of found points, each read once
    for (std::size_t p = 0; p < grid.size(); ++p) {
      const std::string key = request.idempotency_key() + "/" + std::to_string(p);
      if (std::optional<StoredJob> same = shared_->find_by_key(key)) {
        if (Status st = same_scenario_for_key(key, same->job, plan.checked[p].hash); !st.ok()) return st;
        existing[p] = same->job.job_id();
        const std::string& of = same->job.sweep_id();
        if (earlier.empty() && !of.empty() && looked_at.insert(of).second && shared_->get_sweep(of)) earlier = of;
      }
    }
    if (!earlier.empty()) return answer_with_earlier();
  }
  v1::Sweep s;
  {
    std::int64_t n;
    if (shared_) {
      n = shared_->next_sweep_seq();  // not under mu_: a database call
    } else {
      std::lock_guard<std::mutex> lock(mu_);
      n = next_sweep_++;
    }
    if (n <= 0) return Status::error(Code::unavailable, "the job store cannot be read: " + store_.last_error());
    char id[64];
    std::snprintf(id, sizeof id, "%s-s%06lld", store_.server_id().c_str(), static_cast<long long>(n));
    s.set_sweep_id(id);
  }
  // Its points may finish before it is recorded: retention leaves them
  // alone until it is (or its submission failed).
  {
    std::lock_guard<std::mutex> lock(mu_);
    pending_sweeps_.insert(s.sweep_id());
  }
  struct Pending {
    JobManager& m;
    const std::string id;
    ~Pending() {
      {
        std::lock_guard<std::mutex> lock(m.mu_);
        m.pending_sweeps_.erase(id);
      }
      if (!m.shared_) m.enforce_retention();  // a shared store's runs once a minute
    }
  } pending{*this, s.sweep_id()};
  // A refused sweep's points that this call queued are cancelled (on one
  // server's queue and on a shared one): nothing the client was told was
  // refused runs. Their keys are freed: the sweep's retry makes its points
  // anew (review: a retry after UNAVAILABLE took the cancelled points for
  // its own, and came back all CANCELLED).
  std::vector<std::string> queued_here;
  auto refuse = [&](Status st) {
    if (shared_) persist(0, v1::Job(), nullptr, nullptr, nullptr, /*wait=*/true);  // their inserts first
    for (const std::string& id : queued_here) {
      release_key(id);  // first: the cancel's write of a queued point goes without it
      v1::Job ignored;
      cancel(id, ignored);
    }
    return st;
  };
  for (const schema::Axis& a : axes) s.add_axis_paths(a.path);
  for (std::size_t p = 0; p < grid.size(); ++p) {
    v1::Job job;
    const std::string key = request.idempotency_key().empty()
                                ? std::string()
                                : request.idempotency_key() + "/" + std::to_string(p);
    if (!existing[p].empty()) {
      job.set_job_id(existing[p]);
    } else {
      const std::size_t before = reservation.left;
      Status st = enqueue(std::move(scenarios[p]), key, /*wait=*/false, s.sweep_id(), job, &plan.checked[p],
                          shared_ ? nullptr : &reservation.left);
      if (!st.ok()) return refuse(st);  // the sweep is not recorded
      if (shared_ || reservation.left < before) queued_here.push_back(job.job_id());
    }
    v1::SweepRow* row = s.add_rows();
    for (const std::string& l : grid[p].labels) row->add_values(l);
    row->set_job_id(job.job_id());
  }
  s.set_total(s.rows_size());
  if (shared_) {
    // Every point in the database before the sweep is: a point whose insert
    // failed because another replica holds its key (a retried SubmitSweep)
    // is that replica's job; any other failure fails the sweep.
    persist(0, v1::Job(), nullptr, nullptr, nullptr, /*wait=*/true);  // the points' inserts, committed or not
    std::optional<std::vector<v1::Job>> stored = shared_->sweep_jobs(s.sweep_id());
    if (!stored) return refuse(Status::error(Code::unavailable, "the job store cannot be read: " + store_.last_error()));
    std::set<std::string> present;
    for (const v1::Job& j : *stored) present.insert(j.job_id());
    for (int p = 0; p < s.rows_size(); ++p) {
      v1::SweepRow& row = *s.mutable_rows(p);
      if (present.count(row.job_id())) continue;
      std::optional<StoredJob> same;
      const std::string key = request.idempotency_key() + "/" + std::to_string(p);
      if (!request.idempotency_key().empty()) same = shared_->find_by_key(key);
      if (!same)
        return refuse(Status::error(Code::unavailable, "the job store could not be written (point " +
                                                        std::to_string(p) + "): " + store_.last_error()));
      if (Status st = same_scenario_for_key(key, same->job, plan.checked[static_cast<std::size_t>(p)].hash); !st.ok())
        return refuse(st);
      row.set_job_id(same->job.job_id());
    }
  }
  // Acknowledged once the store has the sweep and, before it, all its jobs.
  // A shared database's failure is worth a retry (UNAVAILABLE); a local
  // store's (a full disk) is not.
  if (!persist(0, v1::Job(), nullptr, nullptr, &s, /*wait=*/true))
    return refuse(Status::error(shared_ ? Code::unavailable : Code::internal,
                                "the job store could not be written: " + store_.last_error()));
  if (!shared_) {
    std::lock_guard<std::mutex> lock(mu_);
    sweeps_[s.sweep_id()] = s;
    count_sweep(s);
  }
  return get_sweep(s.sweep_id(), sweep);
}

namespace {

// The rows from `from` on get their finished job (`job_of(row)`, null if
// it has none) until `budget` bytes of them are spent; at least one row is
// looked at, so that every request moves on. `row_at(i)` is where row i is
// (the sweep's own row, or one added to a page). With `to_unfinished`, the
// page also ends just after its first unfinished row: a reader of finished
// rows in order (impactctl, while the sweep runs) would drop what follows.
// Returns the page's end.
template <typename RowAt, typename JobOf>
int page_jobs(int from, int rows, std::size_t budget, bool to_unfinished, RowAt&& row_at, JobOf&& job_of) {
  std::size_t bytes = 0;
  int end = from;
  while (end < rows && (end == from || bytes < budget)) {
    v1::SweepRow& row = row_at(end++);
    if (!terminal(row.state())) {
      if (to_unfinished) break;
      continue;
    }
    if (const v1::Job* job = job_of(row)) {
      *row.mutable_job() = *job;
      bytes += row.job().ByteSizeLong();
    }
  }
  return end;
}

Status check_jobs_from(int from, int rows) {
  if (from >= 0 && from <= rows) return {};
  return {Code::invalid_argument, "invalid request",
          {{"jobs_from", "must be between 0 and the sweep's " + std::to_string(rows) + " rows, got " +
                             std::to_string(from)}}};
}

// Attaches jobs to the sweep's rows in place; with `page_only`, the page
// ends after its first unfinished row, and the rows outside it are dropped.
template <typename JobOf>
Status attach_jobs(v1::Sweep& sweep, int from, std::size_t budget, bool page_only, JobOf&& job_of) {
  if (Status st = check_jobs_from(from, sweep.rows_size()); !st.ok()) return st;
  const int end = page_jobs(
      from, sweep.rows_size(), budget, page_only, [&](int i) -> v1::SweepRow& { return *sweep.mutable_rows(i); },
      job_of);
  sweep.set_jobs_end(end);
  if (page_only) {
    auto* rows = sweep.mutable_rows();
    rows->DeleteSubrange(end, rows->size() - end);
    rows->DeleteSubrange(0, from);
    sweep.set_rows_from(from);
  }
  return {};
}

}  // namespace

void JobManager::count_sweep(const v1::Sweep& sweep) {
  SweepTally t;
  t.rows = sweep.rows_size();
  // A finished row whose copy here lacks what its job said: its sweep's
  // last row ended before it was recorded, or at a shutdown, or an older
  // server stored it.
  bool unfilled = false;
  for (int i = 0; i < sweep.rows_size(); ++i) {
    const v1::SweepRow& row = sweep.rows(i);
    const std::shared_ptr<Record> rec = find(row.job_id());
    if (!rec) {
      if (terminal(row.state())) ++t.finished;  // evicted: the row was filled then
      continue;
    }
    const bool finished = terminal(rec->job.state());
    t.finished += finished;
    unfilled = unfilled || (finished && !filled_from(row, rec->job));
    ++t.in_memory;
    rec->in_sweeps.push_back({sweep.sweep_id(), i, finished});  // bump() counts its end
  }
  if (t.finished == t.rows && unfilled) sweeps_to_store_.push_back(sweep.sweep_id());
  sweep_tally_[sweep.sweep_id()] = t;
}

void JobManager::release_key(const std::string& job_id) {
  if (shared_) {
    if (!shared_->release_key(job_id))
      log().warn("job " + job_id + ": its idempotency key could not be freed: " + store_.last_error());
    // This replica may run it: its record's key goes too.
  }
  // In memory only: the cancel that follows writes the record (a queued
  // point), or its run's end does (a running one), without the key. A
  // write of the whole record here could land after a finished point's
  // deferred end, and put it back RUNNING (review). A point that finished
  // before keeps its key in the store; at a restart the newer job with that
  // key, the retry's, wins (jobs load in sequence order).
  std::lock_guard<std::mutex> lock(mu_);
  const std::shared_ptr<Record> rec = find(job_id);
  if (!rec || rec->job.idempotency_key().empty()) return;
  if (auto k = by_key_.find(rec->job.idempotency_key()); k != by_key_.end() && k->second == rec) by_key_.erase(k);
  rec->job.clear_idempotency_key();
  bump(*rec);
}

Status JobManager::get_sweep(const std::string& sweep_id, v1::Sweep& sweep, std::optional<int> jobs_from,
                             bool progress_only, bool page_only) const {
  page_only = page_only && jobs_from.has_value();
  if (shared_) {
    // Its points run at every replica: their states are the database's.
    std::optional<v1::Sweep> stored = shared_->get_sweep(sweep_id);
    if (!stored) {
      if (store_.unreachable())
        return Status::error(Code::unavailable, "the job store cannot be reached: " + store_.last_error());
      return Status::error(Code::not_found, "no sweep " + quoted(sweep_id));
    }
    sweep = std::move(*stored);
    std::optional<std::vector<v1::Job>> rows = shared_->sweep_jobs(sweep_id);
    if (!rows) return Status::error(Code::unavailable, "the job store cannot be read: " + store_.last_error());
    std::unordered_map<std::string, v1::Job> jobs;
    // A point that another replica's (retried) SubmitSweep holds is read by its id.
    for (v1::Job& j : *rows) jobs[j.job_id()] = std::move(j);
    for (const v1::SweepRow& row : sweep.rows())
      if (!jobs.count(row.job_id()))
        if (std::optional<StoredJob> j = shared_->get_job(row.job_id())) jobs[row.job_id()] = std::move(j->job);
    int finished = 0;
    for (v1::SweepRow& row : *sweep.mutable_rows()) {
      auto it = jobs.find(row.job_id());
      if (it != jobs.end()) fill_row(it->second, row);
      if (terminal(row.state())) ++finished;
    }
    sweep.set_finished(finished);
    sweep.set_total(sweep.rows_size());
    if (progress_only) sweep.clear_rows();
    if (!jobs_from) return {};
    return attach_jobs(sweep, *jobs_from, options_.sweep_page_bytes, page_only,
                       [&](const v1::SweepRow& row) -> const v1::Job* {
                         auto it = jobs.find(row.job_id());
                         return it == jobs.end() ? nullptr : &it->second;
                       });
  }
  std::unique_lock<std::mutex> lock(mu_);
  auto it = sweeps_.find(sweep_id);
  if (it == sweeps_.end()) return Status::error(Code::not_found, "no sweep " + quoted(sweep_id));
  // An evicted job has no row job: GetJob says what became of it.
  auto job_of = [&](const v1::SweepRow& row) -> const v1::Job* {
    auto rec = find(row.job_id());
    return rec && !rec->damaged ? &rec->job : nullptr;
  };
  const v1::Sweep& all = it->second;
  // The sweep without its rows; then a row as it stands now, filled from its
  // job while the job is here (an evicted one's row was filled then).
  auto head = [&] {
    sweep.Clear();
    sweep.set_sweep_id(all.sweep_id());
    *sweep.mutable_axis_paths() = all.axis_paths();
  };
  auto add_row = [&](const v1::Sweep& from, int i) -> v1::SweepRow& {
    v1::SweepRow& row = *sweep.add_rows();
    row = from.rows(i);
    if (auto rec = find(row.job_id())) fill_row(rec->job, row);
    return row;
  };
  if (progress_only || page_only) {  // a poll, or a page: the states counted, no other row copied
    if (page_only)
      if (Status st = check_jobs_from(*jobs_from, all.rows_size()); !st.ok()) return st;
    const auto counted = sweep_tally_.find(sweep_id);  // count_sweep(), then bump()
    const int finished = counted == sweep_tally_.end() ? 0 : counted->second.finished;
    head();
    sweep.set_finished(finished);
    sweep.set_total(all.rows_size());
    if (progress_only) return {};
    sweep.set_rows_from(*jobs_from);
    sweep.set_jobs_end(page_jobs(
        *jobs_from, all.rows_size(), options_.sweep_page_bytes, true,
        [&](int i) -> v1::SweepRow& { return add_row(all, i); }, job_of));
    return {};
  }
  // Every row, kRowsPerLock at a time, the lock let go between: a
  // 10,000-row sweep read whole held it ~16 ms, and 8 clients reading it in
  // a loop ran its points at 142 jobs/s instead of ~2000 (2026-12-25). Each
  // row is as it stood when it was copied; `finished` counts the rows sent.
  const int rows = all.rows_size();
  head();
  sweep.mutable_rows()->Reserve(rows);
  int finished = 0;
  for (int i = 0; i < rows; ++i) {
    if (i > 0 && i % kRowsPerLock == 0) {
      lock.unlock();
      std::this_thread::yield();  // the workers' turn
      lock.lock();
      it = sweeps_.find(sweep_id);  // deleted meanwhile (retention: it had no jobs left)
      if (it == sweeps_.end()) return Status::error(Code::not_found, "no sweep " + quoted(sweep_id));
    }
    if (terminal(add_row(it->second, i).state())) ++finished;
  }
  sweep.set_finished(finished);
  sweep.set_total(sweep.rows_size());
  if (!jobs_from) return {};
  return attach_jobs(sweep, *jobs_from, options_.sweep_page_bytes, false, job_of);
}

}  // namespace impactsim::server
