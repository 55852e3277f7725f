#include "http_front.hpp"

#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cstring>

#include "impactsim/schema/document.hpp"

namespace impactsim::server {

namespace {

using Clock = std::chrono::steady_clock;

const char* reason(int status) {
  switch (status) {
    case 200: return "OK";
    case 303: return "See Other";
    case 400: return "Bad Request";
    case 401: return "Unauthorized";
    case 404: return "Not Found";
    case 408: return "Request Timeout";
    case 409: return "Conflict";
    case 413: return "Content Too Large";
    case 429: return "Too Many Requests";
    case 431: return "Request Header Fields Too Large";
    case 500: return "Internal Server Error";
    case 503: return "Service Unavailable";
    case 505: return "HTTP Version Not Supported";
  }
  return "Status";
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& ch : out) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

bool is_token(std::string_view s) {
  if (s.empty()) return false;
  for (unsigned char ch : s)
    if (ch <= 32 || ch >= 127 || std::strchr("()<>@,;:\\\"/[]?={}", ch) != nullptr) return false;
  return true;
}

int hex_digit(char ch) {
  if (ch >= '0' && ch <= '9') return ch - '0';
  if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
  if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
  return -1;
}

int poll_timeout(Clock::time_point deadline) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
  return left <= 0 ? 0 : static_cast<int>(std::min<long long>(left, 60000));
}

// Waits until `fd` is ready for `events` or the deadline passes (false).
bool wait_for(int fd, short events, Clock::time_point deadline) {
  while (true) {
    pollfd p{fd, events, 0};
    const int timeout = poll_timeout(deadline);
    const int rc = poll(&p, 1, timeout);
    if (rc > 0) return true;  // ready, or an error the next call reports
    if (rc < 0 && errno == EINTR) continue;
    if (rc == 0 && Clock::now() < deadline) continue;  // the 60 s cap
    return false;
  }
}

}  // namespace

std::string http_error_json(const std::string& message) { return "{\"error\":" + schema::json_string(message) + "}"; }

std::string percent_decode(std::string_view text, bool plus_is_space) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char ch = text[i];
    if (ch == '%' && i + 2 < text.size()) {
      const int hi = hex_digit(text[i + 1]), lo = hex_digit(text[i + 2]);
      if (hi >= 0 && lo >= 0) {
        out += static_cast<char>(hi * 16 + lo);
        i += 2;
        continue;
      }
    }
    out += plus_is_space && ch == '+' ? ' ' : ch;
  }
  return out;
}

bool HttpRequest::has_param(std::string_view name) const {
  return std::any_of(params.begin(), params.end(), [&](const auto& p) { return p.first == name; });
}

std::string HttpRequest::param(std::string_view name) const {
  for (const auto& [k, v] : params)
    if (k == name) return v;
  return {};
}

std::string HttpRequest::header(std::string_view lower_name) const {
  for (const auto& [k, v] : headers)
    if (k == lower_name) return v;
  return {};
}

struct HttpFront::Tls {
  SSL_CTX* ctx = nullptr;
  ~Tls() {
    if (ctx) SSL_CTX_free(ctx);
  }
};

struct HttpFront::Connection {
  int fd = -1;  // closed (and -1) only under the front's mutex: stop() shuts it down under it
  SSL* ssl = nullptr;
  std::thread thread;
  std::atomic<bool> done{false};
  Clock::time_point accepted;
  std::string in;  // read and not yet parsed: the rest of a head, or a pipelined request

  // > 0: bytes read; 0: the peer closed; -1: an error, or the deadline passed.
  long read_some(char* buf, std::size_t size, Clock::time_point deadline) {
    while (true) {
      if (ssl) {
        const int r = SSL_read(ssl, buf, static_cast<int>(size));
        if (r > 0) return r;
        const int err = SSL_get_error(ssl, r);
        if (err == SSL_ERROR_ZERO_RETURN) return 0;
        if (err == SSL_ERROR_WANT_READ && wait_for(fd, POLLIN, deadline)) continue;
        if (err == SSL_ERROR_WANT_WRITE && wait_for(fd, POLLOUT, deadline)) continue;
        return -1;
      }
      const ssize_t r = recv(fd, buf, size, 0);
      if (r >= 0) return r;
      if (errno == EINTR) continue;
      if ((errno == EAGAIN || errno == EWOULDBLOCK) && wait_for(fd, POLLIN, deadline)) continue;
      return -1;
    }
  }

