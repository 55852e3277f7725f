// The web view's server in-process: a JobManager on an in-memory store, the
// live publisher feeding a LiveHub, and cpp-httplib's client (an independent
// peer of the view's own HTTP front) on loopback.
#include "web_server.hpp"

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <thread>
#include <vector>

#include "impactsim/core/paper_scenario.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "support/loopback_socket.hpp"

namespace impactsim::server {
namespace {

using namespace std::chrono_literals;
using google::protobuf::Struct;

constexpr auto kPatience = 60s;  // bound on every wait; never a timing assertion

Struct parse(const std::string& json) {
  Struct s;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, &s).ok()) << json.substr(0, 300);
  return s;
}

class WebServerTest : public ::testing::Test {
 protected:
  void start(WebOptions options = {}, LiveHubOptions hub_options = {}) {
    std::string error;
    store_ = JobStore::open(":memory:", error);
    ASSERT_TRUE(store_) << error;
    hub_ = std::make_shared<LiveHub>(hub_options);
    publisher_ = std::make_unique<LivePublisher>(std::vector<std::shared_ptr<LiveSink>>{hub_});
    JobManagerOptions jo;
    jo.workers = 2;
    jobs_ = std::make_unique<JobManager>(*store_, jo, publisher_.get());
    jobs_->start();
    web_ = std::make_unique<WebServer>(*jobs_, *hub_, options);
    ASSERT_TRUE(web_->start(error)) << error;
    client_ = std::make_unique<httplib::Client>("127.0.0.1", web_->port());
    client_->set_read_timeout(60, 0);
  }
  void TearDown() override {
    if (web_) web_->stop();
    if (jobs_) jobs_->drain(0ms);
  }
  std::string submit(v1::Scenario scenario) {
    v1::Job job;
    const Status st = jobs_->submit(scenario, "", job);
    EXPECT_TRUE(st.ok()) << st.message << ": " << (st.issues.empty() ? "" : st.issues[0].path + " " + st.issues[0].message);
    return job.job_id();
  }
  v1::Job wait_finished(const std::string& id) {
    v1::Job job;
    const auto until = std::chrono::steady_clock::now() + kPatience;
    while (std::chrono::steady_clock::now() < until) {
      jobs_->get(id, job);
      if (job.state() == v1::JOB_STATE_SUCCEEDED || job.state() == v1::JOB_STATE_FAILED) break;
      std::this_thread::sleep_for(10ms);
    }
    return job;
  }
  static v1::Scenario paper() { return schema::to_proto(core::paper_scenario(core::Preset::proposed)); }

  std::unique_ptr<JobStore> store_;
  std::shared_ptr<LiveHub> hub_;
  std::unique_ptr<LivePublisher> publisher_;
  std::unique_ptr<JobManager> jobs_;
  std::unique_ptr<WebServer> web_;
  std::unique_ptr<httplib::Client> client_;
};

TEST(WebAddress, HostAndPortOfTheListenAddress) {
  std::string host;
  int port = -1;
  ASSERT_TRUE(split_host_port("127.0.0.1:8080", host, port));
  EXPECT_EQ(host, "127.0.0.1");
  EXPECT_EQ(port, 8080);
  ASSERT_TRUE(split_host_port("[::1]:0", host, port));
  EXPECT_EQ(host, "::1");
  EXPECT_EQ(port, 0);
  for (const char* bad : {"", "8080", "127.0.0.1:", ":80", "127.0.0.1:http", "127.0.0.1:70000", "h:-1"})
    EXPECT_FALSE(split_host_port(bad, host, port)) << bad;
}

TEST(WebAddress, LoopbackAddressesAreTheOnlyOnesWithoutAWarning) {
  for (const char* local : {"127.0.0.1:50051", "127.1.2.3:0", "[::1]:80", "localhost:80", "unix:/tmp/s"})
    EXPECT_TRUE(is_loopback_address(local)) << local;
  for (const char* open : {"0.0.0.0:50051", "[::]:80", "10.0.0.1:1", "dns:///x:1", "128.0.0.1:5", "example.org:80"})
    EXPECT_FALSE(is_loopback_address(open)) << open;
}

