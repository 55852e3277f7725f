// The job manager on a shared store (JobStore::queue(): PostgreSQL,
// replicas): submissions queued in the database, workers that claim from
// it, the lease round, and reads and watches of jobs other replicas run.
// The rest of the state machine is job_manager.cpp's.
#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <cstdio>
#include <functional>

#include "impactsim/core/number_format.hpp"
#include "job_manager.hpp"
#include "job_record.hpp"
#include "timestamp.hpp"

namespace impactsim::server {

using google::protobuf::util::TimeUtil;
using namespace job_detail;

// A replica queues in the database: the row is the job, and any replica's
// worker claims it. Nothing is kept in memory until a worker here claims it.
Status JobManager::enqueue_shared(v1::Scenario scenario, const std::string& name,
                                  const std::string& hash, const std::string& key, bool wait,
                                  const std::string& sweep_id, v1::Job& job) {
  // The same key at any replica is the same job.
  auto same_key = [&](const StoredJob& j) -> Status {
    if (Status st = same_scenario_for_key(key, j.job, hash); !st.ok()) return st;
    job = j.job;
    return {};
  };
  if (!key.empty())
    if (std::optional<StoredJob> j = shared_->find_by_key(key)) return same_key(*j);
  // --queue-capacity bounds the database's queue, every replica's jobs (a
  // sweep's points were counted once, as a whole, by submit_sweep()).
  // Replicas that submit at once may overshoot it by what they submit
  // meanwhile: it bounds the queue's growth, not its exact size.
  if (sweep_id.empty()) {
    const std::int64_t queued = shared_->queued_count();
    if (queued < 0) return Status::error(Code::unavailable, "the job store cannot be read: " + store_.last_error());
    if (static_cast<std::size_t>(queued) >= options_.queue_capacity)
      return queue_full(static_cast<std::size_t>(queued));
  }
  // A database that fails mid-submit (gone, or a statement past its
  // timeout) is UNAVAILABLE, worth a retry (with the same idempotency key,
  // never two jobs), not INTERNAL.
  const std::int64_t seq = shared_->next_job_seq();
  if (seq <= 0)
    return Status::error(Code::unavailable, "the job store could not be read: " + store_.last_error());
  char id[64];
  std::snprintf(id, sizeof id, "%s-%08lld", store_.server_id().c_str(), static_cast<long long>(seq));
  v1::Job fresh;
  fresh.set_job_id(id);
  fresh.set_state(v1::JOB_STATE_QUEUED);
  *fresh.mutable_submitted_at() = now_timestamp();
  fresh.set_scenario_hash(hash);
  fresh.set_scenario_name(name);
  fresh.set_idempotency_key(key);
  fresh.set_sweep_id(sweep_id);
  auto w = std::make_shared<StoreWrite>();
  w->seq = seq;
  w->job = fresh;
  w->scenario = std::move(scenario);
  if (!wait) {
    writer_.post(w);
  } else if (!writer_.queue(w).get()) {
    // Another replica took the key meanwhile: that job is this one.
    if (!key.empty())
      if (std::optional<StoredJob> j = shared_->find_by_key(key)) return same_key(*j);
    return Status::error(Code::unavailable, "the job store could not be written: " + store_.last_error());
  }
  job = fresh;
  if (listener_) listener_->on_job(fresh);
  if (log().enabled(LogLevel::debug)) log().debug("job " + fresh.job_id() + " queued (shared)");
  return {};
}

Status JobManager::shared_get(const std::string& job_id, StoredJob& out) const {
  std::optional<StoredJob> j = shared_->get_job(job_id);
  if (!j) {
    if (store_.unreachable())
      return Status::error(Code::unavailable, "the job store cannot be reached: " + store_.last_error());
    return Status::error(Code::not_found, "no job " + quoted(job_id));
  }
  if (j->damaged) return Status::error(Code::data_loss, damaged_message(job_id));
  out = std::move(*j);
  return {};
}

void JobManager::on_shared_change(const std::vector<SharedQueue::Change>& changes) {
  bool work = changes.empty();
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (changes.empty()) {
      ++all_gen_;
      for (auto& [id, w] : watched_) w.changed.notify_all();
      if (change_hook_) change_hook_("");
    }
    for (const SharedQueue::Change& c : changes) {
      if (c.state == v1::JOB_STATE_QUEUED) work = true;
      if (auto it = watched_.find(c.job_id); it != watched_.end()) {
        ++it->second.gen;
        it->second.changed.notify_all();  // that job's watchers only
        if (change_hook_) change_hook_(c.job_id);
      }
    }
    if (work) ++work_gen_;
  }
  if (work) work_.notify_all();
}

