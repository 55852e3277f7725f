#include "job_manager.hpp"

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <set>

#include <unistd.h>

#include "impactsim/core/number_format.hpp"
#include "impactsim/core/simulator.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "job_observer.hpp"
#include "job_record.hpp"
#include "timestamp.hpp"

namespace impactsim::server {

using google::protobuf::util::TimeUtil;
using namespace job_detail;

const Logger& JobManager::log() const {
  static const Logger fallback(LogLevel::info);
  return options_.log ? *options_.log : fallback;
}


JobManager::JobManager(JobStore& store, JobManagerOptions options, JobListener* listener)
    : store_(store),
      shared_(store.queue()),
      options_(options),
      listener_(listener),
      writer_(store, log(), options.deferred_write_delay) {
  writer_.set_after_batch([this] { retention_after_batch(); });
  if (options_.workers <= 0)
    options_.workers = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (options_.max_paced_workers <= 0) options_.max_paced_workers = std::max(1, options_.workers / 2);
}

JobManager::~JobManager() {
  if (shared_) shared_->on_change(nullptr);  // the store outlives this manager: no call after here
  // Without drain() (a server that could not listen, say): the same as a
  // drain with no grace, so that a running job ends as the server's
  // shutdown, never "cancelled by request", and a replica gives its jobs
  // back to the queue (review: a replica that failed to bind its port
  // ended the job it had just claimed CANCELLED).
  draining_ = true;
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
    for (auto& [id, rec] : by_id_) rec->cancel = true;
  }
  work_.notify_all();
  janitor_wake_.notify_all();
  for (auto& t : workers_) t.join();
  if (janitor_.joinable()) janitor_.join();
  if (shared_ && !workers_.empty()) shared_->release_mine();
  writer_.stop();
}

