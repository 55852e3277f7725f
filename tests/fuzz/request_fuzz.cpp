// Fuzz target: every request the server validates, as it arrives over gRPC.
//
// The first byte picks the message, the rest is its protobuf wire form. A
// message that does not parse is dropped (gRPC would reject it before the
// service sees it). The rest goes through the same checks the service runs
// (server/src/job_manager.hpp: check_request, JobManager::check_submit,
// plan_sweep, check, list, the lookups) on a JobManager over an in-memory
// store that is never started: nothing is queued or run, so every input is
// independent of the ones before it. Limits are tiny, so sweeps stay small.
//
// Invariants beyond "no crash, no hang, no huge allocation":
// - every rejection says why: a message, and every issue a message;
// - an accepted sweep's points each pass check_submit with the idempotency
//   key that submit_sweep will give it (no sweep is half queued);
// - an accepted EvaluateState can be evaluated at every state (the service
//   dereferences core::evaluate_state's result).
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "fuzz_check.hpp"
#include "impactsim/schema/convert.hpp"
#include "job_manager.hpp"
#include "job_store.hpp"

namespace {

using namespace impactsim;
using server::Code;
using server::Status;

server::Limits tiny_limits() {
  server::Limits l;
  l.max_duration = 10.0;
  l.max_steps = 1.0e5;
  l.max_samples = 1.0e4;
  l.max_sweep_points = 8;
  l.max_eval_states = 4;
  l.max_result_bytes = 1.0e6;
  return l;
}

struct Server {
  std::unique_ptr<server::JobStore> store;
  std::unique_ptr<server::JobManager> jobs;
  server::Limits limits = tiny_limits();

