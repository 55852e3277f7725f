// A real PostgreSQL server for one test binary: Debian's postgresql-15,
// initdb into a temporary folder and `postgres` started on 127.0.0.1 at an
// ephemeral port (trust authentication, loopback only), stopped (and its
// folder removed) when the object goes. The server is this process's child
// and gets SIGINT (a fast shutdown) if this process dies, however it dies,
// so a crashed test leaves nothing running. As root, initdb and postgres run
// as the `postgres` user, which the package creates.
#pragma once

#include <fcntl.h>
#include <grp.h>
#include <sys/file.h>
#include <libpq-fe.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "support/process.hpp"
#include "support/temp_dir.hpp"

namespace impactsim::testing {

class PostgresServer {
 public:
  // nullptr, with `error` set, if PostgreSQL is not installed or does not
  // start. Tests run it with fsync off (nothing they check needs a power
  // cut survived); a benchmark with `durable`, as a deployment would.
  static std::unique_ptr<PostgresServer> start(std::string& error, bool durable = false) {
    std::unique_ptr<PostgresServer> pg(new PostgresServer());
    pg->fsync_ = durable ? "fsync=on" : "fsync=off";
    pg->bin_ = find_bin();
    if (pg->bin_.empty()) {
      error = "PostgreSQL is not installed (no /usr/lib/postgresql/*/bin/postgres): scripts/install-deps.sh installs postgresql-15";
      return nullptr;
    }
    if (!pg->dir_.ok()) {
      error = "no temporary folder";
      return nullptr;
    }
    pg->data_ = pg->dir_.file("data");
    if (geteuid() == 0) {
      const passwd* pw = getpwnam("postgres");
      if (pw == nullptr) {
        error = "running as root and there is no postgres user to run PostgreSQL as";
        return nullptr;
      }
      pg->uid_ = pw->pw_uid;
      pg->gid_ = pw->pw_gid;
      if (chown(pg->dir_.path().c_str(), pg->uid_, pg->gid_) != 0) {
        error = "cannot chown " + pg->dir_.path().string();
        return nullptr;
      }
    }
    // initdb once per machine and user into a template (under a lock, as
    // test processes run in parallel), then a copy per server.
    const std::string tmpl = "/tmp/impactsim-pg-template-" +
                             std::filesystem::path(pg->bin_).parent_path().filename().string() + "-" +
                             std::to_string(geteuid());
    {
      const int lock = ::open((tmpl + ".lock").c_str(), O_CREAT | O_RDWR | O_CLOEXEC, 0600);
      if (lock < 0 || flock(lock, LOCK_EX) != 0) {
        error = "cannot lock " + tmpl + ".lock";
        if (lock >= 0) ::close(lock);
        return nullptr;
      }
      if (!std::filesystem::exists(tmpl + "/PG_VERSION")) {
        const std::string as_user = geteuid() == 0 ? "runuser -u postgres -- " : "";
        run_command("rm -rf " + tmpl + ".new && mkdir -m 0700 " + tmpl + ".new" +
                    (geteuid() == 0 ? " && chown postgres:postgres " + tmpl + ".new" : ""));
        const ProcessResult init = run_command(as_user + pg->bin_ + "/initdb -D " + tmpl + ".new" +
                                               " -A trust -U postgres --no-sync --no-instructions -E UTF8 --locale=C");
        if (init.exit_code != 0 || run_command("mv " + tmpl + ".new " + tmpl).exit_code != 0) {
          error = "initdb failed: " + init.err + init.out;
          ::close(lock);
          return nullptr;
        }
      }
      ::close(lock);
    }
    if (run_command("cp -a " + tmpl + " " + pg->data_).exit_code != 0) {
      error = "cannot copy " + tmpl + " to " + pg->data_;
      return nullptr;
    }
    for (int attempt = 0; attempt < 5; ++attempt) {
      pg->port_ = free_port();
      if (pg->run(error)) return pg;
    }
    return nullptr;
  }

  ~PostgresServer() { stop(); }
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  int port() const { return port_; }
  // A connection URI for a database of this server.
  std::string uri(const std::string& database = "postgres") const {
    return "postgresql://postgres@127.0.0.1:" + std::to_string(port_) + "/" + database;
  }

  // Runs SQL on a database; the error text, or "" on success.
  std::string sql(const std::string& statement, const std::string& database = "postgres") const {
    PGconn* c = PQconnectdb(uri(database).c_str());
    std::string error;
    if (PQstatus(c) != CONNECTION_OK) {
      error = PQerrorMessage(c);
    } else {
      PGresult* r = PQexec(c, statement.c_str());
      const ExecStatusType s = PQresultStatus(r);
      if (s != PGRES_COMMAND_OK && s != PGRES_TUPLES_OK) error = PQresultErrorMessage(r);
      PQclear(r);
    }
    PQfinish(c);
    return error;
  }