std::string JobManager::start() {
  writer_.start();
  if (shared_) {
    // A replica: the queue is the database's. Nothing to load: a job that
    // was running at a replica that died goes back to the queue when its
    // lease expires.
    char name[64] = {0};
    gethostname(name, sizeof name - 1);
    shared_->set_replica(std::string(name) + "/" + std::to_string(getpid()) + "/" + new_store_id());
    shared_->on_change([this](const std::vector<SharedQueue::Change>& changes) { on_shared_change(changes); });
    for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { shared_worker_loop(); });
    janitor_ = std::thread([this] { janitor_loop(); });
    return "store: shared (" + store_.describe() + "), replica " + shared_->replica() + ", lease " +
           core::fmt(options_.lease_seconds) + " s; " + std::to_string(options_.workers) + " worker(s)";
  }
  std::string marks_error;
  if (!marks_.open(store_.running_marks_path(), marks_error))
    log().warn(marks_error + "; a job that takes the server down within " +
               std::to_string(StoreWriter::kLazyDelay.count()) + " ms of its start is not counted as interrupted");
  std::vector<StoredJob> stored = store_.load_jobs();
  std::size_t requeued = 0, failed = 0, damaged = 0;
  std::vector<std::shared_ptr<Record>> changed;
  {
    std::lock_guard<std::mutex> lock(mu_);
    next_seq_ = store_.max_seq() + 1;
    for (StoredJob& s : stored) {
      next_seq_ = std::max(next_seq_, s.seq + 1);
      auto rec = std::make_shared<Record>();
      rec->seq = s.seq;
      rec->job = std::move(s.job);
      rec->scenario = std::move(s.scenario);
      ++scenarios_in_memory_;
      if (s.damaged) {
        rec->damaged = true;
        rec->job.set_state(v1::JOB_STATE_FAILED);
        rec->job.set_error(damaged_message(rec->job.job_id()));
        ++damaged;
      }
      if (terminal(rec->job.state())) release_scenario(*rec);
      by_id_[rec->job.job_id()] = rec;
      by_seq_[rec->seq] = rec;
      if (!rec->job.idempotency_key().empty()) by_key_[rec->job.idempotency_key()] = rec;
      const v1::JobState st = rec->job.state();
      if (st != v1::JOB_STATE_QUEUED && st != v1::JOB_STATE_RUNNING) continue;
      // Found RUNNING, or marked as running (its RUNNING row may not have
      // been written yet): the server died while it ran (a drain leaves none).
      const bool lost = st == v1::JOB_STATE_RUNNING || marks_.left_running().count(rec->job.job_id()) > 0;
      if (lost && options_.on_restart == OnRestart::requeue &&
          count_interrupted_run(rec->job, options_.max_interrupted_runs)) {
        ++failed;
      } else if (options_.on_restart == OnRestart::requeue) {
        requeue(rec->job);
        queue_.push_back(rec);
        ++requeued;
      } else {
        // --on-restart fail: a lost run is counted all the same (review).
        if (lost) rec->job.set_interrupted_runs(rec->job.interrupted_runs() + 1);
        end_interrupted(rec->job, "interrupted: the server stopped while the job was " +
                                      state_name(lost ? v1::JOB_STATE_RUNNING : st));
        ++failed;
      }
      changed.push_back(rec);
    }
    note_found_ends();
  }
  for (const auto& rec : changed) persist(rec->seq, rec->job, nullptr, nullptr, nullptr, false);
  if (!marks_.left_running().empty()) {
    // The counts durable before the marks go (a crash now must not lose them).
    persist(0, v1::Job(), nullptr, nullptr, nullptr, /*wait=*/true);
    marks_.reset();
  }
  std::vector<v1::Sweep> dated_sweeps;  // sweeps without jobs whose rows were dated now
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (v1::Sweep& s : store_.load_sweeps()) sweeps_[s.sweep_id()] = std::move(s);
    if (!shared_)
      for (const auto& [id, s] : sweeps_) count_sweep(s);
    retention_ready_ = true;
    for (const auto& [id, s] : sweeps_)
      if (note_if_jobless(id)) dated_sweeps.push_back(s);  // its rows' age decides (retention)
    // Past every sweep id ever handed out: stored sweeps, and jobs of sweeps
    // that were never stored (a failed or interrupted SubmitSweep).
    auto suffix = [](const std::string& id) -> std::int64_t {
      const std::size_t p = id.rfind("-s");
      return p == std::string::npos ? 0 : std::atoll(id.c_str() + p + 2);
    };
    for (const auto& [id, sweep] : sweeps_) next_sweep_ = std::max(next_sweep_, suffix(id) + 1);
    for (const auto& [id, rec] : by_id_)
      if (!rec->job.sweep_id().empty()) next_sweep_ = std::max(next_sweep_, suffix(rec->job.sweep_id()) + 1);
  }
  for (const v1::Sweep& s : dated_sweeps) persist(0, v1::Job(), nullptr, nullptr, &s, false);
  {
    const std::map<std::string, std::size_t> sizes = store_.load_result_sizes();
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& [id, bytes] : sizes) {
      auto it = by_id_.find(id);
      if (it == by_id_.end() || !terminal(it->second->job.state())) continue;
      it->second->stored_bytes = bytes;
      retained_bytes_ += bytes;
    }
  }
  const std::size_t evicted = enforce_retention();
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this, i] { worker_loop(i); });
  work_.notify_all();
  janitor_ = std::thread([this] { janitor_loop(); });
  if (damaged > 0)
    log().warn("store: " + std::to_string(damaged) + " job row(s) do not parse (damaged); those jobs answer "
               "DATA_LOSS and their rows are left as they are");
  return "store: " + std::to_string(stored.size()) + " job(s), " + std::to_string(requeued) +
         " re-queued, " + std::to_string(failed) + " marked interrupted" +
         (damaged ? ", " + std::to_string(damaged) + " damaged" : std::string()) +
         (evicted ? ", " + std::to_string(evicted) + " evicted (retention)" : std::string()) + "; server id " +
         store_.server_id() + "; " + std::to_string(options_.workers) + " worker(s)";
}

// ---------------------------------------------------------------- checks

Status JobManager::check(const v1::Scenario& scenario, core::Scenario* converted) const {
  core::Scenario local;
  return check_scenario(scenario, options_.limits, converted ? *converted : local);
}

Status JobManager::check_submit(const v1::Scenario& scenario, const std::string& key,
                                core::Scenario* converted) const {
  if (Status st = check_idempotency_key(key); !st.ok()) return st;
  return check(scenario, converted);
}

