// A real browser for tests: Debian's headless Chromium driven over the
// DevTools protocol on a pipe (--remote-debugging-pipe: NUL-terminated JSON
// on fds 3 and 4, so no port and no WebSocket). Loopback only: every name
// but 127.0.0.1 fails to resolve and every other request goes to a closed
// proxy on 127.0.0.1, with Chromium's own background traffic switched off.
#pragma once

#include <fcntl.h>
#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <string>
#include <vector>

#include "support/temp_dir.hpp"

namespace impactsim::testing {

inline constexpr const char* kChromium = "/usr/bin/chromium";

class Browser {
 public:
  using Struct = google::protobuf::Struct;

  Browser() {
    if (!profile_.ok()) return;
    int to_browser[2], from_browser[2];
    if (pipe(to_browser) != 0 || pipe(from_browser) != 0) return;
    log_path_ = profile_.file("chromium.log");
    const pid_t test_pid = getpid();
    pid_ = fork();
    if (pid_ == 0) {
      // Dies with the test: a test that aborts (a sanitizer report, a crash)
      // leaves no process running behind it.
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (getppid() != test_pid) _exit(126);  // the test ended before the line above
      dup2(to_browser[0], 3);
      dup2(from_browser[1], 4);
      const int log = open(log_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(log, STDERR_FILENO);
      dup2(log, STDOUT_FILENO);
      for (int fd = 5; fd < 1024; ++fd) close(fd);
      std::vector<std::string> args = {
          kChromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
          "--remote-debugging-pipe", "--user-data-dir=" + profile_.file("profile"),
          "--no-first-run", "--no-default-browser-check", "--disable-background-networking",
          "--disable-component-update", "--disable-sync", "--disable-extensions", "--disable-default-apps",
          "--metrics-recording-only", "--disable-breakpad", "--disable-domain-reliability",
          "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
          "--proxy-server=http://127.0.0.1:9", "--proxy-bypass-list=127.0.0.1",
          "--window-size=1400,1000", "about:blank"};
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(kChromium, argv.data());
      _exit(127);
    }
    close(to_browser[0]);
    close(from_browser[1]);
    out_ = to_browser[1];
    in_ = from_browser[0];
  }

  ~Browser() {
    if (pid_ > 0) {
      Struct ignored;
      std::string error;
      call("Browser.close", "{}", &ignored, error, false, std::chrono::seconds(5));
      for (int i = 0; i < 100 && waitpid(pid_, nullptr, WNOHANG) == 0; ++i) usleep(50000);
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    if (out_ >= 0) close(out_);
    if (in_ >= 0) close(in_);
  }
  Browser(const Browser&) = delete;
  Browser& operator=(const Browser&) = delete;

  bool started() const { return pid_ > 0 && in_ >= 0; }
  std::string log() const {
    std::ifstream in(log_path_);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  // A new tab (in a fresh browser context when `isolated`: no cookies),
  // attached, with the Runtime, Log and Page domains on.
  bool open_page(std::string& error, bool isolated = false) {
    Struct r;
    std::string context;
    if (isolated) {
      if (!call("Target.createBrowserContext", "{}", &r, error, false)) return false;
      context = string_field(r, "browserContextId");
    }
    if (!call("Target.createTarget",
              "{\"url\":\"about:blank\"" + (context.empty() ? "" : ",\"browserContextId\":\"" + context + "\"") + "}",
              &r, error, false))
      return false;
    const std::string target = string_field(r, "targetId");
    if (!call("Target.attachToTarget", "{\"targetId\":\"" + target + "\",\"flatten\":true}", &r, error, false))
      return false;
    session_ = string_field(r, "sessionId");
    return call("Runtime.enable", "{}", &r, error) && call("Log.enable", "{}", &r, error) &&
           call("Page.enable", "{}", &r, error);
  }

  // Navigates and waits for the load event (up to 60 s).
  bool navigate(const std::string& url, std::string& error) {
    loaded_ = false;
    Struct r;
    if (!call("Page.navigate", "{\"url\":" + json_quote(url) + "}", &r, error)) return false;
    if (r.fields().count("errorText")) {
      error = "navigation failed: " + string_field(r, "errorText");
      return false;
    }
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (!loaded_) {
      if (std::chrono::steady_clock::now() > until) {
        error = "no load event for " + url;
        return false;
      }
      if (!read_one(std::chrono::milliseconds(200), error) && !error.empty()) return false;
    }
    return true;
  }

  // The value of a JavaScript expression that evaluates to a string (await
  // a promise first), or "" with `error`.
  std::string evaluate(const std::string& expression, std::string& error) {
    Struct r;
    if (!call("Runtime.evaluate",
              "{\"expression\":" + json_quote(expression) + ",\"returnByValue\":true,\"awaitPromise\":true}", &r,
              error))
      return {};
    if (r.fields().count("exceptionDetails")) {
      std::string text;
      google::protobuf::util::MessageToJsonString(r.fields().at("exceptionDetails"), &text);
      error = "exception: " + text;
      return {};
    }
    const auto& result = r.fields().at("result").struct_value();
    if (!result.fields().count("value") || !result.fields().at("value").has_string_value()) {
      error = "the expression did not give a string";
      return {};
    }
    return result.fields().at("value").string_value();
  }

  // Lets events arrive (console messages, loads) for `duration`.
  void pump(std::chrono::milliseconds duration) {
    const auto until = std::chrono::steady_clock::now() + duration;
    std::string error;
    while (std::chrono::steady_clock::now() < until && error.empty()) read_one(std::chrono::milliseconds(50), error);
  }

  // A PNG of the page as it is now.
  bool screenshot(const std::string& path, std::string& error) {
    Struct r;
    if (!call("Page.captureScreenshot", "{\"format\":\"png\"}", &r, error)) return false;
    const std::string png = base64_decode(string_field(r, "data"));
    std::ofstream(path, std::ios::binary) << png;
    return !png.empty();
  }

  // Console errors, uncaught exceptions and failed loads the page reported.
  const std::vector<std::string>& console_errors() const { return console_errors_; }

  // Sends a command (to the page's session unless `browser_level`) and waits
  // for its answer.
  bool call(const std::string& method, const std::string& params, Struct* result, std::string& error,
            bool on_page = true, std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
    const int id = ++next_id_;
    std::string message = "{\"id\":" + std::to_string(id) + ",\"method\":\"" + method + "\",\"params\":" + params;
    if (on_page) message += ",\"sessionId\":\"" + session_ + "\"";
    message += "}";
    message.push_back('\0');
    for (std::size_t sent = 0; sent < message.size();) {
      const ssize_t n = write(out_, message.data() + sent, message.size() - sent);
      if (n <= 0) {
        error = "cannot write to chromium";
        return false;
      }
      sent += static_cast<std::size_t>(n);
    }
    const auto until = std::chrono::steady_clock::now() + timeout;
    waiting_for_ = id;
    reply_ = Struct();
    replied_ = false;
    while (!replied_) {
      if (std::chrono::steady_clock::now() > until) {
        error = method + ": no answer";
        return false;
      }
      if (!read_one(std::chrono::milliseconds(200), error) && !error.empty()) return false;
    }
    if (reply_.fields().count("error")) {
      std::string text;
      google::protobuf::util::MessageToJsonString(reply_.fields().at("error"), &text);
      error = method + ": " + text;
      return false;
    }
    if (result) *result = reply_.fields().count("result") ? reply_.fields().at("result").struct_value() : Struct();
    return true;
  }

  static std::string string_field(const Struct& s, const std::string& name) {
    auto it = s.fields().find(name);
    return it == s.fields().end() ? std::string() : it->second.string_value();
  }

 private:
  static std::string json_quote(const std::string& s) {
    std::string out = "\"";
    for (char c : s) {
      if (c == '"' || c == '\\') out += '\\';
      if (c == '\n') {
        out += "\\n";
        continue;
      }
      out += c;
    }
    return out + "\"";
  }

  static std::string base64_decode(const std::string& in) {
    std::string out;
    int bits = 0;
    unsigned value = 0;  // the bits not yet written, at most 14 of them
    for (char c : in) {
      int d;
      if (c >= 'A' && c <= 'Z') d = c - 'A';
      else if (c >= 'a' && c <= 'z') d = c - 'a' + 26;
      else if (c >= '0' && c <= '9') d = c - '0' + 52;
      else if (c == '+') d = 62;
      else if (c == '/') d = 63;
      else continue;
      value = ((value << 6) | static_cast<unsigned>(d)) & 0x3fffu;
      bits += 6;
      if (bits >= 8) {
        bits -= 8;
        out.push_back(static_cast<char>((value >> bits) & 0xff));
      }
    }
    return out;
  }

  // Reads and handles one message if one arrives within `wait`. False on
  // timeout (error empty) or when chromium is gone (error set).
  bool read_one(std::chrono::milliseconds wait, std::string& error) {
    std::size_t end;
    while ((end = buffer_.find('\0')) == std::string::npos) {
      pollfd p{in_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(wait.count())) <= 0) return false;
      char chunk[65536];
      const ssize_t n = read(in_, chunk, sizeof chunk);
      if (n <= 0) {
        error = "chromium closed the pipe; its log:\n" + log();
        return false;
      }
      buffer_.append(chunk, static_cast<std::size_t>(n));
    }
    const std::string text = buffer_.substr(0, end);
    buffer_.erase(0, end + 1);
    Struct message;
    if (!google::protobuf::util::JsonStringToMessage(text, &message).ok()) return true;
    const auto& f = message.fields();
    if (f.count("id") && static_cast<int>(f.at("id").number_value()) == waiting_for_) {
      reply_ = message;
      replied_ = true;
      return true;
    }
    const std::string method = string_field(message, "method");
    const Struct params = f.count("params") ? f.at("params").struct_value() : Struct();
    if (method == "Page.loadEventFired") loaded_ = true;
    std::string text_of;
    if (method == "Runtime.exceptionThrown" ||
        (method == "Runtime.consoleAPICalled" && string_field(params, "type") == "error") ||
        (method == "Log.entryAdded" && string_field(params.fields().at("entry").struct_value(), "level") == "error")) {
      google::protobuf::util::MessageToJsonString(params, &text_of);
      console_errors_.push_back(method + " " + text_of);
    }
    return true;
  }

  TempDir profile_{"impactsim-chromium-"};
  std::string log_path_;
  pid_t pid_ = -1;
  int out_ = -1, in_ = -1;
  std::string buffer_, session_;
  int next_id_ = 0, waiting_for_ = -1;
  Struct reply_;
  bool replied_ = false, loaded_ = false;
  std::vector<std::string> console_errors_;
};

}  // namespace impactsim::testing
