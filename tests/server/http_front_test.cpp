// The live view's HTTP front on loopback: its bounds against a client that
// reaches the port (a head's size, its number of headers, its time; the
// connections at once; a body), each checked with a raw socket that breaks
// one rule; what it serves, read by Debian's cpp-httplib client as an
// independent peer, over TCP and TLS.
#include "http_front.hpp"

#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "support/certificates.hpp"
#include "support/loopback_socket.hpp"
#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

using namespace std::chrono_literals;
constexpr auto kPatience = 60s;  // bound on every wait; never a timing assertion

// Echoes what it was asked: method, path, parameters and one header.
void echo(const HttpRequest& req, HttpResponse& res) {
  res.content_type = "text/plain";
  res.body = req.method + " " + req.path;
  for (const auto& [k, v] : req.params) res.body += " [" + k + "=" + v + "]";
  res.body += " ua=" + req.header("user-agent");
}

class HttpFrontTest : public ::testing::Test {
 protected:
  void start(HttpFrontOptions options = {}, HttpFront::Handler handler = echo) {
    front_ = std::make_unique<HttpFront>(options, std::move(handler));
    std::string error;
    ASSERT_TRUE(front_->start("127.0.0.1", 0, error)) << error;
  }
  void TearDown() override {
    if (front_) front_->stop();
  }
  int connect_raw(int receive_buffer = 0) const {
    const int fd = testing::connect_loopback(front_->port(), receive_buffer);
    EXPECT_GE(fd, 0) << std::strerror(errno);
    return fd;
  }
  // Everything the server sends until it closes (or kPatience passes).
  static std::string read_to_close(int fd) {
    std::string out;
    char buf[4096];
    const auto until = std::chrono::steady_clock::now() + kPatience;
    while (std::chrono::steady_clock::now() < until) {
      pollfd p{fd, POLLIN, 0};
      if (poll(&p, 1, 100) <= 0) continue;
      const ssize_t r = recv(fd, buf, sizeof buf, 0);
      if (r <= 0) break;
      out.append(buf, static_cast<std::size_t>(r));
    }
    return out;
  }
  // Sends `data` while the server reads it; false once it stops reading
  // (it answered and closed, or the write would block for 5 s).
  static bool send_all(int fd, const std::string& data) {
    for (std::size_t at = 0; at < data.size();) {
      pollfd p{fd, POLLOUT, 0};
      if (poll(&p, 1, 5000) <= 0) return false;
      const ssize_t w = send(fd, data.data() + at, data.size() - at, MSG_NOSIGNAL);
      if (w <= 0) return false;
      at += static_cast<std::size_t>(w);
    }
    return true;
  }
  std::unique_ptr<HttpFront> front_;
};

TEST_F(HttpFrontTest, ARequestIsDecodedAndTheConnectionKeptForTheNext) {
  start();
  const int fd = connect_raw();  // the bytes as written here (a client library would escape them its way)
  ASSERT_TRUE(send_all(fd, "GET /a%20b/c?x=1+2&y=%41%zz&flag HTTP/1.1\r\n"
                           "User-Agent:  peer \r\nConnection: close\r\n\r\n"));
  const std::string out = read_to_close(fd);
  close(fd);
  EXPECT_EQ(out.rfind("HTTP/1.1 200 OK\r\n", 0), 0u) << out;
  EXPECT_NE(out.find("\r\nX-Content-Type-Options: nosniff\r\n"), std::string::npos) << out;
  EXPECT_NE(out.find("\r\n\r\nGET /a b/c [x=1 2] [y=A%zz] [flag=] ua=peer"), std::string::npos) << out;
  httplib::Client client("127.0.0.1", front_->port());
  client.set_keep_alive(true);
  for (const char* path : {"/first", "/second"}) {
    auto res = client.Get(path);
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200);
    EXPECT_EQ(res->body, std::string("GET ") + path + " ua=cpp-httplib/0.11.4");
  }
  EXPECT_EQ(front_->connections(), 1u) << "the second request came on the first one's connection";
}

TEST_F(HttpFrontTest, PipelinedRequestsAreAnsweredInOrder) {
  start();
  const int fd = connect_raw();
  ASSERT_TRUE(send_all(fd, "GET /one HTTP/1.1\r\nHost: x\r\n\r\n"
                           "GET /two HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"));
  const std::string out = read_to_close(fd);
  close(fd);
  const std::size_t one = out.find("GET /one"), two = out.find("GET /two");
  ASSERT_NE(one, std::string::npos) << out;
  ASSERT_NE(two, std::string::npos) << out;
  EXPECT_LT(one, two);
}