Status JobManager::plan_sweep(const v1::SubmitSweepRequest& request, SweepPlan& plan) const {
  return server::plan_sweep(request, options_.limits, plan);
}

// ---------------------------------------------------------------- submit

Status JobManager::submit(const v1::Scenario& scenario, const std::string& key, v1::Job& job) {
  return enqueue(scenario, key, /*wait=*/true, "", job);  // a copy: the request's stays
}

Status JobManager::enqueue(v1::Scenario scenario, const std::string& key, bool wait,
                           const std::string& sweep_id, v1::Job& job, const CheckedPoint* checked,
                           std::size_t* reserved) {
  if (draining_) return Status::draining();
  CheckedPoint point;
  if (checked) {
    if (Status st = check_idempotency_key(key); !st.ok()) return st;
    point = *checked;
  } else {
    core::Scenario converted;
    if (Status st = check_submit(scenario, key, &converted); !st.ok()) return st;
    point = {scenario_hash(converted, scenario.stream()), converted.name};
  }
  const std::string& hash = point.hash;
  if (shared_) return enqueue_shared(std::move(scenario), point.name, hash, key, wait, sweep_id, job);

  // Made before the lock: the store's copy of the scenario, and the record,
  // which nobody sees until it is in the maps.
  auto w = std::make_shared<StoreWrite>();
  w->scenario = scenario;
  auto fresh = std::make_shared<Record>();
  fresh->scenario = std::move(scenario);

  std::shared_ptr<Record> rec;
  v1::Job snapshot;
  std::future<bool> inserted;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!key.empty()) {
      auto it = by_key_.find(key);
      if (it != by_key_.end()) {
        if (Status st = same_scenario_for_key(key, it->second->job, hash); !st.ok()) return st;
        job = it->second->job;
        return {};
      }
    }
    if (reserved != nullptr && *reserved > 0) {
      --*reserved;
      --reserved_;
    } else if (queue_.size() + entering_ + reserved_ >= options_.queue_capacity) {
      return queue_full(queue_.size() + entering_);
    }
    ++entering_;
    rec = std::move(fresh);
    rec->seq = next_seq_++;
    ++scenarios_in_memory_;
    char id[64];
    std::snprintf(id, sizeof id, "%s-%08lld", store_.server_id().c_str(),
                  static_cast<long long>(rec->seq));
    rec->job.set_job_id(id);
    rec->job.set_state(v1::JOB_STATE_QUEUED);
    *rec->job.mutable_submitted_at() = now_timestamp();
    rec->job.set_scenario_hash(hash);
    rec->job.set_scenario_name(point.name);
    rec->job.set_idempotency_key(key);
    rec->job.set_sweep_id(sweep_id);
    by_id_[rec->job.job_id()] = rec;
    by_seq_[rec->seq] = rec;
    if (!key.empty()) by_key_[key] = rec;
    snapshot = rec->job;
    // Queued for the store under the lock: any later update of this job
    // (a cancel, say) is written after its insert.
    w->seq = rec->seq;
    w->job = snapshot;
    if (wait) inserted = writer_.queue(w);
    else writer_.post(w);
  }
  // Acknowledged only once the store has it.
  if (wait && !inserted.get()) {
    std::lock_guard<std::mutex> lock(mu_);
    --entering_;
    by_id_.erase(rec->job.job_id());
    by_seq_.erase(rec->seq);
    if (!key.empty()) by_key_.erase(key);
    release_scenario(*rec);
    return Status::error(Code::internal, "the job store could not be written: " + store_.last_error());
  }
  // Announced before a worker can take it, so listeners see states in order.
  if (listener_) listener_->on_job(snapshot);
  if (log().enabled(LogLevel::debug))
    log().debug("job " + snapshot.job_id() + " queued" +
                (snapshot.scenario_name().empty() ? "" : " (" + snapshot.scenario_name() + ")"));
  bool cancelled_by_drain = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    --entering_;
    if (draining_ && rec->job.state() == v1::JOB_STATE_QUEUED) {
      // drain() has emptied the queue already: this one would never run.
      rec->job.set_state(v1::JOB_STATE_CANCELLED);
      rec->job.set_error("cancelled: the server shut down before it started");
      rec->job.set_cancelled_by_shutdown(true);
      rec->job.mutable_summary()->set_end_reason(v1::END_REASON_CANCELLED);
      *rec->job.mutable_finished_at() = now_timestamp();
      bump(*rec);
      job = rec->job;
      cancelled_by_drain = true;
    } else {
      // Cancelled while its insert was being written: it stays cancelled.
      if (rec->job.state() == v1::JOB_STATE_QUEUED) queue_.push_back(rec);
      job = rec->job;
    }
  }
  // Not under mu_: persist() takes it.
  if (cancelled_by_drain) persist(rec->seq, job, nullptr, nullptr, nullptr, false);
  if (draining_ && job.state() == v1::JOB_STATE_CANCELLED) {
    if (listener_) listener_->on_job(job);
    return Status::draining();
  }
  work_.notify_one();
  return {};
}


