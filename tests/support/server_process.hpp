// A real impactsim-server process for integration tests: started on an
// ephemeral loopback port (--listen 127.0.0.1:0 --port-file), stopped by
// signal, its stderr kept in a log file.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace impactsim::testing {

inline std::string make_temp_dir(const std::string& prefix = "impactsim-test-") {
  std::string tmpl = "/tmp/" + prefix + "XXXXXX";
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  return mkdtemp(buf.data()) ? std::string(buf.data()) : std::string();
}

class ServerProcess {
 public:
  // `dir` holds the port file, the log and (unless args name --store) the store.
  // It listens on 127.0.0.1:0 unless args name --listen.
  // `max_file_bytes` > 0 caps the size of any file the server writes
  // (RLIMIT_FSIZE, SIGXFSZ left as the server finds it by default, which it
  // ignores): a full disk, without needing one.
  // `env`: variables set for the server alone (NAME, value).
  ServerProcess(const std::string& binary, const std::string& dir, std::vector<std::string> args,
                long max_file_bytes = 0, std::vector<std::pair<std::string, std::string>> env = {})
      : dir_(dir) {
    port_file_ = dir + "/port";
    log_file_ = dir + "/server.log";
    std::remove(port_file_.c_str());
    // An ephemeral loopback port unless args name --listen (a restart on
    // the port of a server before it).
    bool has_store = false, has_listen = false;
    for (const auto& a : args) {
      has_store = has_store || a == "--store";
      has_listen = has_listen || a == "--listen" || a.rfind("--listen=", 0) == 0;
    }
    std::vector<std::string> argv{binary, "--port-file", port_file_};
    if (!has_listen) argv.insert(argv.begin() + 1, {"--listen", "127.0.0.1:0"});
    if (!has_store) {
      argv.push_back("--store");
      argv.push_back(dir + "/jobs.db");
    }
    argv.insert(argv.end(), args.begin(), args.end());
    const pid_t test_pid = getpid();
    pid_ = fork();
    if (pid_ == 0) {
      // Dies with the test: a test that aborts (a sanitizer report, a crash)
      // leaves no process running behind it.
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (getppid() != test_pid) _exit(126);  // the test ended before the line above
      if (max_file_bytes > 0) {
        // SIGXFSZ as the server finds it by default: it ignores the signal
        // itself (writes past the limit then fail with EFBIG).
        const rlimit limit{static_cast<rlim_t>(max_file_bytes), static_cast<rlim_t>(max_file_bytes)};
        setrlimit(RLIMIT_FSIZE, &limit);
        signal(SIGXFSZ, SIG_DFL);
      }
      for (const auto& [name, value] : env) setenv(name.c_str(), value.c_str(), 1);
      const int fd = open(log_file_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      dup2(fd, STDERR_FILENO);
      dup2(fd, STDOUT_FILENO);
      std::vector<char*> cargv;
      for (auto& a : argv) cargv.push_back(a.data());
      cargv.push_back(nullptr);
      execv(binary.c_str(), cargv.data());
      _exit(127);
    }
    // Up to 60 s for the port file (a loaded CI machine), or the process dies.
    for (int i = 0; i < 6000; ++i) {
      std::ifstream in(port_file_);
      if (in >> port_ && port_ > 0) return;
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        exit_status_ = status;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }

  ~ServerProcess() { kill_now(); }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  bool started() const { return port_ > 0 && pid_ > 0; }
  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  pid_t pid() const { return pid_; }

  // Sends `sig` and waits (up to `timeout`) for the exit; returns the exit
  // code, 128 + signal if killed by one, or -1 if it did not exit in time.
  int stop(int sig = SIGTERM, std::chrono::seconds timeout = std::chrono::seconds(60)) {
    if (pid_ <= 0) return decode(exit_status_);
    ::kill(pid_, sig);
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        exit_status_ = status;
        return decode(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return -1;
  }
  void kill_now() {
    if (pid_ > 0) stop(SIGKILL);
  }

  std::string log() const {
    std::ifstream in(log_file_);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

 private:
  static int decode(int status) {
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
    return -1;
  }

  std::string dir_, port_file_, log_file_;
  pid_t pid_ = -1;
  int port_ = 0;
  int exit_status_ = 0;
};

}  // namespace impactsim::testing
