#include "remote_jobs.hpp"


#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <ctime>
#include <deque>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <thread>

#include "batch.hpp"
#include "ci.hpp"
#include "exit_codes.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "grpc/health/v1/health.grpc.pb.h"
#include "impactsim/v1/service.grpc.pb.h"
#include "report.hpp"
#include "text_out.hpp"


namespace impactsim::client {

std::string state_name(v1::JobState s) {
  return schema::enum_short_name(*v1::JobState_descriptor()->FindValueByNumber(s));
}

// A finished job's summary; a job that FAILED without running to a summary
// (e.g. the server stopped) reads as a FAILED run, never as a run without an impact.
v1::Summary summary_of(const v1::Job& job) {
  v1::Summary s = job.summary();
  if (job.state() == v1::JOB_STATE_FAILED && s.end_reason() == v1::END_REASON_UNSPECIFIED) {
    s.set_end_reason(v1::END_REASON_FAILED);
    s.mutable_failure()->set_message(job.error().empty() ? "the job failed" : job.error());
  }
  return s;
}

int job_exit(const v1::Job& job) { return job.state() == v1::JOB_STATE_SUCCEEDED ? kExitOk : kExitJobFailed; }

std::string random_key() {
  std::random_device rd;
  char buf[40];
  std::snprintf(buf, sizeof buf, "impactctl-%08x%08x", rd(), rd());
  return buf;
}

// The joint count of a valid scenario (defaults applied).
int dof_of(const v1::Scenario& proto) {
  core::Scenario s;
  return schema::to_core(proto, s).empty() ? s.arm.dof() : 0;
}

bool load(const std::string& file, const std::vector<std::string>& overrides, v1::Scenario& proto,
          std::ostream& err) {
  core::Scenario scenario;
  const auto issues = schema::load_scenario(file, proto, scenario, overrides);
  if (issues.empty()) return true;
  err << "error: " << file << " is invalid:\n";
  for (const auto& i : issues) err << "  " << (i.path.empty() ? "" : i.path + ": ") << i.message << "\n";
  return false;
}

// The --expect of a batch parse and fit the base scenario's arm.
bool batch_expectations_fit(const BatchOptions& o, const v1::Scenario& base, std::ostream& err) {
  std::vector<Expectation> expectations;
  return parse_expectations(o.expectations, expectations, err) &&
         expectations_fit(expectations, dof_of(base), false, err);
}

void print_job(const v1::Job& job, bool json, std::ostream& out) {
  if (json) {
    out << schema::to_json(job) << "\n";
    return;
  }
  out << job.job_id() << "  " << state_name(job.state());
  if (job.state() == v1::JOB_STATE_RUNNING) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "  %.0f%%  t = %.3f s", job.progress() * 100, job.sim_time());
    out << buf;
  }
  if (!job.scenario_name().empty()) out << "  " << job.scenario_name();
  if (!job.error().empty()) out << "  (" << job.error() << ")";
  // Runs lost with its server before (the error says so once it failed for it).
  if (job.interrupted_runs() > 0 && job.error().empty())
    out << "  [" << job.interrupted_runs() << " interrupted run(s)]";
  out << "\n";
}

// "2026-12-15T21:23:41Z", or "-" when unset.
std::string timestamp(const google::protobuf::Timestamp& t) {
  if (t.seconds() == 0 && t.nanos() == 0) return "-";
  const std::time_t seconds = static_cast<std::time_t>(t.seconds());
  std::tm tm{};
  gmtime_r(&seconds, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

bool terminal(v1::JobState s) { return s >= v1::JOB_STATE_SUCCEEDED; }

// One line of `list`: id, state, submitted time, name and sweep, so that
// jobs of the same name are told apart.
void print_list_line(const v1::Job& job, int id_width, std::ostream& out) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%-*s  %-9s  %-20s  ", id_width, job.job_id().c_str(),
                state_name(job.state()).c_str(), timestamp(job.submitted_at()).c_str());
  out << buf << (job.scenario_name().empty() ? "(unnamed)" : job.scenario_name());
  if (!job.sweep_id().empty()) out << "  sweep " << job.sweep_id();
  if (!job.error().empty()) out << "  (" << job.error() << ")";
  out << "\n";
}

void progress_bar(const v1::Job& job, std::ostream& err) {
  const int width = 30;
  const int filled = static_cast<int>(std::round(job.progress() * width));
  char buf[160];
  std::snprintf(buf, sizeof buf, "\r%s [%.*s%*s] %3.0f%%  t = %.3f s  %-9s", job.job_id().c_str(),
                filled, "##############################", width - filled, "", job.progress() * 100,
                job.sim_time(), state_name(job.state()).c_str());
  err << buf << std::flush;
}

// Follows WatchJob until the job ends; false with an exit code on failure.
bool watch(Client& client, const std::string& job_id, double timeout, bool quiet, v1::Job& last,
           std::ostream& err, int& code) {
  const bool tty = !quiet && isatty(STDERR_FILENO);
  grpc::ClientContext ctx;
  client.prepare(ctx, timeout);
  v1::WatchJobRequest req;
  req.set_job_id(job_id);
  auto reader = client.stub().WatchJob(&ctx, req);
  v1::JobUpdate update;
  while (reader->Read(&update)) {
    last = update.job();
    if (tty) progress_bar(last, err);
  }
  if (tty) err << "\n";
  const grpc::Status st = reader->Finish();
  if (!st.ok()) {
    if (st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
      err << "error: job " << job_id << " did not finish within " << timeout << " s (--timeout)\n";
      code = kExitUnreachable;
    } else {
      code = report(st, client.connection(), err);
    }
    return false;
  }
  return true;
}