// ---------------------------------------------------------------- records

std::shared_ptr<JobManager::Record> JobManager::find(const std::string& job_id) const {
  auto it = by_id_.find(job_id);
  return it == by_id_.end() ? nullptr : it->second;
}


Status JobManager::queue_full(std::size_t queued) const {
  return Status::error(Code::resource_exhausted,
                       "the job queue is full (" + std::to_string(queued) + " queued, --queue-capacity " +
                           std::to_string(options_.queue_capacity) + (shared_ ? ", counted over every replica" : "") +
                           "); retry later");
}

void JobManager::bump(Record& rec) {
  if (!rec.in_sweeps.empty() && terminal(rec.job.state()))
    for (Record::SweepRowRef& ref : rec.in_sweeps) {
      if (ref.counted) continue;  // a finished job stays finished on one server's store
      ref.counted = true;
      auto t = sweep_tally_.find(ref.sweep_id);
      if (t != sweep_tally_.end() && ++t->second.finished == t->second.rows) sweeps_to_store_.push_back(ref.sweep_id);
    }
  ++rec.version;
  rec.changed.notify_all();
  if (change_hook_) change_hook_(rec.job.job_id());
}

void JobManager::set_change_hook(std::function<void(const std::string&)> hook) {
  std::lock_guard<std::mutex> lock(mu_);
  change_hook_ = std::move(hook);
}

// ---------------------------------------------------------------- cancel

Status JobManager::cancel(const std::string& job_id, v1::Job& job) {
  std::shared_ptr<Record> rec;
  bool persist_now = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    rec = find(job_id);
    if (!rec && !shared_) return Status::error(Code::not_found, "no job " + quoted(job_id));
    if (rec && rec->job.state() == v1::JOB_STATE_QUEUED) {
      queue_.erase(std::remove(queue_.begin(), queue_.end(), rec), queue_.end());
      rec->job.set_state(v1::JOB_STATE_CANCELLED);
      rec->job.set_error("cancelled by request before it started");
      rec->job.mutable_summary()->set_end_reason(v1::END_REASON_CANCELLED);
      *rec->job.mutable_finished_at() = now_timestamp();
      bump(*rec);
      persist_now = true;
    } else if (rec && rec->job.state() == v1::JOB_STATE_RUNNING) {
      rec->cancel_requested = true;
      rec->cancel = true;  // the worker ends it within one control period
    }
    if (rec) job = rec->job;
  }
  if (rec && shared_ && job.state() == v1::JOB_STATE_RUNNING) {
    // Also in the database: should this replica lose the job meanwhile, the
    // cancel still holds wherever it runs next.
    v1::Job ignored;
    shared_->cancel(job_id, ignored);
  }
  if (!rec) {
    // Not running here. Queued: cancelled in the database at once; running
    // at another replica: flagged there, and that replica stops it at its
    // next lease renewal (within a second).
    switch (shared_->cancel(job_id, job)) {
      case SharedQueue::Cancel::not_found:
        return Status::error(Code::not_found, "no job " + quoted(job_id));
      case SharedQueue::Cancel::failed:
        return Status::error(Code::unavailable, "the job store cannot be reached: " + store_.last_error());
      case SharedQueue::Cancel::cancelled:
        if (listener_) listener_->on_job(job);
        return {};
      case SharedQueue::Cancel::requested:
      case SharedQueue::Cancel::finished:
        return {};
    }
  }
  if (persist_now) {
    persist(rec->seq, job, nullptr, nullptr, nullptr, false);
    if (listener_) listener_->on_job(job);
  }
  return {};
}