// Review: the keep-alive decision read the request's version after its
// bytes had gone, from the next pipelined request's: the first of two
// different requests was answered "Connection: close" and the second lost.
TEST_F(HttpFrontTest, PipelinedRequestsOfDifferentLengthsAreBothAnswered) {
  start();
  const int fd = connect_raw();
  ASSERT_TRUE(send_all(fd, "GET /nope HTTP/1.1\r\nAuthorization: Bearer T\r\n\r\n"
                           "GET /api/jobs?limit=5 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"));
  const std::string out = read_to_close(fd);
  close(fd);
  const std::size_t first = out.find("Connection: keep-alive\r\n\r\nGET /nope");
  const std::size_t second = out.find("Connection: close\r\n\r\nGET /api/jobs [limit=5]");
  EXPECT_NE(first, std::string::npos) << out;
  EXPECT_NE(second, std::string::npos) << out;
}

// Without the bound, the server would wait for the head's end (which never
// comes) and answer 408 at its deadline instead.
TEST_F(HttpFrontTest, AHeadOverItsBytesIs431BeforeItEnds) {
  HttpFrontOptions o;
  o.head_deadline = kPatience;
  start(o);
  const int fd = connect_raw();
  send_all(fd, "GET / HTTP/1.1\r\nX-Long: " + std::string(1 << 20, 'a'));  // 1 MiB, no end of line
  const std::string out = read_to_close(fd);
  close(fd);
  EXPECT_EQ(out.rfind("HTTP/1.1 431 ", 0), 0u) << out.substr(0, 200);
  EXPECT_NE(out.find("{\"error\":\"the request's head (its request line and headers) is over 8192 bytes\"}"),
            std::string::npos)
      << out;
}

TEST_F(HttpFrontTest, MoreHeadersThanItsBoundIs431) {
  start();
  std::string head = "GET / HTTP/1.1\r\n";
  for (int i = 0; i < 101; ++i) head += "H" + std::to_string(i) + ": v\r\n";
  const int fd = connect_raw();
  ASSERT_TRUE(send_all(fd, head + "\r\n"));
  const std::string out = read_to_close(fd);
  close(fd);
  EXPECT_EQ(out.rfind("HTTP/1.1 431 ", 0), 0u) << out;
  EXPECT_NE(out.find("the request has 101 headers, over 100"), std::string::npos) << out;
  // 100 are fine.
  head = "GET / HTTP/1.1\r\nConnection: close\r\n";
  for (int i = 0; i < 99; ++i) head += "H" + std::to_string(i) + ": v\r\n";
  const int ok = connect_raw();
  ASSERT_TRUE(send_all(ok, head + "\r\n"));
  const std::string answer = read_to_close(ok);
  close(ok);
  EXPECT_EQ(answer.rfind("HTTP/1.1 200 ", 0), 0u) << answer;
}

// A head sent a byte at a time: cut off at its deadline, before it ends.
TEST_F(HttpFrontTest, AHeadThatDoesNotArriveWithinItsDeadlineIs408) {
  HttpFrontOptions o;
  o.head_deadline = 300ms;
  start(o);
  const int fd = connect_raw();
  const std::string head = "GET / HTTP/1.1\r\nHost: x\r\nX-Slow: " + std::string(2000, 'a') + "\r\n\r\n";
  std::size_t sent = 0;
  const auto until = std::chrono::steady_clock::now() + kPatience;
  while (sent < head.size() && std::chrono::steady_clock::now() < until) {
    if (send(fd, head.data() + sent, 1, MSG_NOSIGNAL) != 1) break;
    ++sent;
    std::this_thread::sleep_for(20ms);
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 0) > 0) break;  // the server answered
  }
  EXPECT_LT(sent, head.size()) << "the whole head went through a byte at a time";
  const std::string out = read_to_close(fd);
  close(fd);
  EXPECT_EQ(out.rfind("HTTP/1.1 408 ", 0), 0u) << out;
  EXPECT_NE(out.find("did not arrive whole within 300 ms"), std::string::npos) << out;
}

