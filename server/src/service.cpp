#include "service.hpp"

#include <chrono>
#include <deque>
#include <mutex>
#include <optional>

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

// The encoded status message's budget, under a client's 8 KiB of metadata
// with room for the other headers and trailers.
constexpr std::size_t kMaxStatusMessage = 6000;

// `text`'s size in grpc-message's percent-encoding (bytes outside
// printable ASCII, and '%', as %XX).
std::size_t encoded_size(const std::string& text) {
  std::size_t n = 0;
  for (const unsigned char c : text) n += (c < 0x20 || c > 0x7e || c == '%') ? 3 : 1;
  return n;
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
  // The status message travels in a header (grpc-message, percent-encoded:
  // 3 bytes for a newline or a byte of a non-ASCII letter), and a client
  // refuses a response whose headers pass its metadata limit (8 KiB by
  // default in the C++ and Python clients) without reading the status: the
  // problems are listed while the encoded message stays within
  // kMaxStatusMessage bytes, and the rest are counted.
  std::string message = s.message;
  std::size_t encoded = encoded_size(message);
  if (!s.issues.empty()) {
    message += ":";
    std::size_t listed = 0;
    for (const auto& i : s.issues) {
      const std::string line = "\n" + (i.path.empty() ? "" : i.path + ": ") + i.message;
      if (encoded + encoded_size(line) > kMaxStatusMessage) break;
      message += line;
      encoded += encoded_size(line);
      ++listed;
    }
    if (listed < s.issues.size())
      message += "\n" + std::to_string(s.issues.size() - listed) + " more problems are not listed (the first " +
                 std::to_string(listed) + " are; a status message is kept under " +
                 std::to_string(kMaxStatusMessage) + " bytes)";
  }
  return grpc::Status(code, message);
}

grpc::Status respond(grpc::ServerContextBase* ctx, const Status& s) {
  if (s.reason == Reason::draining) ctx->AddTrailingMetadata(kDrainingTrailer, "1");
  return to_grpc(s);
}

grpc::Status SimulationService::finish(grpc::ServerContextBase* ctx, const char* rpc, const Status& s) const {
  return finish(ctx, rpc, respond(ctx, s));
}

grpc::Status SimulationService::finish(grpc::ServerContextBase* ctx, const char* rpc, grpc::Status st) const {
  if (!st.ok() && log_ != nullptr && log_->enabled(LogLevel::debug)) {
    std::string message = st.error_message();
    if (const std::size_t nl = message.find('\n'); nl != std::string::npos) message = message.substr(0, nl) + " ...";
    log_->debug(std::string(rpc) + " refused: " + grpc_code_name(st.error_code()) + " " + message +
                " (peer " + ctx->peer() + ")");
  }
  return st;
}

