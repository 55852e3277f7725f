// impactctl's gRPC client: its channels (one per server and TLS files, shared by a process's Clients), retries (and the draining trailer that stops them), and what a failed call means for the exit code.
#include "grpc_client.hpp"
#include "exit_codes.hpp"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <sstream>
#include <thread>

#include "impactsim/v1/service.grpc.pb.h"
#include "support/certificates.hpp"
#include "support/process.hpp"
#include "support/server_fixture.hpp"
#include "support/server_process.hpp"

namespace {

using namespace impactsim::testing::process_tests;
using namespace impactsim::client;


// A stand-in server that refuses every GetJob and SubmitScenario with
// UNAVAILABLE, the given message and, if `draining`, impactsim-server's
// draining trailer: the client's retry decision shows as the number of calls.
class RefusingServer final : public impactsim::v1::Simulation::Service {
 public:
  RefusingServer(std::string message, bool draining) : message_(std::move(message)), draining_(draining) {
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(this);
    server_ = builder.BuildAndStart();
  }
  ~RefusingServer() override { server_->Shutdown(std::chrono::system_clock::now()); }

  grpc::Status GetJob(grpc::ServerContext* ctx, const impactsim::v1::GetJobRequest*,
                      impactsim::v1::Job*) override {
    return refuse(ctx);
  }
  grpc::Status SubmitScenario(grpc::ServerContext* ctx, const impactsim::v1::SubmitScenarioRequest*,
                              impactsim::v1::Job*) override {
    return refuse(ctx);
  }

  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  int calls() const { return calls_; }

 private:
  grpc::Status refuse(grpc::ServerContext* ctx) {
    ++calls_;
    if (draining_) ctx->AddTrailingMetadata("impactsim-draining", "1");
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, message_);
  }

  std::string message_;
  bool draining_;
  int port_ = 0;
  std::atomic<int> calls_{0};
  std::unique_ptr<grpc::Server> server_;
};