TEST_F(HttpFrontTest, ABodyOrAMalformedHeadIsRefusedNamingTheRule) {
  start();
  const struct {
    std::string request;
    std::string status, words;
  } cases[] = {
      {"GET / HTTP/1.1\r\nContent-Length: 5\r\n\r\nhello", "413", "the request has a body: the view reads none"},
      {"GET / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n", "413", "has a body"},
      {"GET /\r\n\r\n", "400", "malformed request line"},
      {"GET / HTTP/2.0\r\n\r\n", "400", "malformed request line"},
      {"GET http://x/ HTTP/1.1\r\n\r\n", "400", "malformed request line"},
      {"G(T / HTTP/1.1\r\n\r\n", "400", "malformed request line"},
      {"GET / HTTP/1.1\r\nno colon here\r\n\r\n", "400", "malformed header line 1"},
      {"GET / HTTP/1.1\r\nA: b\r\n folded: c\r\n\r\n", "400", "malformed header line 2"},
      {"GET / HTTP/1.1\r\nContent-Length: 0\r\nContent-Length: 38\r\n\r\n", "400",
       "more than one Content-Length header"},
  };
  for (const auto& c : cases) {
    const int fd = connect_raw();
    ASSERT_TRUE(send_all(fd, c.request));
    const std::string out = read_to_close(fd);
    close(fd);
    EXPECT_EQ(out.rfind("HTTP/1.1 " + c.status + " ", 0), 0u) << c.request << "\n" << out;
    EXPECT_NE(out.find(c.words), std::string::npos) << c.request << "\n" << out;
    EXPECT_NE(out.find("Content-Type: application/json"), std::string::npos) << out;
  }
}