grpc::Status SimulationService::authorize(const grpc::ServerContextBase* ctx) const {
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

grpc::Status SimulationService::streams_exhausted(grpc::ServerContextBase* ctx, const char* rpc) const {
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

// ---------------------------------------------------------------- streams
//
// A stream is a reactor that the pump polls: it writes one message (or a
// short queue of them) at a time, and asks to be polled again when the write
// is done. All of its calls into the job manager are made on the pump's
// threads, never on gRPC's. It ends once: Finish() from a poll, from a
// write's completion, or from OnCancel(); OnDone() takes it off the pump and
// deletes it.

template <class Message>
class PumpedStream : public grpc::ServerWriteReactor<Message>, public WatchPump::Client {
 public:
  using Clock = WatchPump::Clock;
  PumpedStream(SimulationService& service, grpc::CallbackServerContext* ctx) : service_(service), ctx_(ctx) {}

  void OnWriteDone(bool ok) override {
    std::unique_lock<std::mutex> lock(mu_);
    if (ended_) return;
    // A cancel that came while the write was in progress (OnCancel() saw it
    // writing, and gRPC tells a cancel once) ends the stream here.
    if (!ok || cancelled_) return end(lock, grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
    queue_.pop_front();
    if (!queue_.empty()) return write_front(lock);
    if (last_) return end(lock, grpc::Status::OK);
    // What needs no store nor job manager (the next chunk of a result held
    // in memory) is written from here, without a round through the pump.
    if (Message next; follow_on(next)) {
      queue_.push_back(std::move(next));
      last_ = follows_last();
      return write_front(lock);
    }
    writing_ = false;
    lock.unlock();
    service_.pump_.wake(this);
  }
  void OnCancel() override {
    std::unique_lock<std::mutex> lock(mu_);
    cancelled_ = true;
    // A write in progress ends the stream when it completes.
    if (!ended_ && !writing_) end(lock, grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
  }
  void OnDone() override {
    service_.pump_.remove(this);
    delete this;
  }

 protected:
  // The message to write right after the last one, if it can be made at
  // once (from OnWriteDone(), under the stream's lock: nothing that blocks);
  // follows_last(): the stream ends after it.
  virtual bool follow_on(Message& /*next*/) { return false; }
  virtual bool follows_last() const { return false; }

  // Starts in the constructor of the stream, once it is complete: a refusal
  // ends it at once, else the pump polls it.
  // A refused call takes no place among --max-streams.
  void begin(const char* rpc, const grpc::Status& refusal, const std::string& job_id) {
    if (refusal.ok()) slot_.emplace(service_.open_streams_, service_.limits_.max_streams);
    if (!refusal.ok() || !slot_->held()) {
      ended_ = true;
      slot_.reset();
      this->Finish(refusal.ok() ? service_.streams_exhausted(ctx_, rpc) : service_.finish(ctx_, rpc, refusal));
      return;
    }
    service_.pump_.add(this, job_id);
  }
  // From a poll: writes `messages` (the stream ends after them when `last`),
  // or, with none, ends the stream when `last`. False once it has ended:
  // the poll must return at once, without touching the stream.
  bool send(std::deque<Message> messages, bool last) {
    std::unique_lock<std::mutex> lock(mu_);
    if (ended_) return false;
    if (cancelled_) {
      end(lock, grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
      return false;
    }
    if (messages.empty()) {
      if (!last) return true;
      end(lock, grpc::Status::OK);
      return false;
    }
    queue_ = std::move(messages);
    last_ = last;
    writing_ = true;
    const bool ends = last && queue_.size() == 1;
    write_front(lock);
    return !ends;
  }
  // From a poll: ends the stream with `status` (its trailing metadata is
  // added only to a stream that has not ended).
  void fail(const char* rpc, const grpc::Status& status) {
    std::unique_lock<std::mutex> lock(mu_);
    if (!ended_) end(lock, service_.finish(ctx_, rpc, status));
  }
  void fail(const char* rpc, const Status& status) {
    std::unique_lock<std::mutex> lock(mu_);
    if (!ended_) end(lock, service_.finish(ctx_, rpc, status));
  }
  // From a poll: true while the stream has not ended and no write is in
  // progress (a poll during a write is answered by the write's wake()).
  bool idle() {
    std::lock_guard<std::mutex> lock(mu_);
    return !ended_ && !writing_;
  }

  SimulationService& service_;
  grpc::CallbackServerContext* const ctx_;

 private:
  // Writes queue_'s first message; the last one of the stream goes with
  // its end (StartWriteLast() and Finish() at once: one flush, not two).
  void write_front(std::unique_lock<std::mutex>& lock) {
    if (last_ && queue_.size() == 1) {
      this->StartWriteLast(&queue_.front(), grpc::WriteOptions());
      return end(lock, grpc::Status::OK);
    }
    this->StartWrite(&queue_.front());
  }
  // Finish() outside the lock: OnDone() (and the delete) may follow at once.
  // The stream's place among --max-streams is free once its end is decided.
  void end(std::unique_lock<std::mutex>& lock, const grpc::Status& status) {
    ended_ = true;
    slot_.reset();
    lock.unlock();
    this->Finish(status);
  }

  std::mutex mu_;
  bool ended_ = false, writing_ = false, last_ = false, cancelled_ = false;
  std::deque<Message> queue_;
  std::optional<SimulationService::StreamSlot> slot_;
};

class SimulationService::WatchStream final : public PumpedStream<v1::JobUpdate> {
 public:
  WatchStream(SimulationService& service, grpc::CallbackServerContext* ctx, const v1::WatchJobRequest& req)
      : PumpedStream(service, ctx), job_id_(req.job_id()) {
    grpc::Status refusal = service.authorize(ctx);
    if (refusal.ok()) refusal = to_grpc(check_request(req));
    begin("WatchJob", refusal, job_id_);
  }

  Clock::time_point poll() override {
    if (!idle()) return Clock::time_point::max();
    v1::Job job;
    std::vector<v1::ImpactEvent> new_impacts;
    // At most kImpactsPerPoll impacts a poll: a reader that is behind holds
    // that many updates, not one per impact of the job (the next poll, once
    // they are written, takes the next ones).
    if (!service_.jobs_.wait_for_change(job_id_, version_, impacts_, std::chrono::milliseconds(0), job, new_impacts,
                                        kImpactsPerPoll)) {
      fail("WatchJob", grpc::Status(grpc::StatusCode::NOT_FOUND, "no job " + quoted(job_id_)));
      return Clock::time_point::max();
    }
    std::deque<v1::JobUpdate> out;
    for (const v1::ImpactEvent& ev : new_impacts) {
      v1::JobUpdate& u = out.emplace_back();
      *u.mutable_job() = job;
      *u.mutable_impact() = ev;
    }
    const auto now = Clock::now();
    const bool done = terminal(job.state()) && new_impacts.size() < kImpactsPerPoll;
    // Polled again at least every second (a shared store's copy is read
    // again every 5 s), or when a held-back update is due.
    Clock::time_point due = now + std::chrono::seconds(1);
    if (version_ != sent_version_) {
      if (done || !new_impacts.empty() || now - last_sent_ >= kWatchInterval) {
        *out.emplace_back().mutable_job() = job;
        sent_version_ = version_;
        last_sent_ = now;
      } else {
        due = last_sent_ + kWatchInterval;
      }
    }
    return send(std::move(out), done) ? due : Clock::time_point::max();
  }

 private:
  static constexpr std::size_t kImpactsPerPoll = 64;
  const std::string job_id_;
  std::uint64_t version_ = 0, sent_version_ = 0;
  std::size_t impacts_ = 0;
  Clock::time_point last_sent_ = Clock::now() - kWatchInterval;
};

class SimulationService::ResultStream final : public PumpedStream<v1::ResultChunk> {
 public:
  ResultStream(SimulationService& service, grpc::CallbackServerContext* ctx, const v1::GetResultRequest& req)
      : PumpedStream(service, ctx), req_(req) {
    grpc::Status refusal = service.authorize(ctx);
    if (refusal.ok()) refusal = to_grpc(check_request(req));
    // A waiting stream is polled when its job changes.
    begin("GetResult", refusal, req_.wait() ? req_.job_id() : std::string());
  }

  // One message per poll: the summary, the scenario, the impacts, then the
  // samples in chunks cut from the shared result itself (a reader holds one
  // chunk of its own at a time, never a copy of the result, thinned with
  // sample_every > 1 or not).
  Clock::time_point poll() override {
    constexpr auto kNever = Clock::time_point::max();
    if (!idle()) return kNever;
    std::deque<v1::ResultChunk> out(1);
    v1::ResultChunk& chunk = out.front();
    switch (step_) {
      case Step::summary:
        // Waiting: the job's state as a watcher reads it (a shared store's
        // job from its shared copy, which the replicas' notices refresh, not
        // a database read per poll) until it has ended; polled again when
        // the job changes, or within a second. A client gone is seen by send().
        if (req_.wait() && !seen_end_) {
          v1::Job job;
          std::vector<v1::ImpactEvent> impacts;
          if (!service_.jobs_.wait_for_change(req_.job_id(), version_, impacts_, std::chrono::milliseconds(0), job,
                                              impacts, 0)) {  // the result brings them
            fail("GetResult", Status::error(Code::not_found, "no job " + quoted(req_.job_id())));
            return kNever;
          }
          if (!terminal(job.state())) return send({}, false) ? Clock::now() + std::chrono::seconds(1) : kNever;
          seen_end_ = true;
        }
        if (Status s = service_.jobs_.result(req_.job_id(), result_); !s.ok()) {
          if (req_.wait() && s.code == Code::failed_precondition) {
            seen_end_ = false;  // the result's reader has not seen the end yet: asked again
            return send({}, false) ? Clock::now() + std::chrono::seconds(1) : kNever;
          }
          fail("GetResult", s);
          return kNever;
        }
        *chunk.mutable_summary() = result_->summary();
        advance();
        break;
      case Step::scenario:
        if (Status s = service_.jobs_.scenario(req_.job_id(), *chunk.mutable_scenario()); !s.ok()) {
          fail("GetResult", s);
          return kNever;
        }
        advance();
        break;
      case Step::impacts:
        *chunk.mutable_impacts()->mutable_events() = result_->impacts();
        advance();
        break;
      case Step::samples:
        next_samples(chunk);
        break;
      case Step::done:
        out.clear();
        break;
    }
    send(std::move(out), step_ == Step::done);
    return kNever;  // woken when the write is done
  }

 protected:
  // The samples (and the impacts before them) are cut from the result in
  // memory: written on from OnWriteDone().
  bool follow_on(v1::ResultChunk& next) override {
    if (step_ == Step::impacts) {
      *next.mutable_impacts()->mutable_events() = result_->impacts();
      advance();
      return true;
    }
    if (step_ != Step::samples) return false;
    next_samples(next);
    return true;
  }
  bool follows_last() const override { return step_ == Step::done; }

 private:
  enum class Step { summary, scenario, impacts, samples, done };
  void next_samples(v1::ResultChunk& chunk) {
    const v1::SampleColumns& all = result_->columns();
    const int n = rows();
    const std::size_t row_bytes = (4 * static_cast<std::size_t>(all.dof()) + 10) * sizeof(double);
    const int per_chunk = static_cast<int>(std::max<std::size_t>(1, kChunkBytes / row_bytes));
    const int end = std::min(n, begin_ + per_chunk);
    // Thinned or not, a chunk is cut from the shared result itself.
    if (req_.sample_every() > 1) {
      schema::thinned_slice(all, req_.sample_every(), begin_, end, *chunk.mutable_samples());
    } else {
      schema::slice(all, begin_, end, *chunk.mutable_samples());
    }
    begin_ = end;
    if (begin_ >= n) advance();
  }
  // The rows this reader gets: every one, or every k-th and the last.
  int rows() const {
    return req_.sample_every() > 1 ? schema::thinned_rows(result_->columns(), req_.sample_every())
                                   : schema::rows(result_->columns());
  }
  // To the next step with something to write (the result is loaded).
  void advance() {
    while (step_ != Step::done) {
      step_ = static_cast<Step>(static_cast<int>(step_) + 1);
      if (step_ == Step::scenario && req_.include_scenario()) return;
      if (step_ == Step::impacts && result_->impacts_size() > 0) return;
      if (step_ == Step::samples && req_.include_samples() && rows() > 0) return;
    }
  }

  const v1::GetResultRequest req_;
  std::uint64_t version_ = 0;  // waiting: the job's version and impacts read so far
  std::size_t impacts_ = 0;
  bool seen_end_ = false;
  Step step_ = Step::summary;
  std::shared_ptr<const v1::Result> result_;
  int begin_ = 0;
};

SimulationService::SimulationService(JobManager& jobs, std::string token, Limits limits, const Logger* log,
                                     int pump_threads)
    : jobs_(jobs), token_(std::move(token)), limits_(limits), log_(log), pump_(pump_threads) {
  jobs_.set_change_hook([this](const std::string& job_id) { pump_.changed(job_id); });
}

SimulationService::~SimulationService() {
  jobs_.set_change_hook(nullptr);
  pump_.stop();
}

grpc::ServerWriteReactor<v1::JobUpdate>* SimulationService::WatchJob(grpc::CallbackServerContext* ctx,
                                                                     const v1::WatchJobRequest* req) {
  return new WatchStream(*this, ctx, *req);
}

grpc::ServerWriteReactor<v1::ResultChunk>* SimulationService::GetResult(grpc::CallbackServerContext* ctx,
                                                                        const v1::GetResultRequest* req) {
  return new ResultStream(*this, ctx, *req);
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
  if (s.ok()) out->set_scenario_hash(scenario_hash(converted, req->stream()));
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
  std::optional<int> jobs_from;
  if (req->include_jobs()) jobs_from = req->jobs_from();
  return finish(ctx, "GetSweep", jobs_.get_sweep(req->sweep_id(), *out, jobs_from, req->progress_only(), req->page_rows_only()));
}

}  // namespace impactsim::server
