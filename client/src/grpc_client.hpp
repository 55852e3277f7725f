// impactctl's gRPC client: the channel (TLS, bearer token), unary calls with
// bounded retries, and what a failed call means for the exit code. Only the
// remote commands include it (gRPC headers cost compile time).
#pragma once

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>
#include <iosfwd>
#include <memory>
#include <thread>

#include "connection.hpp"
#include "impactsim/v1/service.grpc.pb.h"

namespace impactsim::client {

// The server's signal that it is shutting down (impactsim-server's
// kDrainingTrailer): trailing metadata `impactsim-draining: 1`.
bool server_draining(const grpc::ClientContext& ctx);

// The channel to c's server (TLS when a CA is given, with a client
// certificate for mTLS, else plaintext) with c's TLS files, one per process for each
// server and set of files (their contents, so that a rotated certificate
// gets a channel of its own), shared by every Client of the process and
// never torn down: the last channel's teardown quiesces gRPC's event
// engine, whose threads' wake-up makes abseil measure the CPU's frequency
// by sleeping (1 + 2 ms on a machine without cpufreq), and a command
// would wait for that before it exits. A command that makes a Client per
// job (ci, a suite's runs) shares one connection. A kept channel whose
// connection failed (TRANSIENT_FAILURE) is replaced for the next Client,
// so that the Client's own retries, not gRPC's reconnection backoff,
// decide how long it tries.
std::shared_ptr<grpc::Channel> shared_channel(const Connection& c);

class Client {
 public:
  explicit Client(const Connection& c) : c_(c), channel_(shared_channel(c)) {
    stub_ = v1::Simulation::NewStub(channel_);
  }

  void prepare(grpc::ClientContext& ctx, double timeout) const {
    if (timeout > 0 && timeout <= kMaxSeconds)  // the options and suite fields are checked against it
      ctx.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::microseconds(static_cast<long long>(timeout * 1e6)));
    if (!c_.token.empty()) ctx.AddMetadata("authorization", "Bearer " + c_.token);
  }

  // A unary call with bounded retries on UNAVAILABLE (exponential backoff),
  // except from a draining server: it will not take the work however often
  // it is asked. draining() tells which the last call met.
  template <typename Req, typename Resp, typename Method>
  grpc::Status call(Method method, const Req& req, Resp* resp) const {
    grpc::Status st;
    double backoff = 0.1;
    draining_ = false;
    for (int attempt = 0; attempt <= std::max(c_.retries, 0); ++attempt) {  // one attempt at least
      grpc::ClientContext ctx;
      prepare(ctx, c_.timeout);
      st = (stub_.get()->*method)(&ctx, req, resp);
      if (st.error_code() != grpc::StatusCode::UNAVAILABLE) return st;
      if (server_draining(ctx)) {
        draining_ = true;
        return st;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(backoff * 1000)));
      backoff = std::min(backoff * 2, 2.0);
    }
    return st;
  }
  bool draining() const { return draining_; }

  v1::Simulation::Stub& stub() { return *stub_; }
  const Connection& connection() const { return c_; }
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }

 private:
  const Connection& c_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Simulation::Stub> stub_;
  mutable bool draining_ = false;
};

// gRPC failure → message and exit code, saying what to do next. `draining`:
// the server said it is shutting down (Client::draining()).
int report(const grpc::Status& st, const Connection& c, std::ostream& err, bool draining = false);

}  // namespace impactsim::client
