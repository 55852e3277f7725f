// What the job manager's tests share (job_manager_test,
// job_manager_shared_test): stores, scenarios, bounded waits for a state.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "job_manager.hpp"

namespace impactsim::server::manager_testing {

using namespace std::chrono_literals;

inline constexpr auto kPatience = 60s;  // bound on every wait for a state; never a timing assertion

inline std::unique_ptr<JobStore> open_store(const std::string& path) {
  std::string error;
  auto store = JobStore::open(path, error);
  EXPECT_NE(store, nullptr) << error;
  return store;
}

inline v1::Scenario paper_proto(core::Preset preset) {
  return schema::to_proto(core::paper_scenario(preset));
}

// Runs until cancelled: no wall (so no impact and baseline, whose impact term
// is off) and 500 s of simulated time at 1 kHz. Thinned samples keep a
// partial result small.
inline v1::Scenario long_proto() {
  v1::Scenario s = paper_proto(core::Preset::baseline);
  s.set_name("long");
  s.clear_walls();
  s.mutable_simulation()->set_duration(500.0);
  s.mutable_simulation()->set_sample_every(100);
  return s;
}

inline core::Result simulate_proto(const v1::Scenario& proto) {
  core::Scenario s;
  const auto issues = schema::to_core(proto, s);
  EXPECT_TRUE(issues.empty()) << schema::format_issues(issues);
  return core::simulate(s);
}

inline bool terminal(v1::JobState s) {
  return s == v1::JOB_STATE_SUCCEEDED || s == v1::JOB_STATE_FAILED || s == v1::JOB_STATE_CANCELLED;
}

// Polls get() until `done` holds or kPatience passes; returns the last job seen.
inline v1::Job wait_until(const JobManager& m, const std::string& id,
                   const std::function<bool(const v1::Job&)>& done) {
  v1::Job job;
  const auto deadline = std::chrono::steady_clock::now() + kPatience;
  while (true) {
    const Status st = m.get(id, job);
    if (!st.ok()) {
      ADD_FAILURE() << "get(" << id << "): " << st.message;
      return job;
    }
    if (done(job) || std::chrono::steady_clock::now() > deadline) return job;
    std::this_thread::sleep_for(2ms);
  }
}

inline v1::Job wait_terminal(const JobManager& m, const std::string& id) {
  return wait_until(m, id, [](const v1::Job& j) { return terminal(j.state()); });
}

// Running and past its first progress update, so some samples exist.
inline v1::Job wait_running_with_progress(const JobManager& m, const std::string& id) {
  return wait_until(m, id, [](const v1::Job& j) {
    return terminal(j.state()) || (j.state() == v1::JOB_STATE_RUNNING && j.sim_time() > 0.0);
  });
}

inline v1::Job wait_running(const JobManager& m, const std::string& id) {
  return wait_until(m, id, [](const v1::Job& j) { return j.state() != v1::JOB_STATE_QUEUED; });
}

inline JobManagerOptions options(int workers, std::size_t queue_capacity = 1000) {
  JobManagerOptions o;
  o.workers = workers;
  o.queue_capacity = queue_capacity;
  return o;
}

}  // namespace impactsim::server::manager_testing