// Past its connections, the front stops accepting: what connects waits in
// the kernel's backlog and is served once a connection ends.
TEST_F(HttpFrontTest, ConnectionsPastItsBoundWaitUntilOneEnds) {
  HttpFrontOptions o;
  o.max_connections = 2;
  o.head_deadline = kPatience;
  start(o);
  std::vector<int> idle;
  for (int i = 0; i < 5; ++i) idle.push_back(connect_raw());  // they send nothing
  const auto until = std::chrono::steady_clock::now() + kPatience;
  while (front_->connections() < 2 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(5ms);
  EXPECT_EQ(front_->connections(), 2u);
  std::this_thread::sleep_for(200ms);  // room to accept more, if it would
  EXPECT_EQ(front_->connections(), 2u) << "accepted past max_connections";
  // One of the waiting ones asks; it is answered once the idle ones go.
  ASSERT_TRUE(send_all(idle[4], "GET /waited HTTP/1.1\r\nConnection: close\r\n\r\n"));
  for (int i = 0; i < 4; ++i) close(idle[i]);
  const std::string out = read_to_close(idle[4]);
  close(idle[4]);
  EXPECT_NE(out.find("GET /waited"), std::string::npos) << out;
}

TEST_F(HttpFrontTest, AStreamIsChunkedAndEndsTheConnection) {
  start({}, [](const HttpRequest&, HttpResponse& res) {
    res.content_type = "text/event-stream";
    auto left = std::make_shared<int>(3);
    res.stream = [left](const HttpWrite& write) {
      if (!write("piece " + std::to_string((*left)--) + "\n")) return false;
      return *left > 0;
    };
  });
  httplib::Client client("127.0.0.1", front_->port());
  auto res = client.Get("/events");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Transfer-Encoding"), "chunked");
  EXPECT_EQ(res->body, "piece 3\npiece 2\npiece 1\n");
}

// A stream whose reader stops reading: its writes time out, the stream
// function is told, and the connection is closed.
TEST_F(HttpFrontTest, AStreamWhoseReaderStopsIsCutOffAtTheWriteTimeout) {
  HttpFrontOptions o;
  o.write_timeout = 300ms;
  o.send_buffer_bytes = 4096;
  auto ended = std::make_shared<std::atomic<bool>>(false);
  start(o, [ended](const HttpRequest&, HttpResponse& res) {
    res.stream = [ended](const HttpWrite& write) {
      if (write(std::string(16384, 'x'))) return true;
      *ended = true;
      return false;
    };
  });
  const int fd = connect_raw(/*receive_buffer=*/4096);
  ASSERT_TRUE(send_all(fd, "GET / HTTP/1.1\r\n\r\n"));  // and never reads
  const auto until = std::chrono::steady_clock::now() + kPatience;
  while (!*ended && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(10ms);
  EXPECT_TRUE(*ended);
  while (front_->connections() != 0 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(10ms);
  EXPECT_EQ(front_->connections(), 0u);
  close(fd);
}

// Review: a stream whose reader had gone kept its connection until a write
// failed (a keepalive every 15 s in the view). The front looks for the
// hang-up between pieces: this stream never writes, and still ends.
TEST_F(HttpFrontTest, AStreamWhoseReaderHangsUpEndsWithoutAWrite) {
  auto calls = std::make_shared<std::atomic<int>>(0);
  start({}, [calls](const HttpRequest&, HttpResponse& res) {
    res.stream = [calls](const HttpWrite&) {
      ++*calls;
      std::this_thread::sleep_for(20ms);  // no event: nothing written
      return true;
    };
  });
  const int fd = connect_raw();
  ASSERT_TRUE(send_all(fd, "GET /events HTTP/1.1\r\n\r\n"));
  const auto until = std::chrono::steady_clock::now() + kPatience;
  while (*calls == 0 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(5ms);
  ASSERT_GT(*calls, 0);
  close(fd);  // the tab is closed
  while (front_->connections() != 0 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(10ms);
  EXPECT_EQ(front_->connections(), 0u) << "the stream outlived its reader";
}

// stop() ends every connection, even one in the middle of a slow head.
TEST_F(HttpFrontTest, StopEndsAConnectionThatIsStillSendingItsHead) {
  HttpFrontOptions o;
  o.head_deadline = 3600s;
  start(o);
  const int fd = connect_raw();
  ASSERT_TRUE(send_all(fd, "GET / HT"));
  const auto until = std::chrono::steady_clock::now() + kPatience;
  while (front_->connections() == 0 && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(5ms);
  front_->stop();  // returns: the test would hang otherwise
  EXPECT_EQ(front_->connections(), 0u);
  close(fd);
}

TEST_F(HttpFrontTest, ASecondFrontOnTheSamePortIsRefused) {
  start();
  HttpFront second({}, echo);
  std::string error;
  EXPECT_FALSE(second.start("127.0.0.1", front_->port(), error));
  EXPECT_EQ(error, "in use");
  HttpFront nowhere({}, echo);
  EXPECT_FALSE(nowhere.start("no-such-host.invalid", 0, error));
  EXPECT_NE(error.find("not an address of this machine"), std::string::npos) << error;
}

TEST_F(HttpFrontTest, TlsWithAndWithoutAClientCertificate) {
  const testing::TempDir tmp;
  ASSERT_TRUE(tmp.ok());
  const std::string dir = tmp.path().string();
  ASSERT_TRUE(testing::make_certificates(dir));
  HttpFrontOptions o;
  o.tls_cert = dir + "/srv.pem";
  o.tls_key = dir + "/srv.key";
  start(o);
  {
    httplib::SSLClient client("127.0.0.1", front_->port());
    client.set_ca_cert_path((dir + "/ca.pem").c_str());
    client.enable_server_certificate_verification(true);
    auto res = client.Get("/secure?x=1");
    ASSERT_TRUE(res) << httplib::to_string(res.error());
    EXPECT_EQ(res->body, "GET /secure [x=1] ua=cpp-httplib/0.11.4");
  }
  {  // plain HTTP to the TLS port: no answer in clear text
    const int fd = connect_raw();
    send_all(fd, "GET / HTTP/1.1\r\n\r\n");
    const std::string out = read_to_close(fd);
    close(fd);
    EXPECT_EQ(out.find("HTTP/1.1 200"), std::string::npos) << out;
  }
  front_->stop();
  o.tls_client_ca = dir + "/ca.pem";
  start(o);
  {
    httplib::SSLClient anonymous("127.0.0.1", front_->port());
    anonymous.set_ca_cert_path((dir + "/ca.pem").c_str());
    EXPECT_FALSE(anonymous.Get("/"));
    httplib::SSLClient known("127.0.0.1", front_->port(), dir + "/cli.pem", dir + "/cli.key");
    known.set_ca_cert_path((dir + "/ca.pem").c_str());
    known.enable_server_certificate_verification(true);
    auto res = known.Get("/");
    ASSERT_TRUE(res) << httplib::to_string(res.error());
    EXPECT_EQ(res->status, 200);
  }
  HttpFrontOptions bad = o;
  bad.tls_key = dir + "/cli.key";  // not the certificate's key
  HttpFront wrong(bad, echo);
  std::string error;
  EXPECT_FALSE(wrong.start("127.0.0.1", 0, error));
  EXPECT_EQ(error.rfind("cannot serve TLS with " + dir + "/srv.pem and " + dir + "/cli.key", 0), 0u) << error;
}

TEST(HttpDecode, PercentEscapesAndPluses) {
  EXPECT_EQ(percent_decode("a%2Fb+c", false), "a/b+c");
  EXPECT_EQ(percent_decode("a%2fb+c", true), "a/b c");
  EXPECT_EQ(percent_decode("%", true), "%");
  EXPECT_EQ(percent_decode("%4", true), "%4");
  EXPECT_EQ(percent_decode("%41", true), "A");
  EXPECT_EQ(percent_decode("%g1", true), "%g1");
  EXPECT_EQ(http_error_json("say \"no\""), "{\"error\":\"say \\\"no\\\"\"}");
}

}  // namespace
}  // namespace impactsim::server