void JobManager::shared_worker_loop() {
  while (true) {
    bool paced_ok, suspect_ok;
    std::uint64_t gen;
    {
      std::unique_lock<std::mutex> lock(mu_);
      if (stopping_) return;
      if (draining_) {
        work_.wait(lock, [&] { return stopping_; });
        return;
      }
      // A paced slot is reserved before the claim, so that workers claiming
      // at once stay within --max-paced-workers.
      paced_ok = running_paced_ < static_cast<std::size_t>(options_.max_paced_workers);
      if (paced_ok) ++running_paced_;
      // So is the one slot of jobs with lost runs.
      suspect_ok = running_suspects_ == 0;
      if (suspect_ok) ++running_suspects_;
      gen = work_gen_;
    }
    std::optional<StoredJob> claimed = shared_->claim(paced_ok, options_.lease_seconds, suspect_ok);
    // A slot is kept only by a job of its kind claimed with it.
    const bool slot = paced_ok && claimed && !claimed->damaged && paced(claimed->scenario);
    const bool suspect_slot = suspect_ok && claimed && !claimed->damaged && claimed->job.interrupted_runs() > 0;
    if ((paced_ok && !slot) || (suspect_ok && !suspect_slot)) {
      std::lock_guard<std::mutex> lock(mu_);
      if (paced_ok && !slot) --running_paced_;  // the reservation was not needed
      if (suspect_ok && !suspect_slot) --running_suspects_;
    }
    if (!claimed) {
      // Nothing to claim: until a replica queues or changes a job (the
      // store's listener), or a second passes (a missed notification, the
      // store away).
      // Also when a paced slot this claim lacked is free again: the queue may
      // hold only paced jobs.
      std::unique_lock<std::mutex> lock(mu_);
      work_.wait_for(lock, std::chrono::seconds(1), [&] {
        return stopping_ || draining_ || work_gen_ != gen ||
               (!paced_ok && running_paced_ < static_cast<std::size_t>(options_.max_paced_workers)) ||
               (!suspect_ok && running_suspects_ == 0);
      });
      continue;
    }
    if (claimed->damaged) {
      // Its row does not parse: it ends FAILED, saying so (the scenario's
      // bytes stay in the row), rather than going round the replicas.
      v1::Job failed;
      failed.set_job_id(claimed->job.job_id());
      failed.set_state(v1::JOB_STATE_FAILED);
      failed.set_error(damaged_message(failed.job_id()));
      failed.mutable_summary()->set_end_reason(v1::END_REASON_FAILED);
      *failed.mutable_finished_at() = now_timestamp();
      log().error(failed.error() + "; not run");
      persist(claimed->seq, failed, nullptr, nullptr, nullptr, false, nullptr, {claimed->claim, false});
      continue;
    }
    auto rec = std::make_shared<Record>();
    rec->seq = claimed->seq;
    rec->job = std::move(claimed->job);
    rec->scenario = std::move(claimed->scenario);
    rec->claim = claimed->claim;
    rec->paced_slot = slot;
    rec->suspect_slot = suspect_slot;
    v1::Job snapshot;
    bool give_back = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (draining_ || stopping_) {
        // Claimed as the drain began: registered now, it would never be
        // cancelled. Given back instead (below, not under mu_), not run.
        if (slot) --running_paced_;
        if (suspect_slot) --running_suspects_;
        give_back = true;
      } else {
        ++scenarios_in_memory_;
        rec->job.set_state(v1::JOB_STATE_RUNNING);
        rec->job.set_progress(0);
        rec->job.set_sim_time(0);
        *rec->job.mutable_started_at() = now_timestamp();
        // Claimed again while an older run of it is still here (this replica
        // was cut off longer than its lease): the older run stops, and its
        // writes are refused under its lost claim.
        if (auto old = by_seq_.find(rec->seq); old != by_seq_.end()) old->second->cancel = true;
        by_id_[rec->job.job_id()] = rec;
        by_seq_[rec->seq] = rec;
        ++running_;
        bump(*rec);
        snapshot = rec->job;
      }
    }
    if (give_back) {
      shared_->give_back(claimed->claim);
      continue;
    }
    // The claim made it RUNNING in the database; its start time and
    // progress follow with the next lease round (shared_tick), or its end.
    if (listener_) listener_->on_job(snapshot);
    if (log().enabled(LogLevel::debug)) log().debug("job " + snapshot.job_id() + " claimed, running");
    run(rec);
    changed_.notify_all();
  }
}