  // All of `data` within the deadline.
  bool write_all(std::string_view data, Clock::time_point deadline) {
    while (!data.empty()) {
      if (ssl) {
        const int w = SSL_write(ssl, data.data(), static_cast<int>(std::min<std::size_t>(data.size(), 1 << 20)));
        if (w > 0) {
          data.remove_prefix(static_cast<std::size_t>(w));
          continue;
        }
        const int err = SSL_get_error(ssl, w);
        if (err == SSL_ERROR_WANT_WRITE && wait_for(fd, POLLOUT, deadline)) continue;
        if (err == SSL_ERROR_WANT_READ && wait_for(fd, POLLIN, deadline)) continue;
        return false;
      }
      const ssize_t w = send(fd, data.data(), data.size(), MSG_NOSIGNAL);
      if (w >= 0) {
        data.remove_prefix(static_cast<std::size_t>(w));
        continue;
      }
      if (errno == EINTR) continue;
      if ((errno == EAGAIN || errno == EWOULDBLOCK) && wait_for(fd, POLLOUT, deadline)) continue;
      return false;
    }
    return true;
  }

  bool handshake(Clock::time_point deadline) {
    while (true) {
      const int r = SSL_accept(ssl);
      if (r == 1) return true;
      const int err = SSL_get_error(ssl, r);
      if (err == SSL_ERROR_WANT_READ && wait_for(fd, POLLIN, deadline)) continue;
      if (err == SSL_ERROR_WANT_WRITE && wait_for(fd, POLLOUT, deadline)) continue;
      return false;
    }
  }
};

HttpFront::HttpFront(HttpFrontOptions options, Handler handler)
    : options_(std::move(options)), handler_(std::move(handler)) {}

HttpFront::~HttpFront() { stop(); }

std::size_t HttpFront::connections() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<std::size_t>(
      std::count_if(open_.begin(), open_.end(), [](const auto& c) { return !c->done.load(); }));
}

bool HttpFront::start(const std::string& host, int port, std::string& error) {
  if (!options_.tls_cert.empty()) {
    tls_ = std::make_unique<Tls>();
    tls_->ctx = SSL_CTX_new(TLS_server_method());
    SSL_CTX* ctx = tls_->ctx;
    bool ok = ctx && SSL_CTX_set_min_proto_version(ctx, TLS1_2_VERSION) == 1 &&
              SSL_CTX_use_certificate_chain_file(ctx, options_.tls_cert.c_str()) == 1 &&
              SSL_CTX_use_PrivateKey_file(ctx, options_.tls_key.c_str(), SSL_FILETYPE_PEM) == 1 &&
              SSL_CTX_check_private_key(ctx) == 1;
    if (ok && !options_.tls_client_ca.empty()) {
      STACK_OF(X509_NAME)* names = SSL_load_client_CA_file(options_.tls_client_ca.c_str());
      ok = names != nullptr && SSL_CTX_load_verify_locations(ctx, options_.tls_client_ca.c_str(), nullptr) == 1;
      if (names) SSL_CTX_set_client_CA_list(ctx, names);
      SSL_CTX_set_verify(ctx, SSL_VERIFY_PEER | SSL_VERIFY_FAIL_IF_NO_PEER_CERT, nullptr);
    }
    if (!ok) {
      char why[256] = "";
      ERR_error_string_n(ERR_get_error(), why, sizeof why);
      ERR_clear_error();
      error = "cannot serve TLS with " + options_.tls_cert + " and " + options_.tls_key +
              (options_.tls_client_ca.empty() ? "" : " (client CA " + options_.tls_client_ca + ")") + ": " + why;
      tls_.reset();
      return false;
    }
    SSL_CTX_set_mode(ctx, SSL_MODE_ENABLE_PARTIAL_WRITE | SSL_MODE_ACCEPT_MOVING_WRITE_BUFFER);
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (const int rc = getaddrinfo(host.c_str(), service.c_str(), &hints, &found); rc != 0) {
    error = "not an address of this machine (" + std::string(gai_strerror(rc)) + ")";
    return false;
  }
  std::string why = "no address";
  for (addrinfo* a = found; a && listen_fd_ < 0; a = a->ai_next) {
    const int fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) continue;
    int yes = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);  // exclusive: never SO_REUSEPORT
    if (options_.send_buffer_bytes > 0)  // accepted connections inherit it
      setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &options_.send_buffer_bytes, sizeof options_.send_buffer_bytes);
    if (bind(fd, a->ai_addr, a->ai_addrlen) == 0 && listen(fd, 16) == 0) {
      listen_fd_ = fd;
      sockaddr_storage bound{};
      socklen_t len = sizeof bound;
      getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len);
      port_ = ntohs(bound.ss_family == AF_INET6 ? reinterpret_cast<sockaddr_in6&>(bound).sin6_port
                                                : reinterpret_cast<sockaddr_in&>(bound).sin_port);
    } else {
      why = errno == EADDRINUSE ? "in use" : std::strerror(errno);
      close(fd);
    }
  }
  freeaddrinfo(found);
  if (listen_fd_ < 0) {
    error = why;
    return false;
  }
  if (pipe2(wake_, O_CLOEXEC | O_NONBLOCK) != 0) {
    error = std::string("pipe: ") + std::strerror(errno);
    close(listen_fd_);
    listen_fd_ = -1;
    return false;
  }
  stopping_ = false;
  acceptor_ = std::thread([this] { accept_loop(); });
  return true;
}