  Server() {
    std::string error;
    store = server::JobStore::open(":memory:", error);
    fuzz::expect(store != nullptr, "cannot open an in-memory store: " + error);
    server::JobManagerOptions options;
    options.workers = 1;  // never started: no thread runs
    options.queue_capacity = 16;
    options.limits = limits;
    jobs = std::make_unique<server::JobManager>(*store, options);
  }
};

Server& the_server() {
  static Server* s = new Server();  // never destroyed: no teardown at exit
  return *s;
}

void expect_explained(const Status& s, const char* what) {
  if (s.ok()) return;
  fuzz::expect(!s.message.empty(), std::string(what) + ": a rejection without a message");
  fuzz::expect_explained(s.issues, what);
}

// The lookups of an empty manager: each finds nothing and says so.
void expect_not_found(const Status& s, const char* what) {
  expect_explained(s, what);
  fuzz::expect(s.code == Code::not_found, std::string(what) + ": an empty server found something");
}

template <typename M>
bool parse(M& message, const uint8_t* data, size_t size) {
  return message.ParseFromArray(data, static_cast<int>(size));
}

void submit_scenario(Server& srv, const v1::SubmitScenarioRequest& req) {
  Status s = server::check_request(req);
  expect_explained(s, "SubmitScenario");
  if (!s.ok()) return;
  core::Scenario converted;
  s = srv.jobs->check_submit(req.scenario(), req.idempotency_key(), &converted);
  expect_explained(s, "SubmitScenario");
  if (s.ok()) (void)server::scenario_hash(converted);
}

void submit_sweep(Server& srv, const v1::SubmitSweepRequest& req) {
  Status s = server::check_request(req);
  expect_explained(s, "SubmitSweep");
  if (!s.ok()) return;
  server::SweepPlan plan;
  s = srv.jobs->plan_sweep(req, plan);
  expect_explained(s, "SubmitSweep");
  if (!s.ok()) return;
  fuzz::expect(plan.grid.size() == plan.scenarios.size() && !plan.grid.empty() &&
                   plan.grid.size() <= srv.limits.max_sweep_points,
               "SubmitSweep: a plan whose grid and scenarios disagree or exceed the limit");
  for (std::size_t p = 0; p < plan.scenarios.size(); ++p) {
    const std::string key =
        req.idempotency_key().empty() ? std::string() : req.idempotency_key() + "/" + std::to_string(p);
    const Status point = srv.jobs->check_submit(plan.scenarios[p], key);
    fuzz::expect(point.ok(), "SubmitSweep: accepted, but point " + std::to_string(p) +
                                 " would be refused when queued: " + point.message +
                                 (point.issues.empty() ? "" : " " + point.issues[0].path + ": " +
                                                                  point.issues[0].message));
  }
}

void evaluate_state(Server& srv, const v1::EvaluateStateRequest& req) {
  core::Scenario scenario;
  std::vector<core::StateQuery> queries;
  const Status s = server::check_request(req, srv.limits, scenario, queries);
  expect_explained(s, "EvaluateState");
  if (!s.ok()) return;
  for (const core::StateQuery& q : queries) {
    const auto evaluation = core::evaluate_state(scenario, q);
    fuzz::expect(evaluation.has_value(), "EvaluateState: accepted a state it cannot evaluate");
    v1::StateEvaluation out;
    schema::to_proto(*evaluation, out);
  }
}

void validate_scenario(Server& srv, const v1::Scenario& req) {
  core::Scenario converted;
  const Status s = srv.jobs->check(req, &converted);
  expect_explained(s, "ValidateScenario");
  if (s.ok()) (void)server::scenario_hash(converted);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  Server& srv = the_server();
  const uint8_t which = data[0];
  ++data;
  --size;
  switch (which % 10) {
    case 0: {
      v1::SubmitScenarioRequest req;
      if (parse(req, data, size)) submit_scenario(srv, req);
      break;
    }
    case 1: {
      v1::SubmitSweepRequest req;
      if (parse(req, data, size)) submit_sweep(srv, req);
      break;
    }
    case 2: {
      v1::EvaluateStateRequest req;
      if (parse(req, data, size)) evaluate_state(srv, req);
      break;
    }
    case 3: {
      v1::GetResultRequest req;
      if (!parse(req, data, size)) break;
      const Status s = server::check_request(req);
      expect_explained(s, "GetResult");
      std::shared_ptr<const v1::Result> result;
      if (s.ok()) expect_not_found(srv.jobs->result(req.job_id(), result), "GetResult");
      break;
    }
    case 4: {
      v1::ListJobsRequest req;
      if (!parse(req, data, size)) break;
      v1::ListJobsResponse out;
      const Status s = srv.jobs->list(req.state(), req.page_size(), req.page_token(), out);
      expect_explained(s, "ListJobs");
      fuzz::expect(out.jobs_size() == 0, "ListJobs: an empty server listed a job");
      break;
    }
    case 5: {
      v1::WatchJobRequest req;
      if (!parse(req, data, size)) break;
      const Status s = server::check_request(req);
      expect_explained(s, "WatchJob");
      if (!s.ok()) break;
      std::uint64_t version = 0;
      std::size_t impacts = 0;
      v1::Job job;
      std::vector<v1::ImpactEvent> new_impacts;
      fuzz::expect(!srv.jobs->wait_for_change(req.job_id(), version, impacts,
                                              std::chrono::milliseconds(0), job, new_impacts),
                   "WatchJob: an empty server found a job");
      break;
    }
    case 6: {
      v1::CancelJobRequest req;
      if (!parse(req, data, size)) break;
      const Status s = server::check_request(req);
      expect_explained(s, "CancelJob");
      v1::Job job;
      if (s.ok()) expect_not_found(srv.jobs->cancel(req.job_id(), job), "CancelJob");
      break;
    }
    case 7: {
      v1::GetJobRequest req;
      if (!parse(req, data, size)) break;
      const Status s = server::check_request(req);
      expect_explained(s, "GetJob");
      v1::Job job;
      if (s.ok()) expect_not_found(srv.jobs->get(req.job_id(), job), "GetJob");
      break;
    }
    case 8: {
      v1::GetSweepRequest req;
      if (!parse(req, data, size)) break;
      const Status s = server::check_request(req);
      expect_explained(s, "GetSweep");
      v1::Sweep sweep;
      if (s.ok()) expect_not_found(srv.jobs->get_sweep(req.sweep_id(), sweep), "GetSweep");
      break;
    }
    case 9: {
      v1::Scenario req;
      if (parse(req, data, size)) validate_scenario(srv, req);
      break;
    }
  }
  return 0;
}
