#include "web_server.hpp"

#include <httplib.h>
#include <sys/socket.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/null_space_terms.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"

namespace impactsim::server {

using schema::json_number;
using schema::json_string;

namespace {

// cpp-httplib's ThreadPool queues every accepted connection, without a
// bound and without a deadline: idle connections opened faster than the
// threads time them out took every file descriptor of the process, and
// gRPC stopped accepting (review, 2026-12-24). This pool queues at most
// `max_queued`; a connection beyond that is served on the accepting thread
// itself, which accepts no other meanwhile, so that the kernel's backlog,
// not this process's descriptors, holds the rest.
class BoundedPool final : public httplib::TaskQueue {
 public:
  BoundedPool(std::size_t threads, std::size_t max_queued) : max_queued_(max_queued) {
    for (std::size_t i = 0; i < threads; ++i) threads_.emplace_back([this] { work(); });
  }
  ~BoundedPool() override { shutdown(); }

  void enqueue(std::function<void()> fn) override {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!stopping_ && queued_.size() < max_queued_) {
        queued_.push_back(std::move(fn));
        ready_.notify_one();
        return;
      }
    }
    fn();  // on the accepting thread: no more accepts until it is done
  }

  void shutdown() override {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stopping_ && threads_.empty()) return;
      stopping_ = true;
    }
    ready_.notify_all();
    for (std::thread& t : threads_) t.join();
    threads_.clear();
  }

 private:
  void work() {
    while (true) {
      std::function<void()> fn;
      {
        std::unique_lock<std::mutex> lock(mu_);
        ready_.wait(lock, [&] { return stopping_ || !queued_.empty(); });
        if (queued_.empty()) return;  // stopping, and every queued connection served
        fn = std::move(queued_.front());
        queued_.pop_front();
      }
      fn();
    }
  }

  const std::size_t max_queued_;
  std::mutex mu_;
  std::condition_variable ready_;
  std::deque<std::function<void()>> queued_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};


constexpr auto kEventWait = std::chrono::milliseconds(1000);
constexpr int kKeepaliveEvery = 15;  // waits without events before a comment line keeps the stream open
constexpr int kMaxJobsPerPage = 1000;
constexpr int kDefaultJobs = 100;
constexpr int kPlanPoints = 200;

const char* kCookie = "impactsim_token";
// As `impactctl ... --json` writes them (unset optionals as null), on one line.
const schema::JsonOptions kOneLine{0, true};

std::string hex(std::string_view s) {
  static const char* digits = "0123456789abcdef";
  std::string out;
  out.reserve(2 * s.size());
  for (unsigned char c : s) {
    out += digits[c >> 4];
    out += digits[c & 15];
  }
  return out;
}

int http_code(Code code) {
  switch (code) {
    case Code::ok: return 200;
    case Code::invalid_argument: return 400;
    case Code::not_found: return 404;
    case Code::failed_precondition: return 409;
    case Code::resource_exhausted: return 429;
    case Code::unavailable: return 503;
    case Code::internal: return 500;
    case Code::data_loss: return 500;
  }
  return 500;
}

void reply_json(httplib::Response& res, int code, const std::string& json) {
  res.status = code;
  res.set_header("Cache-Control", "no-store");
  res.set_content(json, "application/json");
}

// {"error": message, "field": field}: what the page shows, naming the field and the rule.
void reply_error(httplib::Response& res, int code, const std::string& message, const std::string& field = "") {
  reply_json(res, code,
             "{\"error\":" + json_string(message) + (field.empty() ? "" : ",\"field\":" + json_string(field)) + "}");
}

void reply_status(httplib::Response& res, const Status& st) {
  std::string field, message = st.message;
  if (!st.issues.empty()) {
    field = st.issues.front().path;
    message += ": " + st.issues.front().path + " " + st.issues.front().message;
  }
  reply_error(res, http_code(st.code), message, field);
}