void JobManager::shared_tick() {
  // What runs here, taken before the renewal: a job claimed meanwhile is not
  // taken for a lost one.
  std::vector<std::shared_ptr<Record>> mine;
  std::vector<std::int64_t> claims;
  {
    std::lock_guard<std::mutex> lock(mu_);
    // Results nobody here holds any more.
    for (auto it = shared_results_.begin(); it != shared_results_.end();)
      it = it->second.expired() ? shared_results_.erase(it) : std::next(it);
    // Copies of other replicas' jobs that nobody here has watched for 10 s.
    const auto now = std::chrono::steady_clock::now();
    for (auto it = watched_.begin(); it != watched_.end();)
      it = it->second.watchers == 0 && now - it->second.idle_since > std::chrono::seconds(10) ? watched_.erase(it)
                                                                                                : std::next(it);
    for (auto& [seq, rec] : by_seq_)
      if (rec->job.state() == v1::JOB_STATE_RUNNING && rec->claim > 0) {
        mine.push_back(rec);
        claims.push_back(rec->claim);
      }
    claims.insert(claims.end(), give_back_.begin(), give_back_.end());
  }
  std::optional<std::vector<SharedQueue::Held>> held = shared_->renew(options_.lease_seconds, claims);
  if (held) give_back_unwritten(*held);
  std::vector<std::pair<std::shared_ptr<Record>, v1::Job>> progress;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& rec : mine) {
      if (rec->ending || rec->job.state() != v1::JOB_STATE_RUNNING) continue;  // its end is on its way
      if (held) {
        const auto h = std::find_if(held->begin(), held->end(),
                                    [&](const SharedQueue::Held& x) { return x.claim == rec->claim; });
        if (h == held->end()) {
          // Not renewed: the lease expired (this replica was cut off for
          // longer than it) and the job went back to the queue. Stopped here;
          // its end would be refused as a late write anyway.
          if (!rec->cancel) log().warn("job " + rec->job.job_id() + ": lease lost, stopping it here");
          rec->cancel = true;
          continue;
        }
        if (h->cancel_requested && !rec->cancel) {
          rec->cancel_requested = true;
          rec->cancel = true;
        }
      }
      progress.emplace_back(rec, rec->job);
    }
  }
  // The running jobs' progress, for watchers at other replicas; a job's end
  // may overtake it, and then it is dropped without a word.
  for (const auto& [rec, job] : progress) {
    auto w = std::make_shared<StoreWrite>();
    w->seq = rec->seq;
    w->job = job;
    w->guard = {rec->claim, /*may_miss=*/true};
    writer_.post(w);
  }
  // Review: after a database outage longer than the leases, the first
  // replica back took every other replica's jobs for lost and re-ran them,
  // though their replicas were alive and renewed a moment later.
  const auto now = std::chrono::steady_clock::now();
  if (!held) renewing_since_ = now;
  if (now - renewing_since_ < std::chrono::duration<double>(options_.lease_seconds)) return;
  if (const int n = shared_->requeue_expired(options_.max_interrupted_runs); n > 0)
    log().warn(std::to_string(n) + " job(s) whose replica stopped renewing their leases (for longer than "
               "--lease-seconds while this one reached the database) went back to the queue (or ended "
               "CANCELLED, where a cancel had been asked for, or FAILED, lost --max-interrupted-runs times)");
}

void JobManager::give_back_unwritten(const std::vector<SharedQueue::Held>& held) {
  std::vector<std::int64_t> pending;
  {
    std::lock_guard<std::mutex> lock(mu_);
    pending.swap(give_back_);
  }
  std::vector<std::int64_t> again;
  for (const std::int64_t claim : pending) {
    const bool still_mine = std::any_of(held.begin(), held.end(), [&](const SharedQueue::Held& h) {
      return h.claim == claim;
    });
    if (!still_mine) continue;  // expired meanwhile, or cancelled: it is the database's now
    if (shared_->give_back(claim) == 0) again.push_back(claim);  // the store failed: next round
  }
  if (again.empty()) return;
  std::lock_guard<std::mutex> lock(mu_);
  give_back_.insert(give_back_.end(), again.begin(), again.end());
}

// A job whose end the database refused options_.max_refused_ends times at
// this replica: its end without its result, FAILED (run()'s after-write).
void JobManager::fail_unstorable(std::int64_t seq, std::int64_t claim, const v1::Job& ended) {
  v1::Job failed = ended;
  failed.set_state(v1::JOB_STATE_FAILED);
  failed.set_error("its end could not be written to the store " + std::to_string(options_.max_refused_ends) +
                   " times (last: " + store_.last_error() + "); not run again, and its result is not kept");
  v1::Summary* s = failed.mutable_summary();
  s->set_end_reason(v1::END_REASON_FAILED);
  v1::Failure* f = s->mutable_failure();
  f->set_kind(v1::FAILURE_KIND_UNSTORABLE);
  f->set_quantity("store");
  f->set_message(failed.error());
  *failed.mutable_finished_at() = now_timestamp();
  log().error("job " + failed.job_id() + ": " + failed.error());
  persist(seq, failed, nullptr, nullptr, nullptr, false, [this, claim](bool committed) {
    if (committed) return;
    std::lock_guard<std::mutex> lock(mu_);
    give_back_.push_back(claim);  // not even that: back to the queue
  }, {claim, false});
}