void write_file(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

TEST(SharedChannel, TheClientsOfOneServerAndOneSetOfTlsFilesShareAChannelAndAnyOtherGetsItsOwn) {
  using impactsim::client::Client;
  using impactsim::client::Connection;
  Connection a;
  a.server = "127.0.0.1:1";
  Connection a_again = a;
  a_again.token = "other-token";  // per call, not per channel
  a_again.retries = 0;
  Connection b = a;
  b.server = "127.0.0.1:2";
  const Client first(a), second(a_again), other(b);
  EXPECT_EQ(first.channel(), second.channel());
  EXPECT_NE(first.channel(), other.channel());
  EXPECT_EQ(Client(b).channel(), other.channel()) << "kept after its Client ended";

  // TLS: the files' contents make the key. Plaintext and TLS to one server
  // differ; the same files share; a file rewritten in place (a rotated
  // certificate) gets a channel of its own.
  const std::string dir = impactsim::testing::make_temp_dir();
  write_file(dir + "/ca.pem", "-----BEGIN CERTIFICATE-----\nAAAA\n-----END CERTIFICATE-----\n");
  Connection tls = a;
  tls.tls_ca = dir + "/ca.pem";
  const Client secured(tls);
  EXPECT_NE(secured.channel(), first.channel());
  EXPECT_EQ(Client(tls).channel(), secured.channel());
  write_file(dir + "/ca.pem", "-----BEGIN CERTIFICATE-----\nBBBB\n-----END CERTIFICATE-----\n");
  EXPECT_NE(Client(tls).channel(), secured.channel());
  std::filesystem::remove_all(dir);
}

// A server stopped, its port asked while it is down (the kept channel's
// connection fails and backs off, 1 s at first and growing), the server
// started again on that port: a new Client gets a new channel and reaches
// the server within two quick retries (0.3 s), without waiting out the
// backoff; the Client after it shares that channel again.
TEST(SharedChannel, AKeptChannelReachesItsServerAgainAfterARestartOnTheSamePort) {
  const std::string dir = impactsim::testing::make_temp_dir();
  impactsim::client::Connection c;
  c.retries = 0;
  c.timeout = 5.0;
  auto list_jobs = [&c] {
    const impactsim::client::Client client(c);
    impactsim::v1::ListJobsRequest req;
    impactsim::v1::ListJobsResponse resp;
    return std::make_pair(client.call(&impactsim::v1::Simulation::Stub::ListJobs, req, &resp), client.channel());
  };
  std::shared_ptr<grpc::Channel> first;
  {
    ServerProcess server(kServer, dir, {"--no-dds"});
    ASSERT_TRUE(server.started()) << server.log();
    c.server = server.address();
    auto [st, channel] = list_jobs();
    ASSERT_TRUE(st.ok()) << st.error_message();
    first = channel;
    ASSERT_EQ(server.stop(SIGTERM), 0) << server.log();
  }
  const grpc::Status down = list_jobs().first;
  EXPECT_EQ(down.error_code(), grpc::StatusCode::UNAVAILABLE) << down.error_message();
  ServerProcess again(kServer, dir, {"--no-dds", "--listen", c.server});
  if (!again.started() && again.log().find("cannot listen") != std::string::npos)
    GTEST_SKIP() << "the port was taken while the server was down: " << again.log();
  ASSERT_TRUE(again.started()) << again.log();
  c.retries = 2;
  auto [up, replaced] = list_jobs();
  EXPECT_TRUE(up.ok()) << up.error_message();
  EXPECT_NE(replaced, first);
  EXPECT_EQ(list_jobs().second, replaced);
  EXPECT_EQ(again.stop(SIGTERM), 0) << again.log();
  std::filesystem::remove_all(dir);
}

// Review: a key reused with another scenario (FAILED_PRECONDITION) exited 1,
// "the job failed", where nothing ran; a full queue too. Each status's exit
// code, as docs/cli.md's table has them.
TEST(RemoteReport, EveryStatusHasTheExitCodeOfItsKind) {
  Connection c;
  const struct {
    grpc::StatusCode code;
    int exit;
  } cases[] = {
      {grpc::StatusCode::INVALID_ARGUMENT, kExitInvalidInput}, {grpc::StatusCode::NOT_FOUND, kExitInvalidInput},
      {grpc::StatusCode::FAILED_PRECONDITION, kExitInvalidInput}, {grpc::StatusCode::UNAUTHENTICATED, kExitInvalidInput},
      {grpc::StatusCode::PERMISSION_DENIED, kExitInvalidInput}, {grpc::StatusCode::UNAVAILABLE, kExitUnreachable},
      {grpc::StatusCode::DEADLINE_EXCEEDED, kExitUnreachable}, {grpc::StatusCode::RESOURCE_EXHAUSTED, kExitUnreachable},
      {grpc::StatusCode::INTERNAL, kExitJobFailed},         {grpc::StatusCode::DATA_LOSS, kExitJobFailed},
  };
  for (const auto& k : cases) {
    std::ostringstream err;
    EXPECT_EQ(report(grpc::Status(k.code, "why"), c, err), k.exit) << static_cast<int>(k.code);
    EXPECT_NE(err.str().find("error: "), std::string::npos);
  }
}

TEST(RemoteDraining, TheDrainingTrailerStopsTheRetriesWhateverTheMessage) {
  RefusingServer server("going away", /*draining=*/true);
  ASSERT_NE(server.address(), "127.0.0.1:0");
  auto r = run_command(kCtl + " --server " + server.address() + " --retries 3 status j-1");
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_EQ(server.calls(), 1) << "a draining server is not asked again";
  EXPECT_NE(r.err.find("is shutting down (going away)"), std::string::npos) << r.err;
  r = run_command(kCtl + " --server " + server.address() + " --retries 3 submit " + kExamples +
                  "/paper-baseline.yaml");
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_EQ(server.calls(), 2);
}

// A server whose job store failed (UNAVAILABLE from the server itself) is
// retried, and then named as such, not as a server that is not there
// (review: "no server at ... start impactsim-server").
TEST(RemoteReport, AServerWhoseStoreFailedIsRetriedAndNamedAsSuch) {
  RefusingServer server("the job store could not be written: canceling statement due to statement timeout",
                        /*draining=*/false);
  ASSERT_NE(server.address(), "127.0.0.1:0");
  const auto r = run_command(kCtl + " --server " + server.address() + " --retries 2 submit " +
                             kExamples + "/paper-baseline.yaml");
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_EQ(server.calls(), 3) << "retried";
  EXPECT_NE(r.err.find("error: the server at " + server.address() + " could not use its job store (the job store "
                       "could not be written: canceling statement due to statement timeout) — retry later"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find("no server at"), std::string::npos) << r.err;
}

TEST(RemoteDraining, WithoutTheTrailerTheWordsShuttingDownAreRetriedLikeAnyUnavailable) {
  RefusingServer server("the server is shutting down", /*draining=*/false);
  ASSERT_NE(server.address(), "127.0.0.1:0");
  const auto r = run_command(kCtl + " --server " + server.address() + " --retries 3 status j-1");
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_EQ(server.calls(), 4) << "the first call and 3 retries";
}

TEST(RemoteDraining, ARealDrainingServerIsNotRetried) {
  const std::string dir = impactsim::testing::make_temp_dir();
  ServerProcess server(kServer, dir, {"--no-dds", "--max-duration", "100000", "--max-steps", "1e9",
                                      "--grace-period", "60", "--log-level", "debug"});
  ASSERT_TRUE(server.started()) << server.log();
  const std::string ctl = kCtl + " --server " + server.address();
  const auto long_job = run_command(ctl + " submit - --set simulation.duration=20000 --set simulation.sample_every=10000",
                                    "trajectory: {bang_bang: {acceleration: [3, -2]}}\ncontroller: {preset: baseline}\n");
  ASSERT_EQ(long_job.exit_code, 0) << long_job.err;
  const std::string id = long_job.out.substr(0, long_job.out.find('\n'));
  ::kill(server.pid(), SIGTERM);  // drains: the running job keeps the server up for its grace period
  auto health = run_command(ctl + " health");
  for (int i = 0; i < 1000 && health.exit_code == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    health = run_command(ctl + " health");
  }
  ASSERT_EQ(health.exit_code, 1) << "NOT_SERVING: " << health.out << health.err;
  const auto refused = run_command(ctl + " --retries 5 submit " + kExamples + "/paper-baseline.yaml");
  EXPECT_EQ(refused.exit_code, 3) << refused.err;
  EXPECT_NE(refused.err.find("is shutting down"), std::string::npos) << refused.err;
  EXPECT_EQ(run_command(ctl + " cancel " + id).exit_code, 0);
  EXPECT_EQ(server.stop(SIGTERM), 0) << server.log();
  // The server saw the submission once (its debug log lists each refusal).
  const std::string log = server.log();
  std::size_t refusals = 0;
  for (std::size_t at = log.find("SubmitScenario refused"); at != std::string::npos;
       at = log.find("SubmitScenario refused", at + 1))
    ++refusals;
  EXPECT_EQ(refusals, 1u) << log;
  std::filesystem::remove_all(dir);
}

TEST(RemoteUnreachable, NoServerExitsThreeAndSaysWhatToDo) {
  // Port 1 on loopback: nothing listens there.
  const auto r = run_command(kCtl + " --server 127.0.0.1:1 --retries 1 status x");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("no server at 127.0.0.1:1"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("start impactsim-server"), std::string::npos);
}

TEST(RemoteUnreachable, TokenErrorsExitTwo) {
  const std::string dir = impactsim::testing::make_temp_dir();
  ServerProcess server(kServer, dir, {"--token", "t0k"});
  ASSERT_TRUE(server.started());
  auto r = run_command(kCtl + " --server " + server.address() + " list");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("needs a token"), std::string::npos) << r.err;
  r = run_command("IMPACTSIM_TOKEN=t0k " + kCtl + " --server " + server.address() + " list");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  // watch looks its job up first: a refusal is not "no server" (review:
  // it said so, and then waited on DDS until its timeout).
  r = run_command(kCtl + " --server " + server.address() + " watch j-1 --timeout 30 --dds-domain 197");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("refused to look up job j-1: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("needs a token"), std::string::npos) << r.err;
  std::filesystem::remove_all(dir);
}

}  // namespace
