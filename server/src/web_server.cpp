#include "web_server.hpp"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <vector>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/null_space_terms.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"

namespace impactsim::server {

using schema::json_number;
using schema::json_string;

namespace {

constexpr auto kEventWait = std::chrono::milliseconds(1000);
constexpr std::size_t kOtherConnections = 8;  // besides the event streams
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

void reply_json(HttpResponse& res, int code, std::string json) {
  res.status = code;
  res.set_header("Cache-Control", "no-store");
  res.content_type = "application/json";
  res.body = std::move(json);
}

// {"error": message, "field": field}: what the page shows, naming the field and the rule.
void reply_error(HttpResponse& res, int code, const std::string& message, const std::string& field = "") {
  reply_json(res, code,
             "{\"error\":" + json_string(message) + (field.empty() ? "" : ",\"field\":" + json_string(field)) + "}");
}

void reply_status(HttpResponse& res, const Status& st) {
  std::string field, message = st.message;
  if (!st.issues.empty()) {
    field = st.issues.front().path;
    message += ": " + st.issues.front().path + " " + st.issues.front().message;
  }
  reply_error(res, http_code(st.code), message, field);
}

// A query parameter as an integer in [lo, hi]; `value` keeps its default when absent.
bool int_param(const HttpRequest& req, HttpResponse& res, const char* name, int lo, int hi, int& value) {
  if (!req.has_param(name)) return true;
  const std::string text = req.param(name);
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
  HttpFrontOptions fo;
  // Every open event stream and a few connections for everything else,
  // each on a thread of its own; the rest wait in the kernel's backlog.
  fo.max_connections = hub_.options().max_subscribers + kOtherConnections;
  fo.write_timeout = std::chrono::seconds(options_.write_timeout_seconds);
  fo.head_deadline = options_.head_deadline;
  fo.send_buffer_bytes = options_.send_buffer_bytes;
  fo.tls_cert = options_.tls_cert;
  fo.tls_key = options_.tls_key;
  fo.tls_client_ca = options_.tls_client_ca;
  front_ = std::make_unique<HttpFront>(fo, [this](const HttpRequest& req, HttpResponse& res) { handle(req, res); });
  std::string why;
  if (!front_->start(host, port, why)) {
    error = tls() && why.rfind("cannot serve TLS", 0) == 0
                ? "--http: " + why
                : "--http: cannot listen on " + options_.listen + " (" + why + ")";
    front_.reset();
    return false;
  }
  port_ = front_->port();
  return true;
}

void WebServer::stop() {
  hub_.close();
  if (front_) front_->stop();
}

// The token, by header or cookie; /?token=T moves it into a cookie. False
// (with `res` the refusal) without it.
bool WebServer::authorized(const HttpRequest& req, HttpResponse& res) const {
  const std::string& token = options_.token;
  if (token.empty()) return true;
  if (constant_time_equal(req.header("authorization"), "Bearer " + token)) return true;
  const std::string cookies = req.header("cookie");
  const std::string want = std::string(kCookie) + "=" + hex(token);
  for (std::size_t at = 0; at < cookies.size();) {
    std::size_t end = cookies.find(';', at);
    if (end == std::string::npos) end = cookies.size();
    std::size_t begin = at;
    while (begin < end && cookies[begin] == ' ') ++begin;
    if (constant_time_equal(std::string_view(cookies).substr(begin, end - begin), want)) return true;
    at = end + 1;
  }
  // /?token=T: the token moves into an HttpOnly cookie and out of the address bar.
  if (req.path == "/" && req.has_param("token") && constant_time_equal(req.param("token"), token)) {
    res.status = 303;
    res.set_header("Location", "/");
    res.set_header("Set-Cookie", want + "; Path=/; HttpOnly; SameSite=Strict" + (tls() ? "; Secure" : ""));
    return false;
  }
  res.status = 401;
  res.set_header("WWW-Authenticate", "Bearer");
  res.content_type = "text/plain";
  res.body = "this server needs a token: open /?token=<token> once, or send 'Authorization: Bearer <token>'\n";
  return false;
}

void WebServer::handle(const HttpRequest& req, HttpResponse& res) {
  if (!authorized(req, res)) return;
  const std::string& path = req.path;
  const std::string jobs_prefix = "/api/jobs/";
  if (req.method == "GET") {
    if (path == "/") {
      res.set_header("Content-Security-Policy",
                     "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'");
      res.content_type = "text/html; charset=utf-8";
      res.body = web_index_html();
      return;
    }
    if (path == "/app.js") {
      res.content_type = "text/javascript; charset=utf-8";
      res.body = web_app_js();
      return;
    }
    if (path == "/api/jobs") return list_jobs(req, res);
    if (path == "/api/events") return events(req, res);
    if (path.rfind(jobs_prefix, 0) == 0) {
      // /api/jobs/ID, /api/jobs/ID/view, /api/jobs/ID/result
      const std::string rest = path.substr(jobs_prefix.size());
      const std::size_t slash = rest.find('/');
      const std::string id = rest.substr(0, slash), what = slash == std::string::npos ? "" : rest.substr(slash);
      if (!id.empty() && what.empty()) return job(id, res);
      if (!id.empty() && what == "/view") return view(id, res);
      if (!id.empty() && what == "/result") return result(id, req, res);
    }
  }
  reply_error(res, 404,
              "no such route: " + req.method + " " + server::quoted(path) +
                  " (the view serves GET /, /app.js, /api/jobs, /api/jobs/ID, /api/jobs/ID/view, "
                  "/api/jobs/ID/result and /api/events)");
}

void WebServer::list_jobs(const HttpRequest& req, HttpResponse& res) {
  int limit = kDefaultJobs;
  if (!int_param(req, res, "limit", 1, kMaxJobsPerPage, limit)) return;
  v1::JobState state = v1::JOB_STATE_UNSPECIFIED;
  if (req.has_param("state")) {
    const std::string name = req.param("state");
    bool found = false;
    for (v1::JobState s : {v1::JOB_STATE_QUEUED, v1::JOB_STATE_RUNNING, v1::JOB_STATE_SUCCEEDED,
                           v1::JOB_STATE_FAILED, v1::JOB_STATE_CANCELLED})
      if (schema::enum_short_name(*v1::JobState_descriptor()->FindValueByNumber(s)) == name) {
        state = s;
        found = true;
      }
    if (!found)
      return reply_error(res, 400,
                         "state must be queued, running, succeeded, failed or cancelled, got " + server::quoted(name),
                         "state");
  }
  v1::ListJobsResponse page;
  const Status st = jobs_.list(state, limit, "", page, /*newest_first=*/true);
  if (!st.ok()) return reply_status(res, st);
  reply_json(res, 200, schema::to_json(page, kOneLine));
}

void WebServer::job(const std::string& id, HttpResponse& res) {
  v1::Job job;
  const Status st = jobs_.get(id, job);
  if (!st.ok()) return reply_status(res, st);
  reply_json(res, 200, schema::to_json(job, kOneLine));
}

void WebServer::view(const std::string& id, HttpResponse& res) {
  v1::Scenario scenario;
  const Status st = jobs_.scenario(id, scenario);
  if (!st.ok()) return reply_status(res, st);
  core::Scenario converted;
  const std::vector<core::ValidationIssue> issues = schema::to_core(scenario, converted);
  if (!issues.empty())  // it was valid when it was submitted
    return reply_error(res, 500, "the job's scenario no longer converts: " + issues.front().path + " " +
                                     issues.front().message);
  reply_json(res, 200, view_json(id, scenario, converted));
}

void WebServer::result(const std::string& id, const HttpRequest& req, HttpResponse& res) {
  int points = 2000;
  if (!int_param(req, res, "points", 2, static_cast<int>(options_.max_result_points), points)) return;
  std::shared_ptr<const v1::Result> result;
  const Status st = jobs_.result(id, result);
  if (!st.ok()) return reply_status(res, st);
  v1::Result reply;
  *reply.mutable_summary() = result->summary();
  *reply.mutable_impacts() = result->impacts();
  *reply.mutable_columns() = downsample(result->columns(), static_cast<std::size_t>(points));
  reply_json(res, 200, schema::to_json(reply, kOneLine));
}

void WebServer::events(const HttpRequest& req, HttpResponse& res) {
  const std::string job = req.param("job");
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
  res.content_type = "text/event-stream";
  auto idle = std::make_shared<int>(0);
  auto first = std::make_shared<bool>(true);
  res.stream = [sub, idle, first](const HttpWrite& write) {
    std::string out;
    if (*first) {  // the page knows the stream is up before the first event
      out = "retry: 2000\n" + sse_event("hello", "{}");
      *first = false;
    }
    const bool open = sub->next(kEventWait, out);
    if (out.empty() && ++*idle >= kKeepaliveEvery) out = ": keepalive\n\n";
    if (!out.empty()) *idle = 0;
    if (!out.empty() && !write(out)) return false;
    return open;
  };
}

}  // namespace impactsim::server
