// The live view in the browser: `impactsim-server --http 127.0.0.1:PORT`
// serves one page (server/web/) and the JSON and Server-Sent-Event streams it
// reads, through an HTTP front of its own (http_front.hpp: every request's
// head bounded in size and time, the connections in number):
//
//   GET /                          the page (/?token=T once sets the token cookie)
//   GET /app.js                    its script
//   GET /api/jobs?limit=N&state=S  the newest jobs, newest first (summaries left out)
//   GET /api/jobs/ID               one job, with its summary once it has finished
//   GET /api/jobs/ID/view          what the page draws it with: links, walls, τL, the planned path
//   GET /api/jobs/ID/result?points=N  summary, impacts and at most N samples (every k-th)
//   GET /api/events?job=ID         SSE: every job's status; with job, that job's states
//
// The gRPC API's bearer token protects all of it (an Authorization header or
// the cookie), TLS is the gRPC API's certificate, and an event stream costs
// at most its hub queue (live_hub.hpp): a tab that stops reading is cut off
// after the write timeout.
#pragma once

#include <memory>
#include <string>

#include "http_front.hpp"
#include "job_manager.hpp"
#include "live_hub.hpp"

namespace impactsim::server {

struct WebOptions {
  std::string listen = "127.0.0.1:0";  // host:port; [::1]:port for IPv6
  std::string token;                   // empty: none needed
  std::string tls_cert, tls_key;       // PEM files: HTTPS
  std::string tls_client_ca;           // PEM file: clients must present a certificate it signed
  std::size_t max_result_points = 20000;  // samples one /result reply carries at most
  int write_timeout_seconds = 5;          // a reader that takes longer for one write is cut off
  int send_buffer_bytes = 0;              // SO_SNDBUF of each connection; 0: the system's
  std::chrono::milliseconds head_deadline{5000};  // for a request's head, whole, from its connection's accept
};

// The page and its script, compiled in from server/web/.
const std::string& web_index_html();
const std::string& web_app_js();

// The listen address split into host and port ("[::1]:80" → "::1", 80).
// False for anything else.
bool split_host_port(const std::string& address, std::string& host, int& port);
// 127.0.0.0/8, ::1, localhost or a Unix socket ("unix:PATH"): nobody else
// can connect. The server warns about any other address without a token.
bool is_loopback_address(const std::string& address);

class WebServer {
 public:
  WebServer(JobManager& jobs, LiveHub& hub, WebOptions options);
  ~WebServer();
  WebServer(const WebServer&) = delete;
  WebServer& operator=(const WebServer&) = delete;

  // Binds (exclusively: no SO_REUSEPORT) and starts serving on a thread.
  // False, with `error` naming the address, if it cannot.
  bool start(std::string& error);
  int port() const { return port_; }
  bool tls() const { return !options_.tls_cert.empty(); }
  // Ends the event streams and stops serving.
  void stop();

 private:
  void handle(const HttpRequest& req, HttpResponse& res);
  bool authorized(const HttpRequest& req, HttpResponse& res) const;
  void list_jobs(const HttpRequest& req, HttpResponse& res);
  void job(const std::string& id, HttpResponse& res);
  void view(const std::string& id, HttpResponse& res);
  void result(const std::string& id, const HttpRequest& req, HttpResponse& res);
  void events(const HttpRequest& req, HttpResponse& res);

  JobManager& jobs_;
  LiveHub& hub_;
  WebOptions options_;
  std::unique_ptr<HttpFront> front_;
  int port_ = 0;
};

}  // namespace impactsim::server
