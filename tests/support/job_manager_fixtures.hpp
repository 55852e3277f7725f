// What the job manager's tests share (job_manager_test,
// job_manager_shared_test): stores, scenarios, bounded waits for a state.
#pragma once

#include <google/protobuf/util/time_util.h>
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
#include "support/temp_dir.hpp"

namespace impactsim::server::manager_testing {

using impactsim::testing::TempDir;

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
// is off) and 500 s of simulated time at 10 kHz, 5 million control periods:
// seconds of CPU even on a fast build (at 1 kHz the step loop of
// 2026-12-22 ran it in 0.2 s, which a test's 0.2 s wall-time limit could
// miss). Thinned samples keep a partial result small.
inline v1::Scenario long_proto() {
  v1::Scenario s = paper_proto(core::Preset::baseline);
  s.set_name("long");
  s.clear_walls();
  s.mutable_simulation()->set_duration(500.0);
  s.mutable_simulation()->set_dt(1e-4);
  s.mutable_simulation()->set_sample_every(1000);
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


// What a rejection says (job_manager_test, job_manager_sweeps_test, ...).
inline bool has_issue(const Status& st, const std::string& path_fragment,
               const std::string& message_fragment = "") {
  for (const auto& i : st.issues)
    if (i.path.find(path_fragment) != std::string::npos &&
        i.message.find(message_fragment) != std::string::npos)
      return true;
  return false;
}

inline std::string dump(const Status& st) {
  std::string s = st.message + "\n";
  for (const auto& i : st.issues) s += "  " + i.path + ": " + i.message + "\n";
  return s;
}

// A result carries its samples either as Sample messages or column by
// column (the server's stored form); these read either.
inline int sample_rows(const v1::Result& r) { return r.samples_size() + r.columns().t_size(); }
inline double last_sample_time(const v1::Result& r) {
  if (r.columns().t_size() > 0) return r.columns().t(r.columns().t_size() - 1);
  return r.samples(r.samples_size() - 1).t();
}

// A manager on an in-memory store, started.
class JobManagerTest : public ::testing::Test {
 protected:
  void start(JobManagerOptions o) {
    store_ = open_store(":memory:");
    ASSERT_NE(store_, nullptr);
    manager_ = std::make_unique<JobManager>(*store_, o);
    manager_->start();
  }
  void TearDown() override {
    manager_.reset();  // cancels whatever still runs
    store_.reset();
  }
  JobManager& m() { return *manager_; }

  std::unique_ptr<JobStore> store_;
  std::unique_ptr<JobManager> manager_;
};

// A job as the manager writes it, for seeding a store directly.
inline v1::Job stored_job(const std::string& id, v1::JobState state, const v1::Scenario& scenario) {
  core::Scenario converted;
  EXPECT_TRUE(schema::to_core(scenario, converted).empty());
  v1::Job job;
  job.set_job_id(id);
  job.set_state(state);
  job.set_scenario_hash(scenario_hash(converted));
  job.set_scenario_name(converted.name);
  *job.mutable_submitted_at() = google::protobuf::util::TimeUtil::GetCurrentTime();
  if (state == v1::JOB_STATE_RUNNING) {
    *job.mutable_started_at() = job.submitted_at();
    job.set_progress(0.25);
    job.set_sim_time(0.3);
  }
  return job;
}

// A file store holding one RUNNING and one QUEUED job, as a server that died leaves it.
class RestartTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(tmp_.ok());
    path_ = tmp_.file("jobs.db");
    auto store = open_store(path_);
    ASSERT_NE(store, nullptr);
    sid_ = store->server_id();
    running_id_ = sid_ + "-00000001";
    queued_id_ = sid_ + "-00000002";
    const v1::Scenario a = paper_proto(core::Preset::baseline);
    const v1::Scenario b = paper_proto(core::Preset::proposed);
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, stored_job(running_id_, v1::JOB_STATE_RUNNING, a), &a));
    ASSERT_TRUE(tx.put_job(2, stored_job(queued_id_, v1::JOB_STATE_QUEUED, b), &b));
    ASSERT_TRUE(tx.commit());
  }

  TempDir tmp_;
  std::string path_, sid_, running_id_, queued_id_;
};

// The paper's scenario with the null-space terms left to the preset.
inline v1::Scenario preset_driven_paper() {
  v1::Scenario s = paper_proto(core::Preset::proposed);
  s.mutable_controller()->set_torque_term(v1::TERM_MODE_UNSPECIFIED);
  s.mutable_controller()->set_impact_term(v1::TERM_MODE_UNSPECIFIED);
  return s;
}

inline v1::SubmitSweepRequest dt_by_preset_sweep() {
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = preset_driven_paper();
  v1::SweepAxis* dt = req.add_axes();
  dt->set_path("simulation.dt");
  dt->add_values("0.0005");
  dt->add_values("0.001");
  v1::SweepAxis* preset = req.add_axes();
  preset->set_path("controller.preset");
  preset->add_values("baseline");
  preset->add_values("proposed");
  return req;
}

// A sweep of `scenario` over one axis: count values from start to stop.
inline v1::SubmitSweepRequest range_sweep(const v1::Scenario& scenario, const std::string& path, double start,
                                          double stop, int count) {
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = scenario;
  v1::SweepAxis* axis = req.add_axes();
  axis->set_path(path);
  axis->set_start(start);
  axis->set_stop(stop);
  axis->set_count(count);
  return req;
}

// The sweep as it stands once every point has finished (or after kPatience).
inline v1::Sweep wait_sweep(const JobManager& m, v1::Sweep sweep) {
  const auto deadline = std::chrono::steady_clock::now() + kPatience;
  while (sweep.finished() < sweep.total() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    if (!m.get_sweep(sweep.sweep_id(), sweep).ok()) break;
  }
  return sweep;
}

}  // namespace impactsim::server::manager_testing