// ---------------------------------------------------------------- workers

std::deque<std::shared_ptr<JobManager::Record>>::iterator JobManager::next_job() {
  const bool paced_full = running_paced_ >= static_cast<std::size_t>(options_.max_paced_workers);
  const bool suspects_full = running_suspects_ >= 1;
  for (auto it = queue_.begin(); it != queue_.end(); ++it)
    if ((!paced_full || !paced((*it)->scenario)) && (!suspects_full || (*it)->job.interrupted_runs() == 0))
      return it;
  return queue_.end();
}

void JobManager::worker_loop(int slot) {
  while (true) {
    std::shared_ptr<Record> rec;
    v1::Job snapshot;
    {
      std::unique_lock<std::mutex> lock(mu_);
      work_.wait(lock, [&] { return stopping_ || (!draining_ && next_job() != queue_.end()); });
      if (stopping_) return;
      const auto it = next_job();
      rec = *it;
      queue_.erase(it);
      if (paced(rec->scenario)) {
        ++running_paced_;
        rec->paced_slot = true;
      }
      if (rec->job.interrupted_runs() > 0) {
        ++running_suspects_;
        rec->suspect_slot = true;
      }
      rec->job.set_state(v1::JOB_STATE_RUNNING);
      *rec->job.mutable_started_at() = now_timestamp();
      ++running_;
      bump(*rec);
      snapshot = rec->job;
    }
    // Lazy: it rides with the next commit (or the job's end replaces it);
    // the mark says at once that it runs, should it take the server down.
    marks_.mark(slot, snapshot.job_id());
    persist(rec->seq, snapshot, nullptr, nullptr, nullptr, false, nullptr, JobStore::Guard(), StoreWrite::Timing::lazy);
    if (listener_) listener_->on_job(snapshot);
    if (log().enabled(LogLevel::debug)) log().debug("job " + snapshot.job_id() + " running");
    run(rec);  // leaves running_ (and running_paced_) decremented
    marks_.clear(slot);
    changed_.notify_all();
    work_.notify_all();  // a paced job's worker is free for the next paced one
  }
}