void HttpFront::stop() {
  if (!acceptor_.joinable()) return;
  stopping_ = true;
  [[maybe_unused]] const ssize_t w = write(wake_[1], "x", 1);
  acceptor_.join();
  close(listen_fd_);
  listen_fd_ = -1;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto& c : open_)
      if (c->fd >= 0) shutdown(c->fd, SHUT_RDWR);  // wakes its thread's poll
  }
  reap(true);
  close(wake_[0]);
  close(wake_[1]);
  wake_[0] = wake_[1] = -1;
}

void HttpFront::reap(bool all) {
  std::list<std::unique_ptr<Connection>> ended;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto it = open_.begin(); it != open_.end();) {
      auto next = std::next(it);
      if (all || (*it)->done) ended.splice(ended.end(), open_, it);
      it = next;
    }
  }
  for (auto& c : ended) c->thread.join();
}

void HttpFront::accept_loop() {
  while (!stopping_) {
    reap(false);
    const bool room = connections() < options_.max_connections;
    // Full: the listening socket is not polled, and what connects waits in
    // the kernel's backlog until a connection ends (which wakes this loop).
    pollfd fds[2] = {{wake_[0], POLLIN, 0}, {listen_fd_, static_cast<short>(room ? POLLIN : 0), 0}};
    if (poll(fds, 2, -1) < 0 && errno != EINTR) break;
    if (fds[0].revents & POLLIN) {
      char drain[64];
      while (read(wake_[0], drain, sizeof drain) > 0) {
      }
    }
    if (stopping_ || !room || !(fds[1].revents & POLLIN)) continue;
    const int fd = accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) {  // EAGAIN, a connection reset before its accept; out of descriptors: a pause
      if (errno == EMFILE || errno == ENFILE) std::this_thread::sleep_for(std::chrono::milliseconds(10));
      continue;
    }
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    auto c = std::make_unique<Connection>();
    c->fd = fd;
    c->accepted = Clock::now();
    Connection& ref = *c;
    {
      std::lock_guard<std::mutex> lock(mu_);
      open_.push_back(std::move(c));
    }
    ref.thread = std::thread([this, &ref] {
      // A TLS write to a peer that has gone raises SIGPIPE (OpenSSL writes
      // with write(2)): blocked on this thread, it is never delivered.
      sigset_t pipe_only;
      sigemptyset(&pipe_only);
      sigaddset(&pipe_only, SIGPIPE);
      pthread_sigmask(SIG_BLOCK, &pipe_only, nullptr);
      serve(ref);
      if (ref.ssl) SSL_free(ref.ssl);
      ref.ssl = nullptr;
      {
        std::lock_guard<std::mutex> lock(mu_);
        close(ref.fd);
        ref.fd = -1;
      }
      ref.done = true;
      [[maybe_unused]] const ssize_t w = write(wake_[1], "x", 1);
    });
  }
}

