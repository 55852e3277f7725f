#include "service.hpp"

#include <chrono>

#include "impactsim/schema/convert.hpp"

namespace impactsim::server {

namespace {

constexpr auto kWatchInterval = std::chrono::milliseconds(100);  // at most 10 updates/s
constexpr std::size_t kChunkBytes = 1u << 20;                    // sample batches ≲ 1 MiB

bool terminal(v1::JobState s) {
  return s == v1::JOB_STATE_SUCCEEDED || s == v1::JOB_STATE_FAILED || s == v1::JOB_STATE_CANCELLED;
}

const char* grpc_code_name(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK: return "OK";
    case grpc::StatusCode::CANCELLED: return "CANCELLED";
    case grpc::StatusCode::INVALID_ARGUMENT: return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED: return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND: return "NOT_FOUND";
    case grpc::StatusCode::FAILED_PRECONDITION: return "FAILED_PRECONDITION";
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::UNAUTHENTICATED: return "UNAUTHENTICATED";
    case grpc::StatusCode::UNAVAILABLE: return "UNAVAILABLE";
    case grpc::StatusCode::INTERNAL: return "INTERNAL";
    case grpc::StatusCode::DATA_LOSS: return "DATA_LOSS";
    default: return "ERROR";
  }
}

}  // namespace

grpc::Status to_grpc(const Status& s) {
  grpc::StatusCode code = grpc::StatusCode::OK;
  switch (s.code) {
    case Code::ok: return grpc::Status::OK;
    case Code::invalid_argument: code = grpc::StatusCode::INVALID_ARGUMENT; break;
    case Code::not_found: code = grpc::StatusCode::NOT_FOUND; break;
    case Code::resource_exhausted: code = grpc::StatusCode::RESOURCE_EXHAUSTED; break;
    case Code::failed_precondition: code = grpc::StatusCode::FAILED_PRECONDITION; break;
    case Code::unavailable: code = grpc::StatusCode::UNAVAILABLE; break;
    case Code::internal: code = grpc::StatusCode::INTERNAL; break;
    case Code::data_loss: code = grpc::StatusCode::DATA_LOSS; break;
  }
  std::string message = s.message;
  if (!s.issues.empty()) {
    message += ":";
    for (const auto& i : s.issues) message += "\n" + (i.path.empty() ? "" : i.path + ": ") + i.message;
  }
  return grpc::Status(code, message);
}

grpc::Status respond(grpc::ServerContext* ctx, const Status& s) {
  if (s.reason == Reason::draining) ctx->AddTrailingMetadata(kDrainingTrailer, "1");
  return to_grpc(s);
}

grpc::Status SimulationService::finish(grpc::ServerContext* ctx, const char* rpc, const Status& s) const {
  return finish(ctx, rpc, respond(ctx, s));
}

grpc::Status SimulationService::finish(grpc::ServerContext* ctx, const char* rpc, grpc::Status st) const {
  if (!st.ok() && log_ != nullptr && log_->enabled(LogLevel::debug)) {
    std::string message = st.error_message();
    if (const std::size_t nl = message.find('\n'); nl != std::string::npos) message = message.substr(0, nl) + " ...";
    log_->debug(std::string(rpc) + " refused: " + grpc_code_name(st.error_code()) + " " + message +
                " (peer " + ctx->peer() + ")");
  }
  return st;
}

grpc::Status SimulationService::authorize(const grpc::ServerContext* ctx) const {
  if (token_.empty()) return grpc::Status::OK;
  const auto& md = ctx->client_metadata();
  const auto it = md.find("authorization");
  if (it == md.end())
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        "this server needs a token: send 'authorization: Bearer <token>' "
                        "(impactctl --token or IMPACTSIM_TOKEN)");
  if (!constant_time_equal(std::string(it->second.data(), it->second.size()), "Bearer " + token_))
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "wrong token");
  return grpc::Status::OK;
}

grpc::Status SimulationService::SubmitScenario(grpc::ServerContext* ctx,
                                               const v1::SubmitScenarioRequest* req, v1::Job* out) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "SubmitScenario", a);
  if (Status s = check_request(*req); !s.ok()) return finish(ctx, "SubmitScenario", s);
  return finish(ctx, "SubmitScenario", jobs_.submit(req->scenario(), req->idempotency_key(), *out));
}

grpc::Status SimulationService::streams_exhausted(grpc::ServerContext* ctx, const char* rpc) const {
  return finish(ctx, rpc,
                Status::error(Code::resource_exhausted,
                              std::to_string(limits_.max_streams) +
                                  " WatchJob/GetResult streams are open, this server's limit (--max-streams): "
                                  "retry once one has ended"));
}

grpc::Status SimulationService::GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest* req,
                                       v1::Job* out) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "GetJob", a);
  if (Status s = check_request(*req); !s.ok()) return finish(ctx, "GetJob", s);
  return finish(ctx, "GetJob", jobs_.get(req->job_id(), *out));
}

