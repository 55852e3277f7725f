#include "result_files.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <system_error>

namespace impactsim::server {

namespace {

constexpr std::string_view kSuffix = ".result";

std::uint64_t le64(const char* p) {
  std::uint64_t w;
  std::memcpy(&w, p, sizeof w);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
  w = __builtin_bswap64(w);
#endif
  return w;
}

std::string os_error(int err) { return std::strerror(err); }

// One step of a lane: the word in, a multiplication by an odd constant and
// a shift of the high bits down, each a bijection, so that a lane's state
// differs from the step of a changed word on. The shift keeps a difference
// in the top bit from staying there, the same at every position.
std::uint64_t lane_step(std::uint64_t h, std::uint64_t w) {
  h = (h ^ w) * 0x9E3779B97F4A7C15u;
  return h ^ (h >> 29);
}

constexpr const char* kStoreIdFile = ".store-id";

// Writes all of `bytes` to `fd`; errno on failure.
bool write_all(int fd, std::string_view bytes) {
  const char* p = bytes.data();
  std::size_t left = bytes.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    if (n == 0) {
      errno = EIO;
      return false;
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  return true;
}

bool is_result_file(const std::string& name) {
  return name.size() > kSuffix.size() && name.compare(name.size() - kSuffix.size(), kSuffix.size(), kSuffix) == 0;
}

enum class Made { ok, exists, failed };

// Makes `file`, which must not exist (O_EXCL), with `bytes` in it. On a
// failure `error` names `what` and the OS's reason, and a file cut short
// is removed; `exists`: there is a file of that name already, untouched.
Made make_file(const std::string& file, std::string_view bytes, const std::string& what, std::string& error) {
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    if (errno == EEXIST) return Made::exists;
    error = "cannot create " + what + ": " + os_error(errno);
    return Made::failed;
  }
  const bool written = write_all(fd, bytes);
  const int write_errno = errno;
  const bool closed = ::close(fd) == 0;
  if (written && closed) return Made::ok;
  error = "cannot write " + what + ": " + os_error(written ? errno : write_errno);
  ::unlink(file.c_str());
  return Made::failed;
}

}  // namespace

std::uint64_t content_checksum(std::string_view bytes) {
  constexpr int kLanes = 4;  // independent chains, for the multiplier's latency
  constexpr std::size_t kBlock = kLanes * sizeof(std::uint64_t);
  std::uint64_t h[kLanes] = {0x243F6A8885A308D3u, 0x13198A2E03707344u, 0xA4093822299F31D0u, 0x082EFA98EC4E6C89u};
  const char* p = bytes.data();
  std::size_t i = 0;
  for (; i + kBlock <= bytes.size(); i += kBlock)
    for (int k = 0; k < kLanes; ++k) h[k] = lane_step(h[k], le64(p + i + k * sizeof(std::uint64_t)));
  char tail[kBlock] = {};
  if (bytes.size() > i) std::memcpy(tail, p + i, bytes.size() - i);
  for (int k = 0; k < kLanes; ++k) h[k] = lane_step(h[k], le64(tail + k * sizeof(std::uint64_t)));
  // The lanes and the length (the tail's zeros are no bytes) into one.
  std::uint64_t out = lane_step(0xCBF29CE484222325u, static_cast<std::uint64_t>(bytes.size()));
  for (int k = 0; k < kLanes; ++k) out = lane_step(lane_step(out, h[k]), 0);
  return out;
}

bool ResultFiles::valid_name(std::string_view name) {
  return !name.empty() && name != "." && name != ".." && name.find('/') == std::string_view::npos &&
         name.find('\0') == std::string_view::npos;
}

bool ResultFiles::prepare(const std::string& dir, std::string& error) {
  std::error_code ec;
  if (std::filesystem::exists(dir, ec) && !std::filesystem::is_directory(dir, ec)) {
    error = "cannot create the store's result folder " + dir + ": a file of that name is in the way";
    return false;
  }
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir, ec)) {
    error = "cannot create the store's result folder " + dir + ": " + (ec ? ec.message() : std::string("not a folder"));
    return false;
  }
  const std::string probe = dir + "/.write-probe-" + std::to_string(getpid());
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    error = "the store's result folder " + dir + " cannot be written (" + os_error(errno) +
            "; check its permissions and owner); the server needs to write it";
    return false;
  }
  ::close(fd);
  ::unlink(probe.c_str());
  return true;
}

ResultFiles::ResultFiles(std::string dir)
    : dir_(std::move(dir)),
      // Names of this run start past any an earlier run made (a microsecond
      // count); O_EXCL settles the rest.
      next_(static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                           std::chrono::system_clock::now().time_since_epoch())
                                           .count())) {}