namespace {

// Reads a GetResult stream into `result`; `started`: its first chunk came.
grpc::Status read_result(Client& client, const v1::GetResultRequest& req, double timeout, v1::Result& result,
                         bool* started = nullptr) {
  grpc::ClientContext ctx;
  client.prepare(ctx, timeout);
  auto reader = client.stub().GetResult(&ctx, req);
  v1::ResultChunk chunk;
  while (reader->Read(&chunk)) {
    if (started) *started = true;
    switch (chunk.chunk_case()) {
      case v1::ResultChunk::kSummary: *result.mutable_summary() = chunk.summary(); break;
      case v1::ResultChunk::kScenario: *result.mutable_scenario() = chunk.scenario(); break;
      case v1::ResultChunk::kImpacts: *result.mutable_impacts() = chunk.impacts().events(); break;
      case v1::ResultChunk::kSamples: schema::append_samples(chunk.samples(), result); break;
      default: break;
    }
  }
  return reader->Finish();
}

v1::GetResultRequest result_request(const std::string& job_id, bool samples, int every) {
  v1::GetResultRequest req;
  req.set_job_id(job_id);
  req.set_include_samples(samples);
  req.set_sample_every(every);
  req.set_include_scenario(true);
  return req;
}

}  // namespace

bool fetch_result(Client& client, const std::string& job_id, bool samples, int every,
                  v1::Result& result, std::ostream& err, int& code) {
  const grpc::Status st =
      read_result(client, result_request(job_id, samples, every), client.connection().timeout * 10, result);
  if (!st.ok()) {
    code = report(st, client.connection(), err);
    return false;
  }
  return true;
}

WaitedResult wait_for_result(Client& client, const std::string& job_id, bool samples, double timeout,
                             v1::Result& result, std::ostream& err, int& code) {
  // Without a timeout the call has no deadline: it carries the summary
  // alone, and the samples come by a fetch with a fetch's own bound (a
  // stalled transfer never hangs the client).
  const bool samples_here = samples && timeout > 0;
  v1::GetResultRequest req = result_request(job_id, samples_here, 1);
  req.set_wait(true);
  bool started = false;
  const grpc::Status st = read_result(client, req, timeout, result, &started);
  if (st.ok()) {
    if (samples_here || !samples) return WaitedResult::done;
    result.Clear();
    return fetch_result(client, job_id, samples, 1, result, err, code) ? WaitedResult::done : WaitedResult::failed;
  }
  if (st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED && started) {
    // The job ended in time and its transfer did not: fetched again, with
    // a fetch's own allowance.
    result.Clear();
    return fetch_result(client, job_id, samples, 1, result, err, code) ? WaitedResult::done : WaitedResult::failed;
  }
  // A server older than GetResultRequest.wait answers at once that the job
  // has not finished: the caller watches it instead.
  if (st.error_code() == grpc::StatusCode::FAILED_PRECONDITION) return WaitedResult::unsupported;
  if (st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
    err << "error: job " << job_id << " did not finish within " << timeout << " s (--timeout)\n";
    code = kExitUnreachable;
  } else {
    code = report(st, client.connection(), err);
  }
  return WaitedResult::failed;
}

v1::JobState state_of(const v1::Summary& summary) {
  switch (summary.end_reason()) {
    case v1::END_REASON_CANCELLED: return v1::JOB_STATE_CANCELLED;
    case v1::END_REASON_FAILED: return v1::JOB_STATE_FAILED;
    default: return v1::JOB_STATE_SUCCEEDED;
  }
}

int print_result(const v1::Result& result, const v1::Scenario* scenario, const RemoteOptions& o,
                 std::ostream& out, std::ostream& err) {
  if (!o.csv_path.empty()) {
    std::ofstream csv;
    if (!open_output(o.csv_path, csv, err)) return kExitInvalidInput;
    core::Scenario s;
    if (result.has_scenario()) scenario = &result.scenario();
    if (scenario && schema::to_core(*scenario, s).empty()) {
      write_samples_csv(result, csv, &s.arm);
    } else {
      write_samples_csv(result, csv);
    }
    if (!close_output(o.csv_path, csv, err)) return kExitInvalidInput;
  }
  if (o.json) {
    if (o.include_samples) {
      out << schema::to_json(result) << "\n";
    } else {
      v1::Result head = result;
      head.clear_samples();
      out << schema::to_json(head) << "\n";
    }
  } else {
    out << format_summary(result.summary());
    if (!o.csv_path.empty()) out << "samples         " << o.csv_path << "\n";
  }
  return ran_to_its_end(result.summary()) ? kExitOk : kExitJobFailed;
}

bool submit(Client& client, const v1::Scenario& scenario, const std::string& key, v1::Job& job,
            std::ostream& err, int& code) {
  v1::SubmitScenarioRequest req;
  *req.mutable_scenario() = scenario;
  // Retries are safe: with a key, a repeated submission returns the same job.
  req.set_idempotency_key(key.empty() ? random_key() : key);
  const grpc::Status st = client.call(&v1::Simulation::Stub::SubmitScenario, req, &job);
  if (!st.ok()) {
    code = report(st, client.connection(), err, client.draining());
    return false;
  }
  return true;
}

}  // namespace impactsim::client
