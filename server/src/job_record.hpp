// What job_manager.cpp and job_manager_shared.cpp share: a job's record
// in memory and a few words about jobs. Private to the job manager.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "impactsim/schema/document.hpp"
#include "impactsim/v1/service.pb.h"
#include "job_manager.hpp"
#include "request_checks.hpp"

namespace impactsim::server {

namespace job_detail {

inline std::string damaged_message(const std::string& job_id) {
  return "data loss: the store's row for job " + quoted(job_id) +
         " does not parse (damaged); its state, scenario and result are lost";
}

inline bool terminal(v1::JobState s) {
  return s == v1::JOB_STATE_SUCCEEDED || s == v1::JOB_STATE_FAILED || s == v1::JOB_STATE_CANCELLED;
}

inline std::string state_name(v1::JobState s) {
  return schema::enum_short_name(*v1::JobState_descriptor()->FindValueByNumber(s));
}

inline bool paced(const v1::Scenario& s) { return s.stream().realtime_factor() > 0; }

// An idempotency key held by `holder` with another scenario than `hash`:
// FAILED_PRECONDITION naming both; ok if it is the same scenario.
inline Status same_scenario_for_key(const std::string& key, const v1::Job& holder, const std::string& hash) {
  if (holder.scenario_hash() == hash) return {};
  return Status::error(Code::failed_precondition, "idempotency key " + quoted(key) + " was used for job " +
                                                      holder.job_id() + " with a different scenario");
}

}  // namespace job_detail

struct JobManager::Record {
  std::int64_t seq = 0;
  v1::Job job;
  v1::Scenario scenario;  // as submitted; cleared once the job's end is persisted
  bool scenario_in_store_only = false;
  bool damaged = false;  // its row in the store does not parse: every read answers DATA_LOSS
  std::size_t stored_bytes = 0;  // its result's, once persisted (retention)
  // Its place among the finished jobs in the order their ends were stored
  // (JobManager::by_end_; one server's store): what retention deletes
  // first. 0: not there (unfinished, its end not durable yet, or damaged).
  std::int64_t end_order = 0;
  std::atomic<bool> cancel{false};
  std::atomic<bool> cancel_requested{false};  // by a client (not by a shutdown)
  std::int64_t claim = 0;  // the shared queue's claim it runs under (0: none)
  bool paced_slot = false;  // it holds one of --max-paced-workers' slots
  bool suspect_slot = false;  // it holds the one slot of jobs with lost runs (interrupted_runs > 0)
  std::atomic<bool> ending{false};  // its end is being written
  // The rows of recorded sweeps that are this job (one server's store):
  // where retention fills what the job said, and whether its end is
  // counted in the sweep's tally yet.
  struct SweepRowRef {
    std::string sweep_id;
    int row = 0;
    bool counted = false;
  };
  std::vector<SweepRowRef> in_sweeps;
  std::uint64_t version = 1;
  // Its own wait list: a change of this job wakes this job's watchers only.
  std::condition_variable changed;
  std::vector<v1::ImpactEvent> impacts;
  // Kept in memory until the store has it (and when the store failed), then
  // among the most recent results while they fit in --result-cache-bytes
  // (a sweep point's only up to JobManager::kMaxCachedSweepResult).
  std::shared_ptr<const v1::Result> result;
  std::size_t cached_bytes = 0;
  bool in_cache = false;  // in JobManager::cached_
  // A copy read back from the store, shared by the readers that hold it.
  std::weak_ptr<const v1::Result> loaded;
};

}  // namespace impactsim::server