// A query parameter as an integer in [lo, hi]; `value` keeps its default when absent.
bool int_param(const httplib::Request& req, httplib::Response& res, const char* name, int lo, int hi, int& value) {
  if (!req.has_param(name)) return true;
  const std::string text = req.get_param_value(name);
  int v = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || ptr != text.data() + text.size() || v < lo || v > hi) {
    reply_error(res, 400,
                std::string(name) + " must be an integer in " + std::to_string(lo) + ".." + std::to_string(hi) +
                    ", got " + server::quoted(text),
                name);
    return false;
  }
  value = v;
  return true;
}

// Every k-th row of the columns (and the last), at most `max_rows` of them.
v1::SampleColumns downsample(const v1::SampleColumns& in, std::size_t max_rows) {
  const std::size_t rows = static_cast<std::size_t>(in.t_size());
  if (rows <= max_rows) return in;
  const std::size_t stride = (rows + max_rows - 2) / (max_rows - 1);
  const int dof = in.dof();
  v1::SampleColumns out;
  out.set_dof(dof);
  out.set_first_index(in.first_index());
  auto copy_row = [&](std::size_t r) {
    out.add_t(in.t(r));
    for (int j = 0; j < dof; ++j) {
      const int k = static_cast<int>(r) * dof + j;
      out.add_theta(in.theta(k));
      if (in.theta_dot_size()) out.add_theta_dot(in.theta_dot(k));
      if (in.theta_ddot_size()) out.add_theta_ddot(in.theta_ddot(k));
      out.add_tau(in.tau(k));
    }
    for (int j = 0; j < 2; ++j) {
      const int k = static_cast<int>(r) * 2 + j;
      out.add_x(in.x(k));
      if (in.xdot_size()) out.add_xdot(in.xdot(k));
      out.add_x_desired(in.x_desired(k));
    }
    out.add_h(in.h(r));
    out.add_kappa(in.kappa(r));
    if (in.kappa_max_size()) out.add_kappa_max(in.kappa_max(r));
    out.add_terms_added(in.terms_added(r));
    out.add_tau_norm(in.tau_norm(r));
  };
  for (std::size_t r = 0; r < rows; r += stride) copy_row(r);
  if ((rows - 1) % stride != 0) copy_row(rows - 1);
  return out;
}

template <class Vec>
std::string array_json(const Vec& v) {
  std::string out = "[";
  for (int i = 0; i < static_cast<int>(v.size()); ++i) out += (i ? "," : "") + json_number(v[i]);
  return out + "]";
}

// What the page draws a job with, from its scenario with every default applied.
std::string view_json(const std::string& job_id, const v1::Scenario& proto, const core::Scenario& s) {
  std::string out = "{\"job\":" + json_string(job_id) + ",\"name\":" + json_string(s.name) + ",\"links\":[";
  for (std::size_t i = 0; i < s.arm.links.size(); ++i) out += (i ? "," : "") + json_number(s.arm.links[i].length);
  out += "],\"walls\":[";
  for (std::size_t i = 0; i < s.walls.size(); ++i)
    out += std::string(i ? "," : "") + "{\"point\":" + array_json(s.walls[i].point) +
           ",\"normal\":" + array_json(s.walls[i].normal) + "}";
  out += "],\"tau_limit\":[";
  for (int i = 0; i < s.arm.dof(); ++i) {
    const double limit = s.controller.torque_limit.size() == s.arm.dof() ? s.controller.torque_limit[i]
                                                                          : core::kDefaultTorqueLimit;
    out += (i ? "," : "") + json_number(limit);
  }
  const core::Vec2 start = core::tip_position(s.arm, s.theta0);
  out += "],\"theta0\":" + array_json(s.theta0) + ",\"start\":" + array_json(start) + ",\"plan\":[";
  const double horizon = std::min(s.trajectory.duration, s.simulation.duration);
  for (int i = 0; i <= kPlanPoints; ++i) {
    const core::Vec2 x = s.trajectory.at(horizon * i / kPlanPoints, start).x;
    out += (i ? "," : "") + array_json(x);
  }
  out += "],\"term_names\":[";
  for (std::size_t i = 0; i < core::kTerms.size(); ++i)
    out += (i ? "," : "") + json_string(std::string(core::kTerms[i].name));
  const v1::StreamOptions& stream = proto.stream();
  out += "],\"duration\":" + json_number(s.simulation.duration) + ",\"dt\":" + json_number(s.simulation.dt) +
         ",\"sample_every\":" + std::to_string(s.simulation.sample_every) +
         ",\"publish_every\":" + std::to_string(stream.has_publish_every() ? stream.publish_every() : schema::kDefaultPublishEvery) +
         ",\"realtime_factor\":" + json_number(stream.realtime_factor()) + "}";
  return out;
}

}  // namespace

