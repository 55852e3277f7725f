// What the job store's tests share (job_store_test, sqlite_store_test,
// pg_store_test, pg_queue_test): opening a store, jobs, results and sweeps
// to write, and the test binary's one PostgreSQL server.
#pragma once

#include <gtest/gtest.h>
#include <google/protobuf/util/time_util.h>

#include <memory>
#include <string>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "job_store.hpp"
#include "support/postgres.hpp"

namespace impactsim::server::store_testing {

inline std::unique_ptr<JobStore> open_ok(const std::string& spec) {
  std::string error;
  auto store = JobStore::open(spec, error);
  EXPECT_NE(store, nullptr) << error;
  EXPECT_TRUE(store == nullptr || error.empty()) << error;
  return store;
}

inline v1::Scenario paper_proto(core::Preset preset) {
  return schema::to_proto(core::paper_scenario(preset));
}

inline v1::Job make_job(const std::string& id, v1::JobState state, const std::string& key = "") {
  v1::Job job;
  job.set_job_id(id);
  job.set_state(state);
  job.set_scenario_name("paper");
  job.set_idempotency_key(key);
  *job.mutable_submitted_at() = google::protobuf::util::TimeUtil::SecondsToTimestamp(1700000000);
  return job;
}

// A real result: the paper's baseline run, samples included.
inline v1::Result paper_result() {
  const core::Scenario s = core::paper_scenario(core::Preset::baseline);
  v1::Result r;
  schema::to_proto(core::simulate(s), s.name, r);
  return r;
}

inline v1::Sweep make_sweep(const std::string& id, int rows) {
  v1::Sweep s;
  s.set_sweep_id(id);
  s.add_axis_paths("simulation.dt");
  for (int i = 0; i < rows; ++i) {
    v1::SweepRow* row = s.add_rows();
    row->add_values(std::to_string(i));
    row->set_job_id(id + "-job" + std::to_string(i));
  }
  s.set_total(rows);
  return s;
}

inline bool is_hex_id(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  return true;
}

// The same, as a bare job (no submission time, no name).
inline v1::Job job(const std::string& id, v1::JobState state) {
  v1::Job j;
  j.set_job_id(id);
  j.set_state(state);
  return j;
}

// One PostgreSQL server for the whole test binary, started on first use; a
// database per test (PostgresServer::fresh_database).
inline impactsim::testing::PostgresServer& postgres() {
  static std::string error;
  static std::unique_ptr<impactsim::testing::PostgresServer> server =
      impactsim::testing::PostgresServer::start(error);
  if (!server) ADD_FAILURE() << error;
  return *server;
}

}  // namespace impactsim::server::store_testing
