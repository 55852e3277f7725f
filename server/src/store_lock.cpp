#include "store_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace impactsim::server {

int lock_store(const std::string& path, const std::string& real_path, std::string& error) {
  const std::string lock_path = real_path + ".lock";
  // Never through a symbolic link (review: one to another file had that
  // file truncated to the pid), and only a regular file.
  const int fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd < 0) {
    error = "cannot create the store's lock file " + lock_path + ": " +
            (errno == ELOOP ? std::string("it is a symbolic link") : std::strerror(errno));
    return -1;
  }
  struct stat st {};
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    error = "cannot use the store's lock file " + lock_path + ": it is not a regular file";
    ::close(fd);
    return -1;
  }
  if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
    char holder[32] = {0};
    const ssize_t n = pread(fd, holder, sizeof holder - 1, 0);
    std::string pid = n > 0 ? std::string(holder, static_cast<std::size_t>(n)) : "";
    while (!pid.empty() && (pid.back() == '\n' || pid.back() == ' ')) pid.pop_back();
    error = "the store " + path + (real_path == path ? "" : " (" + real_path + ")") +
            " is in use by another impactsim-server" +
            (pid.empty() ? "" : " (pid " + pid + ")") + ", which holds " + lock_path +
            "; one store serves one server: stop that one or give this one another --store";
    ::close(fd);
    return -1;
  }
  const std::string pid = std::to_string(getpid()) + "\n";
  if (ftruncate(fd, 0) != 0 || pwrite(fd, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    // The lock holds without the pid; only the message of a refused server is poorer.
  }
  return fd;
}

int lock_database_file(const std::string& path, std::string& error) {
  int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  // A file it may not write: locked all the same (SQLite's open then says
  // that it is read-only).
  if (fd < 0 && (errno == EACCES || errno == EROFS)) fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    error = "cannot open the store " + path + ": " + std::strerror(errno);
    return -1;
  }
  if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
    error = "the store " + path +
            " is in use by another impactsim-server under another name (a hard link to the same file); one "
            "store serves one server: stop that one or give this one another --store";
    ::close(fd);
    return -1;
  }
  return fd;
}

}  // namespace impactsim::server
