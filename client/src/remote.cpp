#include "remote.hpp"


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

#include "remote_jobs.hpp"

namespace impactsim::client {

int run_submit(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err) {
  v1::Scenario scenario;
  if (!load(o.file, o.overrides, scenario, err)) return kExitInvalidInput;
  Client client(c);
  v1::Job job;
  int code = 0;
  if (!submit(client, scenario, o.idempotency_key, job, err, code)) return code;
  if (o.json) {
    out << schema::to_json(job) << "\n";
  } else {
    out << job.job_id() << "\n";
  }
  return kExitOk;
}

int run_status(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err) {
  Client client(c);
  v1::GetJobRequest req;
  req.set_job_id(o.job_id);
  v1::Job job;
  const grpc::Status st = client.call(&v1::Simulation::Stub::GetJob, req, &job);
  if (!st.ok()) return report(st, c, err, client.draining());
  print_job(job, o.json, out);
  return kExitOk;
}

int run_wait(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err) {
  Client client(c);
  v1::Job job;
  int code = 0;
  if (!watch(client, o.job_id, o.wait_timeout, o.quiet, job, err, code)) return code;
  print_job(job, o.json, out);
  return job_exit(job);
}

int run_result(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err) {
  Client client(c);
  v1::Result result;
  int code = 0;
  if (!fetch_result(client, o.job_id, o.include_samples || !o.csv_path.empty(), o.sample_every,
                    result, err, code))
    return code;
  const int rc = print_result(result, nullptr, o, out, err);
  NamedRun run{o.job_id, true, "", result.summary(), 0};
  return finish_expectations({}, {run}, VerdictOptions{"impactctl result", "", o.strict, nullptr}, rc, err);
}

int run_cancel(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err) {
  Client client(c);
  v1::CancelJobRequest req;
  req.set_job_id(o.job_id);
  v1::Job job;
  const grpc::Status st = client.call(&v1::Simulation::Stub::CancelJob, req, &job);
  if (!st.ok()) return report(st, c, err, client.draining());
  // The state after the request, as the server reports it: a running job
  // stops at its next control period, so it may still read "running".
  if (!terminal(job.state()) && !o.no_wait) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.cancel_wait);
    v1::GetJobRequest get;
    get.set_job_id(o.job_id);
    while (!terminal(job.state()) && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      v1::Job now;
      if (!client.call(&v1::Simulation::Stub::GetJob, get, &now).ok()) break;
      job = now;
    }
  }
  if (o.json) {
    print_job(job, true, out);
    return kExitOk;
  }
  if (!terminal(job.state()))
    out << "cancel requested; the job ends within one control period\n";
  print_job(job, false, out);
  return kExitOk;
}

int run_list(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err) {
  v1::ListJobsRequest req;
  if (!o.state.empty()) {
    const auto* value = v1::JobState_descriptor()->FindValueByName("JOB_STATE_" + [&] {
      std::string s = o.state;
      for (char& ch : s) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
      return s;
    }());
    if (value == nullptr || value->number() == 0) {
      err << "error: --state must be one of queued, running, succeeded, failed, cancelled, got '"
          << o.state << "'\n";
      return kExitInvalidInput;
    }
    req.set_state(static_cast<v1::JobState>(value->number()));
  }
  // The server pages newest first: as many pages as `limit` needs.
  const std::size_t limit = static_cast<std::size_t>(std::max(o.limit, 1));
  req.set_newest_first(true);
  req.set_page_size(static_cast<int>(std::min<std::size_t>(limit, 1000)));
  Client client(c);
  std::vector<v1::Job> newest;  // newest first
  do {
    v1::ListJobsResponse resp;
    const grpc::Status st = client.call(&v1::Simulation::Stub::ListJobs, req, &resp);
    if (!st.ok()) return report(st, c, err, client.draining());
    for (const v1::Job& j : resp.jobs())
      if (newest.size() < limit) newest.push_back(j);
    req.set_page_token(resp.next_page_token());
  } while (!req.page_token().empty() && newest.size() < limit);
  if (o.json) {
    // One JSON document: {"jobs": [...]}, newest first.
    out << "{\"jobs\": [";
    for (std::size_t i = 0; i < newest.size(); ++i)
      out << (i ? ",\n  " : "\n  ") << schema::to_json(newest[i], {0, true});
    out << (newest.empty() ? "" : "\n") << "]}\n";
    return kExitOk;
  }
  int id_width = 0;
  for (const v1::Job& j : newest) id_width = std::max(id_width, static_cast<int>(j.job_id().size()));
  for (const v1::Job& j : newest) print_list_line(j, id_width, out);
  return kExitOk;
}