bool ResultFiles::write(const std::string& job_id, std::string_view bytes, std::string& name, std::string& error) {
  std::string stem = job_id.substr(0, 64);
  for (char& c : stem) {
    const bool plain = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' || c == '_';
    if (!plain) c = '_';
  }
  for (int attempt = 0; attempt < 100; ++attempt) {
    name = stem + "." + std::to_string(next_.fetch_add(1)) + std::string(kSuffix);
    const std::string file = path(name);
    const Made made = make_file(file, bytes, "the result file " + file, error);
    if (made != Made::exists) return made == Made::ok;
  }
  error = "cannot name a new result file in " + dir_ + ": 100 names in a row were taken";
  return false;
}

std::optional<std::string> ResultFiles::read(const std::string& name, std::uint64_t size, std::uint64_t checksum,
                                             std::string& problem) const {
  if (!valid_name(name)) {
    problem = "its file name \"" + name.substr(0, 80) + "\" is not a result file's";
    return std::nullopt;
  }
  const std::string file = path(name);
  const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    problem = "its file " + file + (errno == ENOENT ? std::string(" is missing") : " cannot be opened: " + os_error(errno));
    return std::nullopt;
  }
  struct stat st {};
  if (fstat(fd, &st) != 0) {
    problem = "its file " + file + " cannot be examined: " + os_error(errno);
    ::close(fd);
    return std::nullopt;
  }
  if (static_cast<std::uint64_t>(st.st_size) != size) {
    problem = "its file " + file + " is " + std::to_string(static_cast<long long>(st.st_size)) + " bytes, not " +
              std::to_string(size);
    ::close(fd);
    return std::nullopt;
  }
  std::string bytes(static_cast<std::size_t>(size), '\0');
  std::size_t got = 0;
  int read_errno = 0;  // 0: the file ended early
  while (got < bytes.size()) {
    const ssize_t n = ::read(fd, bytes.data() + got, bytes.size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) read_errno = errno;
    if (n <= 0) break;
    got += static_cast<std::size_t>(n);
  }
  ::close(fd);
  if (got != bytes.size()) {
    problem = "its file " + file + " cannot be read: " + (read_errno != 0 ? os_error(read_errno) : "it ended early");
    return std::nullopt;
  }
  if (content_checksum(bytes) != checksum) {
    problem = "its file " + file + " does not have the bytes that were written (checksum)";
    return std::nullopt;
  }
  return bytes;
}

bool ResultFiles::belongs_to(const std::string& store_id, std::string& error) {
  const std::string id_file = path(kStoreIdFile);
  if (std::FILE* f = std::fopen(id_file.c_str(), "rb")) {
    char buf[64] = {};
    const std::size_t n = std::fread(buf, 1, sizeof buf - 1, f);
    std::fclose(f);
    std::string owner(buf, n);
    while (!owner.empty() && (owner.back() == '\n' || owner.back() == ' ')) owner.pop_back();
    if (owner == store_id) return true;
    error = "the result folder " + dir_ + " is the store " + (owner.empty() ? "(unnamed)" : owner) +
            "'s, not this one's (" + store_id + "; " + id_file +
            "): a database and its result folder move together; put back the folder of this database, "
            "or move both away to start with an empty store";
    return false;
  }
  if (errno != ENOENT) {
    error = "cannot read " + id_file + ": " + os_error(errno);
    return false;
  }
  std::error_code ec;
  for (std::filesystem::directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec)) {
    if (is_result_file(it->path().filename().string())) {
      error = "the result folder " + dir_ + " holds result files but does not say whose (no " + id_file +
              "): move it away, or put back the folder of this database";
      return false;
    }
  }
  switch (make_file(id_file, store_id + "\n", id_file, error)) {
    case Made::ok: return true;
    case Made::exists: error = "cannot create " + id_file + ": another process made it meanwhile"; return false;
    case Made::failed: return false;
  }
  return false;
}

void ResultFiles::remove(const std::string& name) const {
  if (valid_name(name)) ::unlink(path(name).c_str());
}

std::size_t ResultFiles::sweep(const std::unordered_set<std::string>& referenced) const {
  std::size_t removed = 0;
  std::error_code ec;
  for (std::filesystem::directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (!is_result_file(name) || referenced.count(name) || !it->is_regular_file(ec)) continue;
    if (::unlink(it->path().c_str()) == 0) ++removed;
  }
  return removed;
}

}  // namespace impactsim::server
