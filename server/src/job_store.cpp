#include "job_store.hpp"

#include <algorithm>
#include <random>

#include "pg_store.hpp"
#include "sqlite_store.hpp"
#include "timestamp.hpp"

namespace impactsim::server {

bool JobStore::is_postgresql(const std::string& spec) {
  return spec.rfind("postgresql://", 0) == 0 || spec.rfind("postgres://", 0) == 0;
}

std::unique_ptr<JobStore> JobStore::open(const std::string& spec, std::string& error,
                                         double statement_timeout_seconds) {
  if (is_postgresql(spec)) return PgStore::open(spec, error, statement_timeout_seconds);
  // libpq's key=value form would otherwise be a SQLite file of that name:
  // a private store per replica, silently (review).
  if (spec.find('=') != std::string::npos && spec.find(' ') != std::string::npos &&
      (spec.rfind("host=", 0) == 0 || spec.find(" dbname=") != std::string::npos ||
       spec.rfind("dbname=", 0) == 0 || spec.find(" host=") != std::string::npos)) {
    error = "--store '" + spec + "' looks like a libpq key=value connection string: give a PostgreSQL store "
            "as a URI, postgresql://USER@HOST:PORT/DATABASE";
    return nullptr;
  }
  return SqliteStore::open(spec, error);
}

std::string JobStore::last_error() const {
  std::lock_guard<std::mutex> lock(error_mutex_);
  return last_error_;
}

void JobStore::set_error(std::string e) {
  std::lock_guard<std::mutex> lock(error_mutex_);
  last_error_ = std::move(e);
}

void JobStore::note_seq(std::int64_t seq) {
  std::int64_t seen = max_seq_.load();
  while (seq > seen && !max_seq_.compare_exchange_weak(seen, seq)) {
  }
}

std::string new_store_id() {
  std::random_device rd;
  std::uniform_int_distribution<int> hex(0, 15);
  std::string s;
  for (int i = 0; i < 6; ++i) s += "0123456789abcdef"[hex(rd)];
  return s;
}

bool count_interrupted_run(v1::Job& job, int max_interrupted_runs) {
  const std::uint32_t runs = job.interrupted_runs() + 1;
  job.set_interrupted_runs(runs);
  if (runs < static_cast<std::uint32_t>(std::max(1, max_interrupted_runs))) return false;
  end_interrupted(job, "interrupted: its server (or replica) stopped while it ran, " + std::to_string(runs) +
                           " time(s); a job that may take its server down is not run again "
                           "(--max-interrupted-runs " + std::to_string(max_interrupted_runs) + ")");
  return true;
}

void requeue(v1::Job& job) {
  job.set_state(v1::JOB_STATE_QUEUED);
  job.set_progress(0);
  job.set_sim_time(0);
  job.clear_started_at();
}

void end_interrupted(v1::Job& job, const std::string& error) {
  job.set_state(v1::JOB_STATE_FAILED);
  job.set_error(error);
  v1::Summary* s = job.mutable_summary();
  s->set_end_reason(v1::END_REASON_FAILED);
  s->set_scenario_name(job.scenario_name());
  v1::Failure* f = s->mutable_failure();
  f->set_kind(v1::FAILURE_KIND_INTERRUPTED);
  f->set_quantity("server");
  f->set_message(error);
  *job.mutable_finished_at() = now_timestamp();
}

}  // namespace impactsim::server