  // A new, empty database; its URI.
  std::string fresh_database() {
    const std::string name = "t" + std::to_string(++databases_);
    const std::string e = sql("CREATE DATABASE " + name);
    return e.empty() ? uri(name) : "";
  }

  // A fast shutdown (SIGINT): clients' connections break.
  void stop() {
    if (pid_ <= 0) return;
    kill(pid_, SIGINT);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
  }
  // Starts it again on the same folder and port.
  bool restart(std::string& error) {
    stop();
    return run(error);
  }

 private:
  PostgresServer() : dir_("impactsim-pg-") {}

  static std::string find_bin() {
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator("/usr/lib/postgresql", ec))
      if (std::filesystem::exists(entry.path() / "bin" / "postgres")) return (entry.path() / "bin").string();
    return "";
  }

  static int free_port() {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    socklen_t len = sizeof a;
    int port = 0;
    if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
        getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0)
      port = ntohs(a.sin_port);
    close(fd);
    return port;
  }

  bool run(std::string& error) {
    const std::string postgres = bin_ + "/postgres";
    const std::string port = std::to_string(port_);
    const std::string log = dir_.file("postgres.log");
    const pid_t parent = getpid();
    pid_ = fork();
    if (pid_ == 0) {
      if (uid_ != 0 && (setgroups(0, nullptr) != 0 || setgid(gid_) != 0 || setuid(uid_) != 0)) _exit(126);
      // After setuid, which clears it: die with the test.
      prctl(PR_SET_PDEATHSIG, SIGINT);
      if (getppid() != parent) _exit(0);
      if (freopen(log.c_str(), "a", stderr) == nullptr) _exit(126);
      execl(postgres.c_str(), "postgres", "-D", data_.c_str(), "-p", port.c_str(), "-k", dir_.path().c_str(),
            "-c", "listen_addresses=127.0.0.1", "-c", fsync_.c_str(), "-c", "max_connections=200",
            static_cast<char*>(nullptr));
      _exit(127);
    }
    // Ready when it accepts a connection (30 s at most).
    const std::string conninfo = "host=127.0.0.1 port=" + port + " user=postgres dbname=postgres connect_timeout=2";
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (std::chrono::steady_clock::now() < until) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        error = "postgres exited at start; its log: " + read(log);
        return false;
      }
      if (PQping(conninfo.c_str()) == PQPING_OK) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    error = "postgres did not accept connections within 30 s; its log: " + read(log);
    stop();
    return false;
  }

  static std::string read(const std::string& path) {
    const ProcessResult r = run_command("tail -20 " + path);
    return r.out;
  }

  TempDir dir_;
  std::string bin_, data_, fsync_;
  uid_t uid_ = 0;
  gid_t gid_ = 0;
  int port_ = 0;
  pid_t pid_ = -1;
  int databases_ = 0;
};

// A lock held by a session of its own (`LOCK TABLE ...` in an open
// transaction) until release() or the object goes, whichever is first, or
// until `hold` has passed (so that a test whose server waits on it does not
// wait for ever: the lock goes, and the test fails on what happened next).
class HeldLock {
 public:
  HeldLock(const std::string& uri, const std::string& lock_sql, std::chrono::seconds hold)
      : conn_(PQconnectdb(uri.c_str())) {
    if (PQstatus(conn_) != CONNECTION_OK) return;
    PGresult* r = PQexec(conn_, ("BEGIN; " + lock_sql).c_str());
    held_ = PQresultStatus(r) == PGRES_COMMAND_OK;
    PQclear(r);
    if (held_) timer_ = std::thread([this, hold] {
      std::unique_lock<std::mutex> lock(mu_);
      if (!released_.wait_for(lock, hold, [&] { return done_; })) end();
    });
  }
  ~HeldLock() {
    release();
    if (timer_.joinable()) timer_.join();
    PQfinish(conn_);
  }
  HeldLock(const HeldLock&) = delete;
  HeldLock& operator=(const HeldLock&) = delete;
  bool held() const { return held_; }
  void release() {
    std::lock_guard<std::mutex> lock(mu_);
    end();
    released_.notify_all();
  }

 private:
  void end() {  // mu_ held
    if (done_) return;
    done_ = true;
    if (held_) PQclear(PQexec(conn_, "ROLLBACK"));
  }
  PGconn* conn_;
  bool held_ = false, done_ = false;
  std::mutex mu_;
  std::condition_variable released_;
  std::thread timer_;
};

}  // namespace impactsim::testing
