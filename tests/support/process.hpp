// Running real processes from tests: a command line in, exit code and
// captured output out.
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

namespace impactsim::testing {

struct ProcessResult {
  int exit_code = -1;
  std::string out, err;
};

// Runs `command` through /bin/sh with stdin from /dev/null (or `input`).
inline ProcessResult run_command(const std::string& command, const std::string& input = "") {
  char err_path[] = "/tmp/impactsim-test-stderr-XXXXXX";
  const int err_fd = mkstemp(err_path);
  close(err_fd);
  std::string full = command;
  if (!input.empty()) {
    char in_path[] = "/tmp/impactsim-test-stdin-XXXXXX";
    const int in_fd = mkstemp(in_path);
    const ssize_t written = write(in_fd, input.data(), input.size());
    (void)written;
    close(in_fd);
    full += std::string(" < ") + in_path;
  } else {
    full += " < /dev/null";
  }
  full += std::string(" 2> ") + err_path;
  ProcessResult r;
  FILE* pipe = popen(full.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  std::ifstream err(err_path);
  std::stringstream ss;
  ss << err.rdbuf();
  r.err = ss.str();
  std::remove(err_path);
  return r;
}

inline std::string write_temp_file(const std::string& content, const std::string& suffix) {
  std::string path = "/tmp/impactsim-test-XXXXXX" + suffix;
  std::vector<char> buf(path.begin(), path.end());
  buf.push_back('\0');
  const int fd = mkstemps(buf.data(), static_cast<int>(suffix.size()));
  const ssize_t written = write(fd, content.data(), content.size());
  (void)written;
  close(fd);
  return std::string(buf.data());
}

}  // namespace impactsim::testing
