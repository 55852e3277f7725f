#include "grpc_client.hpp"

#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <sstream>

#include "exit_codes.hpp"

namespace impactsim::client {

namespace {

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The TLS files' contents (empty without TLS).
grpc::SslCredentialsOptions ssl_options(const Connection& c) {
  grpc::SslCredentialsOptions ssl;
  if (c.tls_ca.empty()) return ssl;
  ssl.pem_root_certs = read_file(c.tls_ca);
  if (!c.tls_cert.empty()) {
    ssl.pem_cert_chain = read_file(c.tls_cert);
    ssl.pem_private_key = read_file(c.tls_key);
  }
  return ssl;
}

std::shared_ptr<grpc::ChannelCredentials> credentials_from(const Connection& c,
                                                           const grpc::SslCredentialsOptions& ssl) {
  return c.tls_ca.empty() ? grpc::InsecureChannelCredentials() : grpc::SslCredentials(ssl);
}

}  // namespace

std::shared_ptr<grpc::Channel> shared_channel(const Connection& c) {
  const grpc::SslCredentialsOptions ssl = ssl_options(c);
  // Lengths first, so that no two sets of parts make the same key.
  std::string key;
  for (const std::string* part : {&c.server, &ssl.pem_root_certs, &ssl.pem_cert_chain, &ssl.pem_private_key})
    key += std::to_string(part->size()) + ':' + *part;
  key += c.tls_ca.empty() ? "plain" : "tls";
  static std::mutex mu;
  // Never destroyed (see the header): reachable from here until the exit.
  static auto* channels = new std::map<std::string, std::shared_ptr<grpc::Channel>>();
  const std::lock_guard<std::mutex> lock(mu);
  std::shared_ptr<grpc::Channel>& channel = (*channels)[key];
  // A kept channel whose connection failed waits out a backoff (1 s,
  // growing to 120 s) before it tries again, and fails every call until
  // then: a new Client gets a new channel, which tries at once (its own
  // subchannel: none shared with the failed one), as it did before channels
  // were kept. The old one ends with its last Client.
  if (!channel || channel->GetState(false) == GRPC_CHANNEL_TRANSIENT_FAILURE) {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    args.SetMaxReceiveMessageSize(64 << 20);
    args.SetMaxSendMessageSize(64 << 20);
    // pick_first: every call of a command reaches the same server, so that a
    // job is always asked for where it runs (sweeps over several servers
    // use a channel per server instead).
    args.SetLoadBalancingPolicyName("pick_first");
    channel = grpc::CreateCustomChannel(c.server, credentials_from(c, ssl), args);
  }
  return channel;
}

bool server_draining(const grpc::ClientContext& ctx) {
  const auto& trailers = ctx.GetServerTrailingMetadata();
  const auto it = trailers.find("impactsim-draining");
  return it != trailers.end() && it->second == "1";
}

int report(const grpc::Status& st, const Connection& c, std::ostream& err, bool draining) {
  switch (st.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
      if (draining) {
        err << "error: the server at " << c.server << " is shutting down (" << st.error_message()
            << ") — it takes no new work: retry once it is back, or pass another --server\n";
        return kExitUnreachable;
      }
      // The server's own answer when its job store failed (its UNAVAILABLE
      // messages all begin so: server/src/job_manager*.cpp), not a server
      // that is not there
      // (review: it said "no server at ...; start impactsim-server").
      if (st.error_message().rfind("the job store ", 0) == 0) {
        err << "error: the server at " << c.server << " could not use its job store (" << st.error_message()
            << ") — retry later (--retries)\n";
        return kExitUnreachable;
      }
      err << "error: no server at " << c.server << " (" << st.error_message()
          << ") — start impactsim-server, pass --server, or use --local\n";
      return kExitUnreachable;
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      err << "error: " << c.server << " did not answer within " << c.timeout
          << " s (--rpc-timeout)\n";
      return kExitUnreachable;
    case grpc::StatusCode::INVALID_ARGUMENT:
      err << "error: " << st.error_message() << "\n";
      return kExitInvalidInput;
    case grpc::StatusCode::UNAUTHENTICATED:
      err << "error: " << st.error_message() << "\n";
      return kExitInvalidInput;
    case grpc::StatusCode::NOT_FOUND:
    case grpc::StatusCode::FAILED_PRECONDITION:  // a key used for another scenario, a result not there yet
    case grpc::StatusCode::PERMISSION_DENIED:
      err << "error: " << st.error_message() << "\n";
      return kExitInvalidInput;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:  // the queue is full: the server cannot take it now
      err << "error: " << st.error_message() << "\n";
      return kExitUnreachable;
    default:
      err << "error: " << st.error_message() << " (" << static_cast<int>(st.error_code()) << ")\n";
      return kExitJobFailed;
  }
}

}  // namespace impactsim::client