TEST_F(WebServerTest, TheTokenIsNeededEverywhereByHeaderOrByCookie) {
  WebOptions with_token;
  with_token.token = "s3cret";
  start(with_token);
  for (const char* path : {"/", "/app.js", "/api/jobs", "/api/events", "/api/jobs/x"}) {
    auto res = client_->Get(path);
    ASSERT_TRUE(res) << path;
    EXPECT_EQ(res->status, 401) << path;
    EXPECT_NE(res->body.find("needs a token"), std::string::npos);
  }
  EXPECT_EQ(client_->Get("/api/jobs", {{"Authorization", "Bearer wrong"}})->status, 401);
  EXPECT_EQ(client_->Get("/?token=wrong")->status, 401);
  EXPECT_EQ(client_->Get("/api/jobs", {{"Authorization", "Bearer s3cret"}})->status, 200);
  // /?token=T: a cookie, and the token leaves the address bar.
  auto login = client_->Get("/?token=s3cret");
  ASSERT_TRUE(login);
  EXPECT_EQ(login->status, 303);
  EXPECT_EQ(login->get_header_value("Location"), "/");
  const std::string cookie = login->get_header_value("Set-Cookie");
  EXPECT_NE(cookie.find("HttpOnly"), std::string::npos);
  EXPECT_NE(cookie.find("SameSite=Strict"), std::string::npos);
  EXPECT_EQ(cookie.find("s3cret"), std::string::npos);  // not in clear text
  const std::string pair = cookie.substr(0, cookie.find(';'));
  auto page = client_->Get("/", {{"Cookie", "other=1; " + pair}});
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->body.find("<script src=\"/app.js\">"), std::string::npos);
  EXPECT_EQ(client_->Get("/", {{"Cookie", pair + "00"}})->status, 401);
}

TEST_F(WebServerTest, JobsComeNewestFirstAndTheirResultIsTheManagers) {
  start();
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) ids.push_back(submit(paper()));
  for (const auto& id : ids) ASSERT_EQ(wait_finished(id).state(), v1::JOB_STATE_SUCCEEDED);
  auto res = client_->Get("/api/jobs?limit=2");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const Struct page = parse(res->body);
  const auto& jobs = page.fields().at("jobs").list_value().values();
  ASSERT_EQ(jobs.size(), 2);
  EXPECT_EQ(jobs[0].struct_value().fields().at("job_id").string_value(), ids[2]);
  EXPECT_EQ(jobs[1].struct_value().fields().at("job_id").string_value(), ids[1]);

  std::shared_ptr<const v1::Result> result;
  ASSERT_TRUE(jobs_->result(ids[0], result).ok());
  res = client_->Get("/api/jobs/" + ids[0] + "/result?points=50");
  ASSERT_EQ(res->status, 200) << res->body;
  const Struct reply = parse(res->body);
  // The summary as impactctl result --json writes it.
  EXPECT_EQ(res->body.find(schema::to_json(result->summary(), {0, true})), 11u);  // {"summary":<it>
  const auto& t = reply.fields().at("columns").struct_value().fields().at("t").list_value().values();
  EXPECT_LE(t.size(), 50);
  EXPECT_GE(t.size(), 25);
  EXPECT_EQ(t[0].number_value(), result->columns().t(0));
  EXPECT_EQ(t[t.size() - 1].number_value(), result->columns().t(result->columns().t_size() - 1));
  const auto& tau = reply.fields().at("columns").struct_value().fields().at("tau").list_value().values();
  EXPECT_EQ(tau.size(), 3 * t.size());
}

TEST_F(WebServerTest, BadParametersNameTheFieldAndTheRule) {
  start();
  const std::string id = submit(paper());
  struct Case { std::string path; int status; std::string field, words; };
  for (const Case& c : std::vector<Case>{
           {"/api/jobs?limit=0", 400, "limit", "1..1000"},
           {"/api/jobs?limit=1e3", 400, "limit", "integer"},
           {"/api/jobs?state=done", 400, "state", "queued, running"},
           {"/api/jobs/" + id + "/result?points=1", 400, "points", "2..20000"},
           {"/api/jobs/" + id + "/result?points=20001", 400, "points", "2..20000"},
           {"/api/jobs/nope", 404, "", "no job 'nope'"},
           {"/api/jobs/nope/view", 404, "", "no job"},
           {"/api/events?job=nope", 404, "", "no job"},
           {"/api/jobs/" + std::string(5000, 'x'), 404, "", "5000 bytes"},
           // Routes the view has not: JSON naming them (review: an empty body).
           {"/api/nope", 404, "", "no such route: GET '/api/nope' (the view serves GET /,"},
           {"/api/jobs/a/b", 404, "", "no such route: GET '/api/jobs/a/b'"},
           {"/" + std::string(5000, 'y'), 404, "", "5001 bytes"},
       }) {
    auto res = client_->Get(c.path);
    ASSERT_TRUE(res) << c.path;
    EXPECT_EQ(res->status, c.status) << c.path << " " << res->body;
    const Struct body = parse(res->body);
    EXPECT_NE(body.fields().at("error").string_value().find(c.words), std::string::npos) << res->body;
    if (!c.field.empty()) {
      EXPECT_EQ(body.fields().at("field").string_value(), c.field) << res->body;
    }
    EXPECT_LT(res->body.size(), 400u) << c.path;  // ids are quoted truncated, never echoed whole
  }
  // And a method it has not.
  auto del = client_->Delete("/api/jobs");
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 404);
  EXPECT_NE(parse(del->body).fields().at("error").string_value().find("no such route: DELETE '/api/jobs'"),
            std::string::npos)
      << del->body;
}