grpc::Status SimulationService::WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req,
                                         grpc::ServerWriter<v1::JobUpdate>* writer) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "WatchJob", a);
  if (Status s = check_request(*req); !s.ok()) return finish(ctx, "WatchJob", s);
  const StreamSlot slot(open_streams_, limits_.max_streams);
  if (!slot.held()) return streams_exhausted(ctx, "WatchJob");
  std::uint64_t version = 0, sent_version = 0;
  std::size_t impacts = 0;
  auto last_sent = std::chrono::steady_clock::now() - kWatchInterval;
  while (!ctx->IsCancelled()) {
    v1::Job job;
    std::vector<v1::ImpactEvent> new_impacts;
    if (!jobs_.wait_for_change(req->job_id(), version, impacts, kWatchInterval, job, new_impacts))
      return grpc::Status(grpc::StatusCode::NOT_FOUND, "no job " + quoted(req->job_id()));
    for (const v1::ImpactEvent& ev : new_impacts) {
      v1::JobUpdate u;
      *u.mutable_job() = job;
      *u.mutable_impact() = ev;
      if (!writer->Write(u)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
    }
    const auto now = std::chrono::steady_clock::now();
    const bool done = terminal(job.state());
    if (version != sent_version && (done || !new_impacts.empty() || now - last_sent >= kWatchInterval)) {
      v1::JobUpdate u;
      *u.mutable_job() = job;
      if (!writer->Write(u)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
      sent_version = version;
      last_sent = now;
    }
    if (done) return grpc::Status::OK;
  }
  return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
}

grpc::Status SimulationService::GetResult(grpc::ServerContext* ctx, const v1::GetResultRequest* req,
                                          grpc::ServerWriter<v1::ResultChunk>* writer) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "GetResult", a);
  if (Status s = check_request(*req); !s.ok()) return finish(ctx, "GetResult", s);
  const StreamSlot slot(open_streams_, limits_.max_streams);
  if (!slot.held()) return streams_exhausted(ctx, "GetResult");
  std::shared_ptr<const v1::Result> result;
  if (Status s = jobs_.result(req->job_id(), result); !s.ok()) return finish(ctx, "GetResult", s);
  v1::ResultChunk chunk;
  *chunk.mutable_summary() = result->summary();
  if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
  if (req->include_scenario()) {
    chunk.Clear();
    if (Status s = jobs_.scenario(req->job_id(), *chunk.mutable_scenario()); !s.ok()) return finish(ctx, "GetResult", s);
    if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
  }
  if (result->impacts_size() > 0) {
    chunk.Clear();
    *chunk.mutable_impacts()->mutable_events() = result->impacts();
    if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
  }
  if (!req->include_samples()) return grpc::Status::OK;
  // Chunks are cut from the shared result itself: a reader holds one chunk
  // of its own at a time, never a copy of the result. Thinning (sample_every
  // > 1) copies every k-th row first, at most half the result.
  v1::SampleColumns thinned;
  if (req->sample_every() > 1) schema::thin(result->columns(), req->sample_every(), thinned);
  const v1::SampleColumns& rows = req->sample_every() > 1 ? thinned : result->columns();
  const int n = schema::rows(rows);
  const std::size_t row_bytes = (4 * static_cast<std::size_t>(rows.dof()) + 10) * sizeof(double);
  const int per_chunk = static_cast<int>(std::max<std::size_t>(1, kChunkBytes / row_bytes));
  for (int begin = 0; begin < n; begin += per_chunk) {
    if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
    chunk.Clear();
    schema::slice(rows, begin, std::min(n, begin + per_chunk), *chunk.mutable_samples());
    if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
  }
  return grpc::Status::OK;
}

grpc::Status SimulationService::CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req,
                                          v1::Job* out) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "CancelJob", a);
  if (Status s = check_request(*req); !s.ok()) return finish(ctx, "CancelJob", s);
  return finish(ctx, "CancelJob", jobs_.cancel(req->job_id(), *out));
}

grpc::Status SimulationService::ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req,
                                         v1::ListJobsResponse* out) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "ListJobs", a);
  return finish(ctx, "ListJobs", jobs_.list(req->state(), req->page_size(), req->page_token(), *out, req->newest_first()));
}

grpc::Status SimulationService::ValidateScenario(grpc::ServerContext* ctx, const v1::Scenario* req,
                                                 v1::ValidationReport* out) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "ValidateScenario", a);
  core::Scenario converted;
  const Status s = jobs_.check(*req, &converted);
  out->set_valid(s.ok());
  for (const auto& i : s.issues) {
    v1::ValidationIssue* issue = out->add_issues();
    issue->set_path(i.path);
    issue->set_message(i.message);
  }
  if (s.ok()) out->set_scenario_hash(scenario_hash(converted));
  return grpc::Status::OK;
}

grpc::Status SimulationService::EvaluateState(grpc::ServerContext* ctx,
                                              const v1::EvaluateStateRequest* req,
                                              v1::EvaluateStateResponse* out) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "EvaluateState", a);
  core::Scenario scenario;
  std::vector<core::StateQuery> queries;
  if (Status s = check_request(*req, limits_, scenario, queries); !s.ok()) return finish(ctx, "EvaluateState", s);
  for (const core::StateQuery& q : queries) {
    if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
    schema::to_proto(*core::evaluate_state(scenario, q), *out->add_evaluations());
  }
  return grpc::Status::OK;
}

grpc::Status SimulationService::SubmitSweep(grpc::ServerContext* ctx,
                                            const v1::SubmitSweepRequest* req, v1::Sweep* out) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "SubmitSweep", a);
  if (Status s = check_request(*req); !s.ok()) return finish(ctx, "SubmitSweep", s);
  return finish(ctx, "SubmitSweep", jobs_.submit_sweep(*req, *out));
}

grpc::Status SimulationService::GetSweep(grpc::ServerContext* ctx, const v1::GetSweepRequest* req,
                                         v1::Sweep* out) {
  if (auto a = authorize(ctx); !a.ok()) return finish(ctx, "GetSweep", a);
  if (Status s = check_request(*req); !s.ok()) return finish(ctx, "GetSweep", s);
  return finish(ctx, "GetSweep", jobs_.get_sweep(req->sweep_id(), *out));
}

}  // namespace impactsim::server