void JobManager::run(const std::shared_ptr<Record>& rec) {
  bool timed_out = false;
  core::Scenario scenario;
  const std::vector<schema::Issue> issues = schema::to_core(rec->scenario, scenario);
  auto result = std::make_shared<v1::Result>();
  if (issues.empty()) {
    const std::string id = rec->job.job_id();
    JobObserver observer(
        rec->cancel, scenario.simulation.duration, rec->scenario.stream().realtime_factor(),
        [&](double progress, double t) {
          v1::Job snapshot;
          {
            std::lock_guard<std::mutex> lock(mu_);
            rec->job.set_progress(progress);
            rec->job.set_sim_time(t);
            bump(*rec);
            snapshot = rec->job;
          }
          if (listener_) listener_->on_job(snapshot);
        },
        listener_ ? std::function<void(const core::Sample&, std::int64_t, double)>(
                        [&](const core::Sample& s, std::int64_t seq, double p) {
                          listener_->on_sample(id, rec->scenario, seq, s, p);
                        })
                  : nullptr,
        [&](const core::ImpactEvent& ev) {
          v1::ImpactEvent pe;
          schema::to_proto(ev, pe);
          {
            std::lock_guard<std::mutex> lock(mu_);
            rec->impacts.push_back(pe);
            bump(*rec);
          }
          if (listener_) listener_->on_impact(id, ev);
        });
    if (options_.max_job_seconds > 0) observer.set_time_limit(std::chrono::duration<double>(options_.max_job_seconds));
    core::Simulator sim(scenario);
    while (sim.step(&observer)) observer.after_period(sim);
    timed_out = observer.timed_out();
    // Samples column by column: one message, not one per sample.
    const core::Result finished = sim.take_result();
    schema::to_proto(finished, scenario.name, *result, /*include_samples=*/false);
    schema::to_columns(finished.samples, 1, *result->mutable_columns());
    if (timed_out) {
      // Stopped as a cancellation is, and failed: the partial result stays.
      v1::Summary* sum = result->mutable_summary();
      sum->set_end_reason(v1::END_REASON_FAILED);
      v1::Failure* f = sum->mutable_failure();
      f->set_kind(v1::FAILURE_KIND_TIME_LIMIT);
      f->set_quantity("wall time");
      f->set_step(sum->steps());
      f->set_time(sum->end_time());
      f->set_message("time limit: the job ran for more than " + core::fmt(options_.max_job_seconds) +
                     " s of wall time (--max-job-seconds); stopped at t = " + core::fmt(sum->end_time()) +
                     " s of simulated time, after " + std::to_string(sum->steps()) + " control periods");
    }
  } else {
    // Validated at submission; only a store from another version gets here.
    result->mutable_summary()->set_end_reason(v1::END_REASON_FAILED);
    result->mutable_summary()->mutable_failure()->set_message(schema::format_issues(issues));
  }

  // The end is made known (to readers, watchers, the listener) only once it
  // and the result are durable: until the store has them the job reads
  // RUNNING, so a crash in between re-runs a job nobody saw finish.
  v1::Job snapshot;
  {
    std::lock_guard<std::mutex> lock(mu_);
    snapshot = rec->job;
  }
  {
    v1::Job& job = snapshot;
    const v1::Summary& summary = result->summary();
    *job.mutable_summary() = summary;
    job.set_sim_time(summary.end_time());
    if (summary.end_reason() == v1::END_REASON_CANCELLED) {
      job.set_state(v1::JOB_STATE_CANCELLED);
      job.set_error(draining_ ? "cancelled: the server shut down" : "cancelled by request");
      job.set_cancelled_by_shutdown(draining_.load());
    } else if (summary.end_reason() == v1::END_REASON_FAILED) {
      job.set_state(v1::JOB_STATE_FAILED);
      job.set_error(summary.failure().message());
    } else {
      job.set_state(v1::JOB_STATE_SUCCEEDED);
      job.set_progress(1.0);
    }
    *job.mutable_finished_at() = now_timestamp();
  }
  const bool was_paced = rec->paced_slot, was_suspect = rec->suspect_slot;
  rec->ending = true;  // a lease round from here on takes it for ending, not lost
  // Its map entries, unless a newer claim of the same job took them (mu_ held).
  auto forget = [this, rec] {
    if (auto it = by_seq_.find(rec->seq); it != by_seq_.end() && it->second == rec) by_seq_.erase(it);
    if (auto it = by_id_.find(rec->job.job_id()); it != by_id_.end() && it->second == rec) by_id_.erase(it);
  };
  // No longer running here: its counts, and its paced or lost-runs slot (mu_ held).
  auto stop_counting = [this, was_paced, was_suspect] {
    --running_;
    if (was_paced) --running_paced_;
    if (was_suspect) --running_suspects_;
    changed_.notify_all();  // drain() waits for running_ to reach 0
  };
  if (shared_ && draining_ && snapshot.state() == v1::JOB_STATE_CANCELLED && !rec->cancel_requested) {
    // A replica shutting down gives the job back to the queue (drain() does,
    // once every worker is done), for another replica to run from the start.
    std::lock_guard<std::mutex> lock(mu_);
    stop_counting();
    forget();
    release_scenario(*rec);
    bump(*rec);
    return;
  }
  persist(
      rec->seq, snapshot, nullptr, result, nullptr, false,
      [this, rec, snapshot, result, forget, stop_counting](bool committed) {
        if (shared_ && !committed) {
          // Not durable, so not reported: in the database the job is still
          // this claim's, and the next lease round gives it back to the
          // queue (review: left to expire, it counted as a lost run, as if
          // this replica had died). The writer logged why.
          // A job whose end is refused time after time (a result the
          // database cannot take within its statement timeout) is not run
          // for ever (review): at the max_refused_ends-th refusal here, its
          // end is written without its result, FAILED.
          bool give_up = false;
          {
            std::lock_guard<std::mutex> lock(mu_);
            give_up = ++refused_ends_[snapshot.job_id()] >= options_.max_refused_ends;
            if (give_up) refused_ends_.erase(snapshot.job_id());
            else give_back_.push_back(rec->claim);
            forget();
            release_scenario(*rec);
            stop_counting();
            bump(*rec);
          }
          work_.notify_all();
          if (give_up) {
            fail_unstorable(rec->seq, rec->claim, snapshot);
            return;
          }
          log().warn("job " + snapshot.job_id() + ": its end could not be written; it is not reported, and runs again");
          return;
        }
        if (!committed)  // one server's store (a full disk): reported from memory all the same
          log().warn("job " + snapshot.job_id() + " " + state_name(snapshot.state()) +
                     ", but its end could not be written to the store: its result is held in memory only, and "
                     "after a restart the job runs again (or, with --on-restart fail, is failed as interrupted)");
        {
          std::lock_guard<std::mutex> lock(mu_);
          rec->job = snapshot;
          rec->result = result;
          bump(*rec);
          if (shared_) {
            forget();  // its end is in the database, where every replica reads it
            refused_ends_.erase(snapshot.job_id());
          }
          // In the same critical section as the terminal state: whoever sees
          // the job finished sees it no longer counted as running.
          stop_counting();
        }
        work_.notify_all();  // a paced job's worker share is free again
        if (listener_) listener_->on_job(snapshot);
        if (log().enabled(LogLevel::debug))
          log().debug("job " + snapshot.job_id() + " " + state_name(snapshot.state()) +
                      (snapshot.error().empty() ? "" : ": " + snapshot.error()));
      },
      {rec->claim, false},
      // A sweep's points are read in pages (GetSweep): their ends share
      // commits. A job of its own is committed, and reported, at once. A
      // shared store's writes stay as they are (its claims, its replicas).
      // Until the commit the job counts as running (and a paced point keeps
      // its paced slot): at most kLazyDelay more while the writer is free.
      // A point that ends with the queue empty is committed at once: no
      // other end but the few still running would share its commit, and
      // the sweep's reader is waiting for it (the sweep's last rows).
      shared_ || snapshot.sweep_id().empty() || queued() == 0 ? StoreWrite::Timing::now
                                                              : StoreWrite::Timing::deferred);
}