int run_remote(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err,
               const std::function<int(const std::string& job_id)>& follow) {
  std::vector<Expectation> expectations;
  if (!parse_expectations(o.expectations, expectations, err)) return kExitInvalidInput;
  v1::Scenario scenario;
  if (!load(o.file, o.overrides, scenario, err)) return kExitInvalidInput;
  v1::Result reference;
  if (!o.reference_path.empty() && !load_reference(o.reference_path, scenario, reference, err))
    return kExitInvalidInput;
  if (!expectations_fit(expectations, dof_of(scenario), !o.reference_path.empty(), err))
    return kExitInvalidInput;
  Client client(c);
  v1::Job job;
  int code = 0;
  if (!submit(client, scenario, o.idempotency_key, job, err, code)) return code;
  if (follow) {
    code = follow(job.job_id());
    if (code == kExitUnreachable || code == kExitInvalidInput) return code;
  }
  v1::Result result;
  const bool samples = o.include_samples || !o.csv_path.empty();
  // With no progress bar to draw, GetResult itself waits for the end: one
  // call fewer, and the result follows the end at once.
  WaitedResult waited = WaitedResult::unsupported;
  if (!follow && (o.quiet || !isatty(STDERR_FILENO))) {
    waited = wait_for_result(client, job.job_id(), samples, o.wait_timeout, result, err, code);
    if (waited == WaitedResult::failed) return code;
    if (waited == WaitedResult::done) job.set_state(state_of(result.summary()));
  }
  if (waited == WaitedResult::unsupported) {
    result.Clear();
    if (!watch(client, job.job_id(), o.wait_timeout, follow ? true : o.quiet, job, err, code)) return code;
    if (!fetch_result(client, job.job_id(), samples, 1, result, err, code)) return code;
  }
  if (!o.json) out << "job             " << job.job_id() << " (" << state_name(job.state()) << ")\n";
  int rc = print_result(result, &scenario, o, out, err);
  if (job.state() == v1::JOB_STATE_CANCELLED) rc = kExitJobFailed;
  NamedRun run{job.scenario_name().empty() ? o.file : job.scenario_name(), true, "", result.summary(), 0};
  const VerdictOptions verdict{"impactctl run", o.junit_path, o.strict,
                               o.reference_path.empty() ? nullptr : &reference.summary()};
  return finish_expectations(expectations, {run}, verdict, rc, err);
}

int run_health(const Connection& c, bool json, std::ostream& out, std::ostream& err) {
  auto stub = grpc::health::v1::Health::NewStub(shared_channel(c));
  grpc::ClientContext ctx;
  if (c.timeout > 0)  // 0: no deadline, as every other call
    ctx.set_deadline(std::chrono::system_clock::now() +
                     std::chrono::microseconds(static_cast<long long>(c.timeout * 1e6)));
  grpc::health::v1::HealthCheckRequest req;
  grpc::health::v1::HealthCheckResponse resp;
  const grpc::Status st = stub->Check(&ctx, req, &resp);
  if (!st.ok()) return report(st, c, err);
  const bool serving = resp.status() == grpc::health::v1::HealthCheckResponse::SERVING;
  const char* status = serving ? "SERVING" : "NOT_SERVING";
  if (json) {
    out << "{\"server\": " << json_string(c.server) << ", \"status\": " << json_string(status) << "}\n";
  } else {
    out << c.server << " " << status << "\n";
  }
  return serving ? kExitOk : kExitJobFailed;
}

RunOutcome remote_summary(const Connection& c, const v1::Scenario& scenario, double timeout_s,
                          v1::Summary& summary, std::string& error) {
  Client client(c);
  v1::Job job;
  int code = 0;
  std::ostringstream messages;
  auto outcome = [&](RunOutcome o) {
    error = messages.str();
    while (!error.empty() && error.back() == '\n') error.pop_back();
    return o;
  };
  if (!submit(client, scenario, "", job, messages, code))
    return outcome(code == kExitUnreachable ? RunOutcome::unavailable
                   : code == kExitInvalidInput ? RunOutcome::invalid : RunOutcome::error);
  const std::string id = job.job_id();
  if (!watch(client, id, timeout_s, true, job, messages, code)) {
    if (code == kExitUnreachable && timeout_s > 0 && !terminal(job.state())) {
      // Over the case's timeout: the job is cancelled, not left running.
      v1::CancelJobRequest cancel;
      cancel.set_job_id(id);
      v1::Job ignored;
      client.call(&v1::Simulation::Stub::CancelJob, cancel, &ignored);
      messages.str("");
      messages << "timeout: still running after " << json_number(timeout_s) << " s; job " << id << " cancelled";
      return outcome(RunOutcome::timeout);
    }
    return outcome(code == kExitUnreachable ? RunOutcome::unavailable : RunOutcome::error);
  }
  summary = summary_of(job);
  return RunOutcome::ok;
}

JobLookup look_up_job(const Connection& c, const std::string& job_id, std::string* why) {
  v1::Job job;
  Connection quick = c;
  quick.retries = 0;
  quick.timeout = std::min(c.timeout, 2.0);
  Client client(quick);
  v1::GetJobRequest req;
  req.set_job_id(job_id);
  const grpc::Status st = client.call(&v1::Simulation::Stub::GetJob, req, &job);
  if (st.ok()) return JobLookup::found;
  if (st.error_code() == grpc::StatusCode::NOT_FOUND) return JobLookup::not_found;
  if (st.error_code() == grpc::StatusCode::UNAUTHENTICATED || st.error_code() == grpc::StatusCode::PERMISSION_DENIED) {
    if (why) *why = st.error_message();
    return JobLookup::refused;
  }
  return JobLookup::unreachable;
}

int remote_job_result(const Connection& c, const std::string& job_id, v1::Result& result,
                      std::ostream& err) {
  Client client(c);
  int code = 0;
  if (!fetch_result(client, job_id, true, 1, result, err, code)) return code;
  return kExitOk;
}

int remote_run_result(const Connection& c, const v1::Scenario& scenario, v1::Result& result,
                      std::ostream& err) {
  Client client(c);
  v1::Job job;
  int code = 0;
  if (!submit(client, scenario, "", job, err, code)) return code;
  switch (wait_for_result(client, job.job_id(), true, 0, result, err, code)) {
    case WaitedResult::done: return kExitOk;
    case WaitedResult::failed: return code;
    case WaitedResult::unsupported: break;
  }
  result.Clear();
  if (!watch(client, job.job_id(), 0, true, job, err, code) ||
      !fetch_result(client, job.job_id(), true, 1, result, err, code))
    return code;
  return kExitOk;
}

}  // namespace impactsim::client