void HttpFront::serve(Connection& c) {
  if (tls_) {
    c.ssl = SSL_new(tls_->ctx);
    if (!c.ssl || SSL_set_fd(c.ssl, c.fd) != 1 || !c.handshake(c.accepted + options_.head_deadline)) {
      ERR_clear_error();
      return;
    }
  }
  auto refuse = [&](int status, const std::string& message) {
    const std::string body = http_error_json(message);
    const std::string out = "HTTP/1.1 " + std::to_string(status) + " " + reason(status) +
                            "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) +
                            "\r\nX-Content-Type-Options: nosniff\r\nCache-Control: no-store"
                            "\r\nConnection: close\r\n\r\n" +
                            body;
    c.write_all(out, Clock::now() + options_.write_timeout);
  };
  char buf[4096];
  for (int served = 0; served < options_.max_requests && !stopping_; ++served) {
    Clock::time_point deadline = c.accepted + options_.head_deadline;
    if (served > 0 && c.in.empty()) {  // keep-alive: the next request's first byte, then its head's deadline
      const long r = c.read_some(buf, sizeof buf, Clock::now() + options_.keep_alive);
      if (r <= 0) return;
      c.in.append(buf, static_cast<std::size_t>(r));
    }
    if (served > 0) deadline = Clock::now() + options_.head_deadline;
    // The head, whole: up to its empty line.
    std::size_t end = std::string::npos, body_at = 0;
    while (true) {
      const std::size_t crlf = c.in.find("\r\n\r\n"), lf = c.in.find("\n\n");
      if (crlf != std::string::npos && (lf == std::string::npos || crlf < lf)) {
        end = crlf;
        body_at = crlf + 4;
      } else if (lf != std::string::npos) {
        end = lf;
        body_at = lf + 2;
      }
      if (end != std::string::npos && body_at <= options_.max_head_bytes) break;
      if (end != std::string::npos || c.in.size() > options_.max_head_bytes)
        return refuse(431, "the request's head (its request line and headers) is over " +
                               std::to_string(options_.max_head_bytes) + " bytes");
      const long r = c.read_some(buf, std::min(sizeof buf, options_.max_head_bytes + 1 - c.in.size()), deadline);
      if (r == 0) return;  // closed: nothing to answer
      if (r < 0) {
        if (Clock::now() >= deadline && !stopping_)
          refuse(408, "the request's head did not arrive whole within " +
                          std::to_string(options_.head_deadline.count()) + " ms");
        return;
      }
      c.in.append(buf, static_cast<std::size_t>(r));
    }
    // The request line and the headers.
    const std::string_view head(c.in.data(), end);
    std::vector<std::string_view> lines;
    for (std::size_t at = 0; at <= head.size();) {
      std::size_t nl = head.find('\n', at);
      if (nl == std::string_view::npos) nl = head.size();
      std::string_view l = head.substr(at, nl - at);
      if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
      lines.push_back(l);
      at = nl + 1;
    }
    if (lines.size() - 1 > options_.max_headers)
      return refuse(431, "the request has " + std::to_string(lines.size() - 1) + " headers, over " +
                             std::to_string(options_.max_headers));
    HttpRequest req;
    const std::string_view line = lines[0];
    const std::size_t s1 = line.find(' '), s2 = s1 == std::string_view::npos ? s1 : line.find(' ', s1 + 1);
    const std::string_view method = line.substr(0, s1);
    const std::string_view target = s2 == std::string_view::npos ? std::string_view() : line.substr(s1 + 1, s2 - s1 - 1);
    const std::string_view version = s2 == std::string_view::npos ? std::string_view() : line.substr(s2 + 1);
    if (!is_token(method) || target.empty() || target.front() != '/' ||
        (version != "HTTP/1.1" && version != "HTTP/1.0"))
      return refuse(400, "malformed request line: it must be 'METHOD /path HTTP/1.1'");
    req.method = std::string(method);
    const std::size_t q = target.find('?');
    req.path = percent_decode(target.substr(0, q), false);
    if (q != std::string_view::npos) {
      const std::string_view query = target.substr(q + 1);
      for (std::size_t at = 0; at <= query.size();) {
        std::size_t amp = query.find('&', at);
        if (amp == std::string_view::npos) amp = query.size();
        const std::string_view pair = query.substr(at, amp - at);
        if (!pair.empty()) {
          const std::size_t eq = pair.find('=');
          req.params.emplace_back(percent_decode(pair.substr(0, eq), true),
                                  eq == std::string_view::npos ? "" : percent_decode(pair.substr(eq + 1), true));
        }
        at = amp + 1;
      }
    }
    for (std::size_t i = 1; i < lines.size(); ++i) {
      const std::string_view h = lines[i];
      const std::size_t colon = h.find(':');
      if (colon == std::string_view::npos || !is_token(h.substr(0, colon)))
        return refuse(400, "malformed header line " + std::to_string(i) + ": it must be 'Name: value'");
      req.headers.emplace_back(lower(h.substr(0, colon)), std::string(trim(h.substr(colon + 1))));
    }
    const std::string length = req.header("content-length");
    const auto lengths = std::count_if(req.headers.begin(), req.headers.end(),
                                       [](const auto& h) { return h.first == "content-length"; });
    if (lengths > 1) return refuse(400, "the request has more than one Content-Length header");
    if ((!length.empty() && length != "0") || !req.header("transfer-encoding").empty())
      return refuse(413, "the request has a body: the view reads none");
    // Before the head's bytes go: `version` is a view of them (review: read
    // after the erase, a pipelined request's bytes decided the keep-alive).
    const std::string connection = lower(req.header("connection"));
    bool keep = version == "HTTP/1.1" ? connection.find("close") == std::string::npos
                                      : connection.find("keep-alive") != std::string::npos;
    c.in.erase(0, body_at);  // what follows is the next request's
    HttpResponse res;
    try {
      handler_(req, res);
    } catch (const std::exception& e) {  // a handler's failure ends this request, not the process
      return refuse(500, std::string("the request failed: ") + e.what());
    }
    keep = keep && !res.stream && served + 1 < options_.max_requests && !stopping_;
    std::string out = "HTTP/1.1 " + std::to_string(res.status) + " " + reason(res.status) +
                      "\r\nContent-Type: " + res.content_type + "\r\nX-Content-Type-Options: nosniff\r\n";
    for (const auto& [name, value] : res.headers) out += name + ": " + value + "\r\n";
    out += res.stream ? std::string("Transfer-Encoding: chunked\r\n")
                      : "Content-Length: " + std::to_string(res.body.size()) + "\r\n";
    out += keep ? "Connection: keep-alive\r\n\r\n" : "Connection: close\r\n\r\n";
    if (!res.stream) {
      out += res.body;
      if (!c.write_all(out, Clock::now() + options_.write_timeout) || !keep) return;
      continue;
    }
    if (!c.write_all(out, Clock::now() + options_.write_timeout)) return;
    bool open = true;
    const HttpWrite write = [&](std::string_view piece) {
      if (!open || piece.empty()) return open;
      char size[32];
      const auto [ptr, ec] = std::to_chars(size, size + sizeof size, piece.size(), 16);
      std::string chunk(size, ptr);
      chunk += "\r\n";
      chunk += piece;
      chunk += "\r\n";
      open = !stopping_ && c.write_all(chunk, Clock::now() + options_.write_timeout);
      return open;
    };
    // Between its pieces, whether the reader is still there: it sends
    // nothing after its request, so anything readable, a hang-up or an
    // error ends the stream (review: a closed tab held its stream until a
    // keepalive write failed, 15 to 30 s).
    auto reader_gone = [&] {
      pollfd p{c.fd, static_cast<short>(POLLIN | POLLRDHUP), 0};
      return poll(&p, 1, 0) > 0 && (p.revents & (POLLIN | POLLRDHUP | POLLHUP | POLLERR)) != 0;
    };
    while (open && !stopping_ && !reader_gone() && res.stream(write)) {
    }
    if (open) c.write_all("0\r\n\r\n", Clock::now() + options_.write_timeout);
    return;
  }
}

}  // namespace impactsim::server
