// Results as files beside a SQLite store (PATH.results/). A big result (a
// paper run with every sample is ~0.2 MB) written through SQLite goes to
// disk twice: into the write-ahead log, every page's frame checksummed, and
// again when the checkpoint copies the log into the database, which reads
// it back first. As a file of its own it is written once. The database
// keeps, per result, the file's name, its size and content_checksum() of
// its bytes (table result_files, sqlite_store.cpp); this class is the
// files' side: naming, writing, reading back whole or not at all, removing,
// and the sweep of the files that no row names (a crash between a file's
// write and its transaction's commit, or between a commit and the removal
// it allowed).
#pragma once

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_set>

namespace impactsim::server {

// 64 bits over `bytes`: four lanes of 64-bit words, each word mixed into
// its lane by a multiply and a shift (bijections: one changed word always
// changes the result), then the lanes and the length. Not cryptographic: it
// tells a file whole from one cut short, one with blocks of zeros (a power
// cut before the data reached the disk) or one with changed words. Little-
// endian words on every machine.
std::uint64_t content_checksum(std::string_view bytes);

class ResultFiles {
 public:
  // Creates the folder `dir` if it is missing and checks that a file can be
  // made and removed in it. False with `error`, naming the folder and the
  // reason, if not.
  static bool prepare(const std::string& dir, std::string& error);
  explicit ResultFiles(std::string dir);
  const std::string& dir() const { return dir_; }

  // Whether the folder is the store `store_id`'s: its file .store-id says
  // so, or (a new folder) it has no result file yet and now says so. A
  // folder of another store (a database moved away or restored without
  // its folder) is refused: the sweep would remove that store's results.
  // False with `error`, naming the folder and both stores, if not.
  bool belongs_to(const std::string& store_id, std::string& error);
  std::string path(const std::string& name) const { return dir_ + "/" + name; }

  // Writes `bytes` into a file that did not exist (O_EXCL), named after the
  // job and a counter ("<job id>.<n>.result"; characters other than
  // letters, digits, '-' and '_' become '_'), and sets `name`. Not synced:
  // like the WAL's commits at synchronous=NORMAL, it survives a crash of
  // the process, not necessarily a power cut. False with `error` (the file
  // and the OS's reason) if it cannot be written whole; nothing is left.
  bool write(const std::string& job_id, std::string_view bytes, std::string& name, std::string& error);
  // The bytes of the file `name` if it is whole: `size` bytes whose
  // content_checksum() is `checksum`. Otherwise nullopt and `problem` says
  // what is wrong ("... is missing", "... is N bytes, not M", ...).
  std::optional<std::string> read(const std::string& name, std::uint64_t size, std::uint64_t checksum,
                                  std::string& problem) const;
  // A file already gone is no error.
  void remove(const std::string& name) const;
  // Removes each result file ("*.result") of the folder that `referenced`
  // does not name; returns how many.
  std::size_t sweep(const std::unordered_set<std::string>& referenced) const;

  // A plain file name that write() could have made: no folder, no "..".
  static bool valid_name(std::string_view name);

 private:
  std::string dir_;
  std::atomic<std::uint64_t> next_;
};

}  // namespace impactsim::server
