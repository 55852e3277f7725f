// The gRPC face of the job manager: impactsim.v1.Simulation. Unary calls
// use the sync API (a thread each while they run); the two streams,
// WatchJob and GetResult, the callback API: an open stream holds no thread,
// its writes are made by the streams' pump (watch_pump.hpp).
#pragma once

#include <atomic>
#include <string>

#include "impactsim/v1/service.grpc.pb.h"
#include "job_manager.hpp"
#include "log.hpp"
#include "watch_pump.hpp"

namespace impactsim::server {

class SimulationService final
    : public v1::Simulation::WithCallbackMethod_WatchJob<v1::Simulation::WithCallbackMethod_GetResult<v1::Simulation::Service>> {
 public:
  // An empty token disables authentication. `log` (may be null) gets, at
  // debug, every refused call.
  // `pump_threads`: the threads that make every open stream's writes and
  // its store reads (a result loaded, another replica's job read): a slow
  // read holds one of them.
  SimulationService(JobManager& jobs, std::string token, Limits limits, const Logger* log = nullptr,
                    int pump_threads = 4);
  ~SimulationService() override;

  grpc::Status SubmitScenario(grpc::ServerContext*, const v1::SubmitScenarioRequest*, v1::Job*) override;
  grpc::Status GetJob(grpc::ServerContext*, const v1::GetJobRequest*, v1::Job*) override;
  grpc::ServerWriteReactor<v1::JobUpdate>* WatchJob(grpc::CallbackServerContext*,
                                                    const v1::WatchJobRequest*) override;
  grpc::ServerWriteReactor<v1::ResultChunk>* GetResult(grpc::CallbackServerContext*,
                                                       const v1::GetResultRequest*) override;
  grpc::Status CancelJob(grpc::ServerContext*, const v1::CancelJobRequest*, v1::Job*) override;
  grpc::Status ListJobs(grpc::ServerContext*, const v1::ListJobsRequest*, v1::ListJobsResponse*) override;
  grpc::Status ValidateScenario(grpc::ServerContext*, const v1::Scenario*, v1::ValidationReport*) override;
  grpc::Status EvaluateState(grpc::ServerContext*, const v1::EvaluateStateRequest*,
                             v1::EvaluateStateResponse*) override;
  grpc::Status SubmitSweep(grpc::ServerContext*, const v1::SubmitSweepRequest*, v1::Sweep*) override;
  grpc::Status GetSweep(grpc::ServerContext*, const v1::GetSweepRequest*, v1::Sweep*) override;

 private:
  template <class Message>
  friend class PumpedStream;
  class WatchStream;
  class ResultStream;

  grpc::Status authorize(const grpc::ServerContextBase* ctx) const;
  // respond(), and the refusal in the debug log.
  grpc::Status finish(grpc::ServerContextBase* ctx, const char* rpc, const Status& status) const;
  grpc::Status finish(grpc::ServerContextBase* ctx, const char* rpc, grpc::Status status) const;

  // A stream's place among limits_.max_streams, held while it is open;
  // false (and nothing held) when they are all taken.
  class StreamSlot {
   public:
    StreamSlot(std::atomic<std::size_t>& open, std::size_t limit) : open_(open) {
      held_ = open_.fetch_add(1) < limit;
      if (!held_) open_.fetch_sub(1);
    }
    ~StreamSlot() {
      if (held_) open_.fetch_sub(1);
    }
    StreamSlot(const StreamSlot&) = delete;
    StreamSlot& operator=(const StreamSlot&) = delete;
    bool held() const { return held_; }

   private:
    std::atomic<std::size_t>& open_;
    bool held_ = false;
  };
  grpc::Status streams_exhausted(grpc::ServerContextBase* ctx, const char* rpc) const;

  JobManager& jobs_;
  std::string token_;
  Limits limits_;
  const Logger* log_;
  std::atomic<std::size_t> open_streams_{0};
  WatchPump pump_;  // after open_streams_: streams end before the count goes
};

// The trailing metadata entry `impactsim-draining: 1` marks the UNAVAILABLE
// that a draining server answers new work with: retrying that server is
// pointless, another one may take the work. Clients read this, never the
// message (README, API).
inline constexpr char kDrainingTrailer[] = "impactsim-draining";

// Job manager status → gRPC status; INVALID_ARGUMENT lists every issue.
grpc::Status to_grpc(const Status& status);
// The same, with the status's reason attached to `ctx` as trailing metadata.
grpc::Status respond(grpc::ServerContextBase* ctx, const Status& status);

}  // namespace impactsim::server