TEST_F(WebServerTest, TheViewIsTheScenarioWithItsDefaults) {
  start();
  v1::Scenario s = paper();
  s.mutable_controller()->clear_torque_limit();
  s.mutable_controller()->add_torque_limit(100);
  s.mutable_controller()->add_torque_limit(200);
  s.mutable_controller()->add_torque_limit(300);
  const std::string id = submit(s);
  auto res = client_->Get("/api/jobs/" + id + "/view");
  ASSERT_EQ(res->status, 200) << res->body;
  const Struct view = parse(res->body);
  const auto& f = view.fields();
  EXPECT_EQ(f.at("links").list_value().values_size(), 3);
  EXPECT_EQ(f.at("links").list_value().values(0).number_value(), 1.0);
  EXPECT_EQ(f.at("walls").list_value().values_size(), 1);
  EXPECT_EQ(f.at("tau_limit").list_value().values(2).number_value(), 300);
  const auto& plan = f.at("plan").list_value().values();
  ASSERT_EQ(plan.size(), 201);
  EXPECT_EQ(plan[0].list_value().values(0).number_value(), f.at("start").list_value().values(0).number_value());
  EXPECT_EQ(f.at("term_names").list_value().values(0).string_value(), "torque");
  EXPECT_EQ(f.at("publish_every").number_value(), 10);
}

// Reads an event stream until `until` says it has seen enough (or kPatience).
std::string read_events(httplib::Client& client, const std::string& path,
                        const std::function<bool(const std::string&)>& until) {
  std::string text;
  client.Get(path, [&](const char* data, std::size_t n) {
    text.append(data, n);
    return !until(text);
  });
  return text;
}

TEST_F(WebServerTest, TheEventStreamCarriesEveryStatusAndTheFollowedJobsStates) {
  start();
  v1::Scenario s = paper();
  s.mutable_stream()->set_realtime_factor(0.5);  // paced: the stream is open before it ends
  std::string id;
  std::thread submitter([&] {
    while (hub_->subscribers() == 0) std::this_thread::sleep_for(5ms);
    id = submit(s);
  });
  // Not knowing the id yet, follow the job by the only one that will exist.
  const std::string statuses = read_events(*client_, "/api/events", [](const std::string& t) {
    return t.find("\"finished\":true") != std::string::npos;
  });
  submitter.join();
  EXPECT_EQ(statuses.rfind("retry: 2000\nevent: hello\n", 0), 0u);
  EXPECT_NE(statuses.find("\"state\":\"running\""), std::string::npos);
  EXPECT_NE(statuses.find("\"state\":\"succeeded\""), std::string::npos);
  EXPECT_EQ(statuses.find("event: state"), std::string::npos);  // nobody asked for states

  const std::string followed = submit(s);
  const std::string states = read_events(*client_, "/api/events?job=" + followed, [](const std::string& t) {
    return t.find("\"finished\":true") != std::string::npos;
  });
  EXPECT_GT(std::count(states.begin(), states.end(), '\n'), 20);
  EXPECT_NE(states.find("event: state\ndata: {\"job\":\"" + followed + "\""), std::string::npos);
  EXPECT_LT(states.find("event: state"), states.find("\"finished\":true"));
}

TEST_F(WebServerTest, StreamsPastTheCapGet503AndTheOthersStillWork) {
  start({}, {1, 16});
  std::string error;
  auto taken = hub_->subscribe("", error);
  ASSERT_TRUE(taken);
  auto res = client_->Get("/api/events");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 503);
  EXPECT_NE(res->body.find("--http-max-streams 1"), std::string::npos) << res->body;
  EXPECT_EQ(res->get_header_value("Retry-After"), "5");
  EXPECT_EQ(client_->Get("/api/jobs")->status, 200);
}

