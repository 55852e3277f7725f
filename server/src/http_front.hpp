// A small HTTP/1.1 server for the live view's GET routes and its event
// stream, with every bound it needs against a client that reaches its port
// (what Debian's cpp-httplib 0.11.4 bounds none of, all before a token is
// checked):
// - a request head of at most `max_head_bytes` and `max_headers` lines,
//   read whole within `head_deadline` of the connection's accept (the TLS
//   handshake included) or of its first byte after a keep-alive wait;
// - no request body (the view reads none): 413;
// - at most `max_connections` connections at once, each on a thread of its
//   own; past them the listening socket is not read, so the kernel's
//   backlog holds the rest and this process spends no descriptor on them;
// - a write that does not complete within `write_timeout` closes the
//   connection (a reader that stopped reading);
// - at most `max_requests` requests per connection, `keep_alive` between
//   them.
// Its own refusals are JSON {"error": ...} naming the rule, and close the
// connection. Plain TCP or TLS (OpenSSL, with an optional client CA).
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

namespace impactsim::server {

struct HttpRequest {
  std::string method;  // as sent ("GET")
  std::string path;    // percent-decoded, without the query
  std::vector<std::pair<std::string, std::string>> params;   // the query's, decoded ('+' is a space)
  std::vector<std::pair<std::string, std::string>> headers;  // names lower-cased, values trimmed

  // The first value of a query parameter or header (by lower-case name); empty if absent.
  bool has_param(std::string_view name) const;
  std::string param(std::string_view name) const;
  std::string header(std::string_view lower_name) const;
};

// Hands a stream's next piece to the connection; false once it is closed or
// a write timed out.
using HttpWrite = std::function<bool(std::string_view)>;

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
  // Set: the body is a chunked stream. It is called again as long as it
  // returns true; the connection closes after it.
  std::function<bool(const HttpWrite&)> stream;

  void set_header(std::string name, std::string value) { headers.emplace_back(std::move(name), std::move(value)); }
};

struct HttpFrontOptions {
  std::size_t max_connections = 24;
  std::size_t max_head_bytes = 8192;  // request line and headers, with their line ends
  std::size_t max_headers = 100;
  std::chrono::milliseconds head_deadline{5000};
  std::chrono::milliseconds keep_alive{2000};
  std::chrono::milliseconds write_timeout{5000};
  int max_requests = 100;     // per connection
  int send_buffer_bytes = 0;  // SO_SNDBUF of each connection; 0: the system's
  std::string tls_cert, tls_key, tls_client_ca;  // PEM files; a cert and key: TLS
};

// The JSON of one of the front's own refusals: {"error": message}.
std::string http_error_json(const std::string& message);
// "%41b+c" → "Ab c" with `plus_is_space`; malformed escapes are kept as sent.
std::string percent_decode(std::string_view text, bool plus_is_space);

class HttpFront {
 public:
  using Handler = std::function<void(const HttpRequest&, HttpResponse&)>;
  HttpFront(HttpFrontOptions options, Handler handler);
  ~HttpFront();
  HttpFront(const HttpFront&) = delete;
  HttpFront& operator=(const HttpFront&) = delete;

  // Binds host:port (exclusively: SO_REUSEADDR only, never SO_REUSEPORT;
  // port 0 picks one) and serves on a thread of its own. False with
  // `error` saying why.
  bool start(const std::string& host, int port, std::string& error);
  int port() const { return port_; }
  // Stops accepting, closes every connection and joins their threads.
  void stop();
  std::size_t connections() const;  // open now

 private:
  struct Connection;
  struct Tls;
  void accept_loop();
  void serve(Connection& c);
  void reap(bool all);

  HttpFrontOptions options_;
  Handler handler_;
  std::unique_ptr<Tls> tls_;
  int listen_fd_ = -1;
  int wake_[2] = {-1, -1};
  int port_ = 0;
  std::atomic<bool> stopping_{false};
  std::thread acceptor_;
  mutable std::mutex mu_;
  std::list<std::unique_ptr<Connection>> open_;
};

}  // namespace impactsim::server