// ---------------------------------------------------------------- the store

bool JobManager::persist(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario,
                         std::shared_ptr<const v1::Result> result, const v1::Sweep* sweep,
                         bool wait, std::function<void(bool)> after_write, JobStore::Guard guard,
                         StoreWrite::Timing timing) {
  auto w = std::make_shared<StoreWrite>();
  w->timing = scenario == nullptr && !wait ? timing : StoreWrite::Timing::now;
  w->after_write = std::move(after_write);
  w->guard = guard;
  w->seq = seq;
  w->job = job;
  if (scenario) w->scenario = *scenario;
  w->result = std::move(result);
  if (sweep) w->sweep = *sweep;
  if (w->result || terminal(job.state())) {
    std::shared_ptr<Record> rec;
    {
      std::lock_guard<std::mutex> lock(mu_);
      rec = find(job.job_id());
    }
    const bool has_result = w->result != nullptr;
    // Serialized here, on the caller's thread: the store has one writer.
    if (has_result) w->result_bytes = w->result->SerializeAsString();
    const std::size_t result_bytes = w->result_bytes.size();
    const bool finished = terminal(job.state());
    if (rec)
      w->after_commit = [this, rec, has_result, finished, result_bytes] {
        if (finished) {
          std::lock_guard<std::mutex> lock(mu_);
          release_scenario(*rec);
          note_ended(rec);
          if (has_result && !shared_ && by_id_.count(rec->job.job_id())) {
            retained_bytes_ += result_bytes - rec->stored_bytes;
            rec->stored_bytes = result_bytes;
          }
        }
        // After stored_bytes: a reader that finds no copy in memory then
        // knows that the store has one (JobManager::result).
        if (has_result && !shared_) cache_result(rec);
        // Retention once the batch's writes are all done (StoreWriter's
        // after_batch): a shared store's runs once a minute (janitor_loop).
        if (finished && !shared_) retention_due_ = true;
      };
  }
  if (!wait) {
    writer_.post(w);
    return true;
  }
  return writer_.queue(w).get();
}