TEST_F(WebServerTest, ASecondServerOnTheSamePortIsRefusedNamingTheAddress) {
  start();
  LiveHub other_hub;
  const std::string address = "127.0.0.1:" + std::to_string(web_->port());
  WebOptions same_address;
  same_address.listen = address;
  WebServer second(*jobs_, other_hub, same_address);
  std::string error;
  EXPECT_FALSE(second.start(error));
  EXPECT_NE(error.find(address), std::string::npos) << error;
  WebOptions no_port;
  no_port.listen = "localhost";
  WebServer bad(*jobs_, other_hub, no_port);
  EXPECT_FALSE(bad.start(error));
  EXPECT_NE(error.find("is not host:port"), std::string::npos) << error;
}

// Open descriptors of this process.
std::size_t open_fds() {
  std::size_t n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator("/proc/self/fd")) ++n;
  return n;
}

// Review: idle connections opened faster than the view's threads time them
// out were all accepted and queued, until the process had no descriptor
// left and gRPC stopped accepting. The view now holds at most its streams'
// connections and 8 more (the rest wait in the kernel's backlog), and
// answers again once they are gone.
TEST_F(WebServerTest, IdleConnectionsBeyondItsBoundAreNotAccepted) {
  start({}, {4, 64});  // 4 streams: 4 + 8 connections
  const std::size_t before = open_fds();
  std::vector<int> idle;
  for (int i = 0; i < 100; ++i) {
    // Not blocking: past the listen backlog a connect waits for the server.
    const int fd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<std::uint16_t>(web_->port()));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    const int rc = connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
    ASSERT_TRUE(rc == 0 || errno == EINPROGRESS) << i << ": " << std::strerror(errno);
    idle.push_back(fd);  // and sends nothing
  }
  std::this_thread::sleep_for(500ms);  // for the view to accept what it accepts
  const std::size_t accepted = open_fds() - before - idle.size();
  EXPECT_LE(accepted, 4u + 8u) << "descriptors the view took for 100 idle connections";
  for (int fd : idle) close(fd);
  EXPECT_EQ(client_->Get("/api/jobs")->status, 200);
}

// Review: cpp-httplib read a header however long, before the token was
// checked (100 MiB of headers took the server to 1.3 GB). The view's own
// front refuses a head past 8 KiB, token or not, and goes on serving.
TEST_F(WebServerTest, AHeadPastItsBoundIsRefusedBeforeTheToken) {
  WebOptions options;
  options.token = "s3cret";
  start(options);
  const int fd = testing::connect_loopback(web_->port());
  ASSERT_GE(fd, 0);
  const std::string head = "GET /api/jobs HTTP/1.1\r\nCookie: " + std::string(64 << 10, 'c');  // never ends
  send(fd, head.data(), head.size(), MSG_NOSIGNAL);  // the server stops reading at its bound
  std::string out;
  char buf[4096];
  for (ssize_t r; (r = recv(fd, buf, sizeof buf, 0)) > 0;) out.append(buf, static_cast<std::size_t>(r));
  close(fd);
  EXPECT_EQ(out.rfind("HTTP/1.1 431 ", 0), 0u) << out.substr(0, 300);
  EXPECT_NE(out.find("is over 8192 bytes"), std::string::npos) << out;
  EXPECT_EQ(client_->Get("/api/jobs", {{"Authorization", "Bearer s3cret"}})->status, 200);
}

TEST_F(WebServerTest, AReaderThatStopsReadingIsCutOffAndItsStreamFreed) {
  WebOptions options;
  options.write_timeout_seconds = 1;
  options.send_buffer_bytes = 4096;  // so that a few states fill what the kernel buffers
  start(options, {4, 64});
  v1::Scenario s = paper();
  s.mutable_walls(0)->set_point(0, 100.0);  // no impact: states for all of the 2 s
  s.mutable_stream()->set_publish_every(1);
  s.mutable_stream()->set_realtime_factor(0.25);
  const std::string id = submit(s);
  // A raw socket with a small receive buffer that asks for the stream and never reads.
  const int fd = testing::connect_loopback(web_->port(), /*receive_buffer=*/4096);
  ASSERT_GE(fd, 0);
  const std::string request = "GET /api/events?job=" + id + " HTTP/1.1\r\nHost: x\r\n\r\n";
  ASSERT_EQ(write(fd, request.data(), request.size()), static_cast<ssize_t>(request.size()));
  const auto until = std::chrono::steady_clock::now() + kPatience;
  while (hub_->subscribers() == 0 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(10ms);
  ASSERT_EQ(hub_->subscribers(), 1u);
  // The job keeps running and publishing; the server gives up on the reader.
  while (hub_->subscribers() != 0 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(20ms);
  EXPECT_EQ(hub_->subscribers(), 0u) << "the stalled stream was never released";
  EXPECT_EQ(client_->Get("/api/jobs")->status, 200);
  close(fd);
}

}  // namespace
}  // namespace impactsim::server