bool JobManager::wait_for_shared_change(std::unique_lock<std::mutex>& lock, const std::string& job_id,
                                        std::uint64_t& version, std::chrono::milliseconds timeout,
                                        v1::Job& job) const {
  // Not this replica's: read from the database when a replica says this
  // job changed (its notification), once for all of its watchers here.
  const auto until = std::chrono::steady_clock::now() + timeout;
  Watched& w = watched_[job_id];  // unordered_map: stays put while others come and go
  ++w.watchers;
  struct Unwatch {
    Watched& w;
    ~Unwatch() {  // mu_ held; the entry goes in a lease round once idle
      if (--w.watchers == 0) w.idle_since = std::chrono::steady_clock::now();
    }
  } unwatch{w};
  while (true) {
    // A copy is read again when its job changed, when the listener was
    // away, and at least every 5 s (a listener cut off without a word).
    const auto now = std::chrono::steady_clock::now();
    if (!w.copy || w.copy_gen != w.gen || w.copy_all != all_gen_ || now - w.copy_read_at > std::chrono::seconds(5)) {
      const std::uint64_t gen = w.gen, all = all_gen_, ticket = ++w.read_ticket;
      lock.unlock();
      std::optional<StoredJob> j = shared_->get_job(job_id);
      const bool away = !j && store_.unreachable();  // not under mu_: the store's lock
      lock.lock();
      if (!j) {
        if (!away) return false;
        // The store is away: no change to tell (the version stays) until
        // it is back.
        job = w.copy ? *w.copy : v1::Job();
        job.set_job_id(job_id);
        w.changed.wait_until(lock, until, [&] { return stopping_; });
        return true;
      }
      // A read that began later won: never a copy older than the one kept.
      if (ticket > w.copy_ticket) {
        w.copy = std::make_shared<const v1::Job>(std::move(j->job));
        w.copy_gen = gen;
        w.copy_all = all;
        w.copy_ticket = ticket;
        w.copy_read_at = now;
        w.copy_version = std::hash<std::string>()(w.copy->SerializeAsString()) | 1;
      }
    }
    if (w.copy_version != version || std::chrono::steady_clock::now() >= until || stopping_) {
      version = w.copy_version;
      job = *w.copy;
      return true;
    }
    w.changed.wait_until(lock, std::min(until, w.copy_read_at + std::chrono::seconds(5)),
                         [&] { return w.gen != w.copy_gen || all_gen_ != w.copy_all || stopping_; });
  }
}

Status JobManager::shared_result(const std::string& job_id, std::shared_ptr<const v1::Result>& out) const {
  // Another replica's job (or one of this replica's, finished, or whose
  // end the database has before this replica's memory): the database
  // has it, and its result once it is finished.
  {
    // Read by others here and still held: one copy for all its readers
    // (slow readers of a big result cost one copy, not one each).
    std::lock_guard<std::mutex> lock(mu_);
    if (auto it = shared_results_.find(job_id); it != shared_results_.end() && (out = it->second.lock())) return {};
  }
  StoredJob j;
  if (Status st = shared_get(job_id, j); !st.ok()) return st;
  if (!terminal(j.job.state()))
    return Status::error(Code::failed_precondition,
                         "job " + quoted(job_id) + " is " + state_name(j.job.state()) +
                             ": its result exists once it has finished (WatchJob tells when)");
  std::string damage;
  std::optional<v1::Result> stored = store_.get_result(job_id, &damage);
  if (!damage.empty())
    return Status::error(Code::data_loss, "the result of job " + quoted(job_id) + " is in the store but damaged (" +
                                              damage + "): it is lost");
  if (!stored && (j.job.state() == v1::JOB_STATE_SUCCEEDED || store_.unreachable()))
    return Status::error(Code::unavailable, "the job store cannot give the result of job " + quoted(job_id) + ": " +
                                                store_.last_error());
  auto r = std::make_shared<v1::Result>();
  if (stored) *r = std::move(*stored);
  else *r->mutable_summary() = j.job.summary();  // cancelled before it ran
  std::lock_guard<std::mutex> lock(mu_);
  std::weak_ptr<const v1::Result>& shared = shared_results_[job_id];
  out = shared.lock();  // loaded meanwhile by another reader: share that one
  if (!out) {
    out = r;
    shared = out;
  }
  return {};
}

}  // namespace impactsim::server
