#include "running_marks.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <vector>

namespace impactsim::server {

RunningMarks::~RunningMarks() {
  if (fd_ >= 0) ::close(fd_);
}

bool RunningMarks::open(const std::string& path, std::string& error) {
  if (path.empty()) return true;
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd < 0) {
    error = "cannot open the store's running-jobs file " + path + ": " +
            (errno == ELOOP ? std::string("it is a symbolic link") : std::strerror(errno));
    return false;
  }
  struct stat st {};
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    error = "cannot use the store's running-jobs file " + path + ": it is not a regular file";
    ::close(fd);
    return false;
  }
  fd_ = fd;
  const long size = std::min<long>(static_cast<long>(st.st_size), kMaxFileBytes);
  std::vector<char> bytes(static_cast<std::size_t>(std::max(0L, size)));
  const ssize_t got = bytes.empty() ? 0 : pread(fd_, bytes.data(), bytes.size(), 0);
  for (ssize_t at = 0; at + kSlotBytes <= got; at += kSlotBytes) {
    const char* slot = bytes.data() + at;
    const std::size_t len = strnlen(slot, kSlotBytes - 1);
    // Anything but a job id's characters is no mark (a damaged file).
    const bool plain = len > 0 && std::all_of(slot, slot + len, [](char c) {
      return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '-' || c == '_';
    });
    if (plain) left_.insert(std::string(slot, len));
  }
  return true;
}

void RunningMarks::reset() {
  left_.clear();
  if (fd_ >= 0 && ftruncate(fd_, 0) != 0) {
    // Stale marks count one more lost run for their jobs at the next restart: best effort.
  }
}

void RunningMarks::mark(int slot, const std::string& job_id) {
  if (fd_ < 0 || slot < 0 || job_id.size() >= static_cast<std::size_t>(kSlotBytes)) return;
  char buf[kSlotBytes] = {0};
  std::memcpy(buf, job_id.data(), job_id.size());
  if (pwrite(fd_, buf, sizeof buf, static_cast<off_t>(slot) * kSlotBytes) != static_cast<ssize_t>(sizeof buf)) {
    // Best effort (see the header).
  }
}

void RunningMarks::clear(int slot) { mark(slot, ""); }

}  // namespace impactsim::server
