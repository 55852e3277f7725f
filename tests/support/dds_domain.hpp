// A DDS domain of this process's own among the test processes that run at
// once (ctest -j runs each test in a process of its own). The domains of
// kFirstTestDomain..kLastTestDomain are claimed with an exclusive flock on
// a file per domain under /tmp, held until the process exits; each call
// claims another one. Before, each test file hashed its pid into a range
// of its own, and two processes whose pids differed by 17 took the same
// domain: a late joiner then read another test's statuses too (9 of 3).
// Outside the range: 41 (browser_test) and 197 (grpc_client_test), fixed.
#pragma once

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <stdexcept>
#include <string>

namespace impactsim::testing {

inline constexpr int kFirstTestDomain = 100;
inline constexpr int kLastTestDomain = 196;

inline int reserve_dds_domain() {
  constexpr int kCount = kLastTestDomain - kFirstTestDomain + 1;
  const int start = static_cast<int>(getpid() % kCount);
  for (int i = 0; i < kCount; ++i) {
    const int domain = kFirstTestDomain + (start + i) % kCount;
    const std::string path = "/tmp/impactsim-test-dds-domain-" + std::to_string(domain) + ".lock";
    const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
    if (fd < 0) continue;
    // Held, and the descriptor kept open, for the rest of the process: the
    // kernel lets the lock go when it exits, however it exits.
    if (::flock(fd, LOCK_EX | LOCK_NB) == 0) return domain;
    ::close(fd);
  }
  throw std::runtime_error("every DDS test domain " + std::to_string(kFirstTestDomain) + "-" +
                           std::to_string(kLastTestDomain) + " is held by another test process");
}

}  // namespace impactsim::testing