void JobManager::release_scenario(Record& rec) {
  if (rec.scenario_in_store_only) return;
  rec.scenario = v1::Scenario();  // frees it (Clear() would keep the capacity)
  rec.scenario_in_store_only = true;
  --scenarios_in_memory_;
}

void JobManager::cache_result(const std::shared_ptr<Record>& rec) {
  // Persisted: the most recent results stay in memory, older ones are read
  // back from the store when asked for. A sweep point's result with its
  // samples is not kept: the sweep's client reads summaries (GetSweep), and
  // a sweep of full results would push every other result out of the cache
  // and, on a VM where new memory is dear, fault in fresh pages for each
  // point (docs/benchmarks.md) where its memory could be reused.
  std::lock_guard<std::mutex> lock(mu_);
  if (!rec->result) return;
  const std::size_t bytes = rec->result->ByteSizeLong();
  if (!rec->job.sweep_id().empty() && bytes > kMaxCachedSweepResult) {
    rec->result.reset();
    return;
  }
  // Its memory, which a summary's result takes twice its bytes of (2.7 KB
  // against 1.4 serialized; the bound counted serialized bytes before
  // 2026-12-25). 0.6 us for such a result.
  rec->cached_bytes = rec->result->SpaceUsedLong();
  cached_bytes_ += rec->cached_bytes;
  cached_.push_back(rec);
  rec->in_cache = true;
  while (!cached_.empty() && cached_bytes_ > options_.result_cache_bytes) {
    cached_bytes_ -= cached_.front()->cached_bytes;
    cached_.front()->in_cache = false;  // retention need not look for it
    cached_.front()->result.reset();
    cached_.pop_front();
  }
}

// ---------------------------------------------------------------- shutdown

void JobManager::drain(std::chrono::milliseconds grace) {
  draining_ = true;  // workers take no new job from here on
  const auto deadline = std::chrono::steady_clock::now() + grace;
  std::vector<v1::Job> cancelled;
  std::vector<std::int64_t> seqs;
  {
    std::unique_lock<std::mutex> lock(mu_);
    // Only jobs already running get the grace period.
    for (auto& rec : queue_) {
      rec->job.set_state(v1::JOB_STATE_CANCELLED);
      rec->job.set_error("cancelled: the server shut down before it started");
      rec->job.set_cancelled_by_shutdown(true);
      rec->job.mutable_summary()->set_end_reason(v1::END_REASON_CANCELLED);
      *rec->job.mutable_finished_at() = now_timestamp();
      bump(*rec);
      cancelled.push_back(rec->job);
      seqs.push_back(rec->seq);
    }
    queue_.clear();
  }
  for (std::size_t i = 0; i < cancelled.size(); ++i) {
    persist(seqs[i], cancelled[i], nullptr, nullptr, nullptr, false);
    if (listener_) listener_->on_job(cancelled[i]);
  }
  if (!cancelled.empty())
    log().info("draining: " + std::to_string(cancelled.size()) + " queued job(s) cancelled");
  std::size_t overran = 0;
  {
    std::unique_lock<std::mutex> lock(mu_);
    changed_.wait_until(lock, deadline, [&] { return running_ == 0; });
    for (auto& [id, rec] : by_id_)
      if (rec->job.state() == v1::JOB_STATE_RUNNING) {
        rec->cancel = true;
        ++overran;
      }
    changed_.wait(lock, [&] { return running_ == 0; });
    stopping_ = true;
  }
  janitor_wake_.notify_all();
  if (janitor_.joinable()) janitor_.join();
  if (overran > 0)
    log().warn(std::to_string(overran) + " running job(s) did not finish within the grace period: cancelled");
  work_.notify_all();
  for (auto& t : workers_) t.join();
  workers_.clear();
  // Flush: a waited write is committed after everything queued before it.
  persist(0, v1::Job(), nullptr, nullptr, nullptr, /*wait=*/true);
  if (shared_) {
    if (const int n = shared_->release_mine(); n > 0)
      log().info("draining: " + std::to_string(n) + " running job(s) given back to the queue for another replica");
  }
}

}  // namespace impactsim::server