bool split_host_port(const std::string& address, std::string& host, int& port) {
  const std::size_t colon = address.rfind(':');
  if (colon == std::string::npos || colon + 1 == address.size()) return false;
  host = address.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  if (host.empty()) return false;
  const char* first = address.data() + colon + 1;
  const char* last = address.data() + address.size();
  const auto [ptr, ec] = std::from_chars(first, last, port);
  return ec == std::errc() && ptr == last && port >= 0 && port <= 65535;
}

bool is_loopback_address(const std::string& address) {
  if (address.rfind("unix:", 0) == 0) return true;
  std::string host;
  int port = 0;
  if (!split_host_port(address, host, port)) return false;
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

WebServer::WebServer(JobManager& jobs, LiveHub& hub, WebOptions options)
    : jobs_(jobs), hub_(hub), options_(std::move(options)) {}

WebServer::~WebServer() { stop(); }

bool WebServer::start(std::string& error) {
  std::string host;
  int port = 0;
  if (!split_host_port(options_.listen, host, port)) {
    error = "--http: " + server::quoted(options_.listen) + " is not host:port (e.g. 127.0.0.1:8080 or [::1]:8080)";
    return false;
  }
  if (tls()) {
    const char* ca = options_.tls_client_ca.empty() ? nullptr : options_.tls_client_ca.c_str();
    auto https = std::make_unique<httplib::SSLServer>(options_.tls_cert.c_str(), options_.tls_key.c_str(), ca);
    if (!https->is_valid()) {
      error = "--http: cannot serve TLS with " + options_.tls_cert + " and " + options_.tls_key;
      return false;
    }
    http_ = std::move(https);
  } else {
    http_ = std::make_unique<httplib::Server>();
  }
  // Exclusive: SO_REUSEADDR only (cpp-httplib would add SO_REUSEPORT, which
  // lets a second server listen on the same port and take half the clients).
  // Accepted connections inherit the listening socket's buffer size.
  http_->set_socket_options([send_buffer = options_.send_buffer_bytes](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    if (send_buffer > 0) setsockopt(sock, SOL_SOCKET, SO_SNDBUF, &send_buffer, sizeof send_buffer);
  });
  // One thread per open event stream and a few for everything else, and as
  // many connections again waiting for them (BoundedPool).
  const std::size_t threads = hub_.options().max_subscribers + 4;
  http_->new_task_queue = [threads] { return new BoundedPool(threads, threads); };
  http_->set_write_timeout(options_.write_timeout_seconds, 0);
  http_->set_read_timeout(5, 0);
  http_->set_keep_alive_timeout(2);
  http_->set_payload_max_length(64 * 1024);  // the view only reads; no request needs a body
  routes();
  port_ = port == 0 ? http_->bind_to_any_port(host) : (http_->bind_to_port(host, port) ? port : -1);
  if (port_ <= 0) {
    error = "--http: cannot listen on " + options_.listen + " (" + (port == 0 ? "no free port" : "in use, or not an address of this machine") + ")";
    port_ = 0;
    return false;
  }
  auto ended = std::make_shared<std::atomic<bool>>(false);
  thread_ = std::thread([this, ended] {
    http_->listen_after_bind();
    *ended = true;
  });
  // Serving before start() returns: cpp-httplib's stop() is a no-op until
  // its accept loop runs, so a stop() right after start() would hang the join.
  while (!http_->is_running() && !*ended) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  if (*ended) {
    error = "--http: the server on " + options_.listen + " stopped as it started";
    thread_.join();
    return false;
  }
  return true;
}

void WebServer::stop() {
  hub_.close();
  if (http_) http_->stop();
  if (thread_.joinable()) thread_.join();
}

void WebServer::routes() {
  httplib::Server& http = *http_;
  const std::string token = options_.token;
  const bool secure = tls();
  http.set_pre_routing_handler([token, secure](const httplib::Request& req, httplib::Response& res) {
    res.set_header("X-Content-Type-Options", "nosniff");
    if (token.empty()) return httplib::Server::HandlerResponse::Unhandled;
    if (constant_time_equal(req.get_header_value("Authorization"), "Bearer " + token))
      return httplib::Server::HandlerResponse::Unhandled;
    const std::string cookies = req.get_header_value("Cookie");
    const std::string want = std::string(kCookie) + "=" + hex(token);
    for (std::size_t at = 0; at < cookies.size();) {
      std::size_t end = cookies.find(';', at);
      if (end == std::string::npos) end = cookies.size();
      std::size_t begin = at;
      while (begin < end && cookies[begin] == ' ') ++begin;
      if (constant_time_equal(std::string_view(cookies).substr(begin, end - begin), want))
        return httplib::Server::HandlerResponse::Unhandled;
      at = end + 1;
    }
    // /?token=T: the token moves into an HttpOnly cookie and out of the address bar.
    if (req.path == "/" && req.has_param("token") && constant_time_equal(req.get_param_value("token"), token)) {
      res.status = 303;
      res.set_header("Location", "/");
      res.set_header("Set-Cookie", want + "; Path=/; HttpOnly; SameSite=Strict" + (secure ? "; Secure" : ""));
      return httplib::Server::HandlerResponse::Handled;
    }
    res.status = 401;
    res.set_header("WWW-Authenticate", "Bearer");
    res.set_content("this server needs a token: open /?token=<token> once, or send 'Authorization: Bearer <token>'\n",
                    "text/plain");
    return httplib::Server::HandlerResponse::Handled;
  });

  // What cpp-httplib answers itself (a route or method the view has not, a
  // request it could not parse) came with an empty body: JSON naming the
  // rule instead, as every other refusal of the view.
  http.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    std::string message;
    switch (res.status) {
      case 404:
        message = "no such route: " + req.method + " " + server::quoted(req.path) +
                  " (the view serves GET /, /app.js, /api/jobs, /api/jobs/ID, /api/jobs/ID/view, "
                  "/api/jobs/ID/result and /api/events)";
        break;
      case 400: message = "malformed request: its request line or a header cannot be read as HTTP/1.1"; break;
      case 413: message = "the request has a body over 64 KiB (the view reads no body)"; break;
      case 414: message = "the request's target is too long"; break;
      default: message = "HTTP " + std::to_string(res.status);
    }
    reply_error(res, res.status, message);
  });
  http.Get("/", [](const httplib::Request&, httplib::Response& res) {
    res.set_header("Content-Security-Policy",
                   "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'");
    res.set_content(web_index_html(), "text/html; charset=utf-8");
  });
  http.Get("/app.js", [](const httplib::Request&, httplib::Response& res) {
    res.set_content(web_app_js(), "text/javascript; charset=utf-8");
  });

  http.Get("/api/jobs", [this](const httplib::Request& req, httplib::Response& res) {
    int limit = kDefaultJobs;
    if (!int_param(req, res, "limit", 1, kMaxJobsPerPage, limit)) return;
    v1::JobState state = v1::JOB_STATE_UNSPECIFIED;
    if (req.has_param("state")) {
      const std::string name = req.get_param_value("state");
      bool found = false;
      for (v1::JobState s : {v1::JOB_STATE_QUEUED, v1::JOB_STATE_RUNNING, v1::JOB_STATE_SUCCEEDED,
                             v1::JOB_STATE_FAILED, v1::JOB_STATE_CANCELLED})
        if (schema::enum_short_name(*v1::JobState_descriptor()->FindValueByNumber(s)) == name) {
          state = s;
          found = true;
        }
      if (!found)
        return reply_error(res, 400, "state must be queued, running, succeeded, failed or cancelled, got " + server::quoted(name),
                           "state");
    }
    v1::ListJobsResponse page;
    const Status st = jobs_.list(state, limit, "", page, /*newest_first=*/true);
    if (!st.ok()) return reply_status(res, st);
    reply_json(res, 200, schema::to_json(page, kOneLine));
  });

  http.Get(R"(/api/jobs/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
    v1::Job job;
    const Status st = jobs_.get(req.matches[1], job);
    if (!st.ok()) return reply_status(res, st);
    reply_json(res, 200, schema::to_json(job, kOneLine));
  });

  http.Get(R"(/api/jobs/([^/]+)/view)", [this](const httplib::Request& req, httplib::Response& res) {
    const std::string id = req.matches[1];
    v1::Scenario scenario;
    const Status st = jobs_.scenario(id, scenario);
    if (!st.ok()) return reply_status(res, st);
    core::Scenario converted;
    const std::vector<core::ValidationIssue> issues = schema::to_core(scenario, converted);
    if (!issues.empty())  // it was valid when it was submitted
      return reply_error(res, 500, "the job's scenario no longer converts: " + issues.front().path + " " +
                                       issues.front().message);
    reply_json(res, 200, view_json(id, scenario, converted));
  });

  http.Get(R"(/api/jobs/([^/]+)/result)", [this](const httplib::Request& req, httplib::Response& res) {
    int points = 2000;
    if (!int_param(req, res, "points", 2, static_cast<int>(options_.max_result_points), points)) return;
    std::shared_ptr<const v1::Result> result;
    const Status st = jobs_.result(req.matches[1], result);
    if (!st.ok()) return reply_status(res, st);
    v1::Result reply;
    *reply.mutable_summary() = result->summary();
    *reply.mutable_impacts() = result->impacts();
    *reply.mutable_columns() = downsample(result->columns(), static_cast<std::size_t>(points));
    reply_json(res, 200, schema::to_json(reply, kOneLine));
  });

  http.Get("/api/events", [this](const httplib::Request& req, httplib::Response& res) {
    const std::string job = req.get_param_value("job");
    if (!job.empty()) {
      v1::Job found;
      const Status st = jobs_.get(job, found);
      if (!st.ok()) return reply_status(res, st);
    }
    std::string error;
    std::shared_ptr<LiveHub::Subscription> sub = hub_.subscribe(job, error);
    if (!sub) {
      res.set_header("Retry-After", "5");
      return reply_error(res, 503, error);
    }
    res.set_header("Cache-Control", "no-store");
    auto idle = std::make_shared<int>(0);
    auto first = std::make_shared<bool>(true);
    res.set_chunked_content_provider(
        "text/event-stream", [sub, idle, first](std::size_t, httplib::DataSink& sink) {
          std::string out;
          if (*first) {  // the page knows the stream is up before the first event
            out = "retry: 2000\n" + sse_event("hello", "{}");
            *first = false;
          }
          const bool open = sub->next(kEventWait, out);
          if (out.empty() && ++*idle >= kKeepaliveEvery) out = ": keepalive\n\n";
          if (!out.empty()) *idle = 0;
          if (!out.empty() && !sink.write(out.data(), out.size())) return false;
          if (!open) sink.done();
          return true;
        });
  });
}

}  // namespace impactsim::server
