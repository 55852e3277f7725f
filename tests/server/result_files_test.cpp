// The files' side of a SQLite store's big results: the checksum, names,
// writing and reading back whole or not at all, removal and the sweep.
// The store's side (rows, transactions, the sweep at open) is
// sqlite_store_test.cpp's.
#include "result_files.hpp"

#include <gtest/gtest.h>

#include <sys/resource.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <random>
#include <set>
#include <string>

#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

namespace fs = std::filesystem;
using impactsim::testing::TempDir;

std::string random_bytes(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::string s(n, '\0');
  for (char& c : s) c = static_cast<char>(rng() & 0xff);
  return s;
}

std::set<std::string> names_in(const std::string& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

TEST(ContentChecksum, EveryFlippedBitAndEveryCutChangesIt) {
  const std::string bytes = random_bytes(1000, 1);  // a tail of 8 bytes after 31 blocks of 32
  const std::uint64_t whole = content_checksum(bytes);
  EXPECT_EQ(content_checksum(bytes), whole);
  std::set<std::uint64_t> seen{whole};
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    for (int bit = 0; bit < 8; ++bit) {
      std::string changed = bytes;
      changed[i] = static_cast<char>(changed[i] ^ (1 << bit));
      EXPECT_TRUE(seen.insert(content_checksum(changed)).second) << "byte " << i << " bit " << bit;
    }
  }
  for (std::size_t n = 0; n < bytes.size(); ++n)
    EXPECT_NE(content_checksum(std::string_view(bytes).substr(0, n)), whole) << n;
}

TEST(ContentChecksum, ZerosOfEveryLengthAndMovedWordsDiffer) {
  std::set<std::uint64_t> seen;
  for (std::size_t n = 0; n <= 200; ++n)
    EXPECT_TRUE(seen.insert(content_checksum(std::string(n, '\0'))).second) << n;
  const std::string bytes = random_bytes(4096, 2);
  EXPECT_NE(content_checksum(std::string(bytes.size(), '\0')), content_checksum(bytes));
  // Two 8-byte words swapped: in one lane (32 bytes apart) and across lanes.
  for (std::size_t apart : {8u, 32u, 1024u}) {
    std::string swapped = bytes;
    for (int k = 0; k < 8; ++k) std::swap(swapped[64 + k], swapped[64 + apart + k]);
    EXPECT_NE(content_checksum(swapped), content_checksum(bytes)) << apart;
  }
}

TEST(ResultFiles, WritesAndReadsBackUnderANewNameEachTime) {
  TempDir tmp;
  const std::string dir = tmp.file("r");
  std::string error;
  ASSERT_TRUE(ResultFiles::prepare(dir, error)) << error;
  ResultFiles files(dir);
  const std::string bytes = random_bytes(300000, 3);
  std::string a, b;
  ASSERT_TRUE(files.write("x-00000001", bytes, a, error)) << error;
  ASSERT_TRUE(files.write("x-00000001", bytes, b, error)) << error;
  EXPECT_NE(a, b);
  EXPECT_EQ(a.rfind("x-00000001.", 0), 0u) << a;
  EXPECT_EQ(a.substr(a.size() - 7), ".result") << a;
  EXPECT_EQ(names_in(dir), (std::set<std::string>{a, b})) << "the probe of prepare() is gone";
  std::string problem;
  const std::optional<std::string> back = files.read(a, bytes.size(), content_checksum(bytes), problem);
  ASSERT_TRUE(back.has_value()) << problem;
  EXPECT_EQ(*back, bytes);
  std::string empty_name;
  ASSERT_TRUE(files.write("x-2", "", empty_name, error)) << error;
  EXPECT_EQ(files.read(empty_name, 0, content_checksum(""), problem), std::string());
}

TEST(ResultFiles, AJobIdIsAPlainFileName) {
  TempDir tmp;
  std::string error, name;
  ASSERT_TRUE(ResultFiles::prepare(tmp.file("r"), error)) << error;
  ResultFiles files(tmp.file("r"));
  ASSERT_TRUE(files.write("../a/b c", "x", name, error)) << error;
  EXPECT_EQ(name.rfind("___a_b_c.", 0), 0u) << name;
  ASSERT_TRUE(files.write(std::string(500, 'j'), "x", name, error)) << error;
  EXPECT_EQ(name.rfind(std::string(64, 'j') + ".", 0), 0u) << name;
  EXPECT_EQ(names_in(tmp.file("r")).size(), 2u);
}

TEST(ResultFiles, ReadsWholeOrNotAtAllSayingWhy) {
  TempDir tmp;
  const std::string dir = tmp.file("r");
  std::string error, name, problem;
  ASSERT_TRUE(ResultFiles::prepare(dir, error)) << error;
  ResultFiles files(dir);
  const std::string bytes = random_bytes(5000, 4);
  const std::uint64_t sum = content_checksum(bytes);
  ASSERT_TRUE(files.write("x-1", bytes, name, error)) << error;
  EXPECT_FALSE(files.read(name, bytes.size() + 1, sum, problem));
  EXPECT_EQ(problem, "its file " + files.path(name) + " is 5000 bytes, not 5001");
  EXPECT_FALSE(files.read(name, bytes.size(), sum + 1, problem));
  EXPECT_EQ(problem, "its file " + files.path(name) + " does not have the bytes that were written (checksum)");
  EXPECT_FALSE(files.read("x-9.1.result", 1, sum, problem));
  EXPECT_EQ(problem, "its file " + files.path("x-9.1.result") + " is missing");
  const std::string bad_names[] = {"", ".", "..", "../r/" + name, "a/b", std::string("a\0b", 3)};
  for (const std::string& bad : bad_names) {
    EXPECT_FALSE(files.read(bad, bytes.size(), sum, problem)) << bad;
    EXPECT_NE(problem.find("is not a result file's"), std::string::npos) << problem;
  }
  EXPECT_TRUE(files.read(name, bytes.size(), sum, problem).has_value()) << problem;
}

TEST(ResultFiles, AFailedWriteNamesTheFileAndLeavesNothing) {
  TempDir tmp;
  const std::string dir = tmp.file("r");
  std::string error, name;
  ASSERT_TRUE(ResultFiles::prepare(dir, error)) << error;
  ResultFiles files(dir);
  fs::remove(dir);
  EXPECT_FALSE(files.write("x-1", "bytes", name, error));
  EXPECT_EQ(error.rfind("cannot create the result file " + dir + "/x-1.", 0), 0u) << error;
  EXPECT_NE(error.find("No such file or directory"), std::string::npos) << error;
  EXPECT_FALSE(fs::exists(dir));
}

// A write that stops midway (the process's file size limit, as a full disk
// would) names the file and the reason, and leaves no part of it.
TEST(ResultFiles, AWriteCutShortLeavesNoPartOfTheFile) {
  TempDir tmp;
  const std::string dir = tmp.file("r");
  std::string error, name;
  ASSERT_TRUE(ResultFiles::prepare(dir, error)) << error;
  ResultFiles files(dir);
  rlimit saved{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &saved), 0);
  const auto previous = std::signal(SIGXFSZ, SIG_IGN);
  rlimit capped = saved;
  capped.rlim_cur = 100000;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &capped), 0);
  const bool written = files.write("x-1", random_bytes(300000, 5), name, error);
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &saved), 0);
  std::signal(SIGXFSZ, previous);
  EXPECT_FALSE(written);
  EXPECT_EQ(error.rfind("cannot write the result file " + dir + "/x-1.", 0), 0u) << error;
  EXPECT_NE(error.find("File too large"), std::string::npos) << error;
  EXPECT_TRUE(names_in(dir).empty());
}

TEST(ResultFiles, BelongsToOneStore) {
  TempDir tmp;
  const std::string dir = tmp.file("r");
  std::string error, name;
  ASSERT_TRUE(ResultFiles::prepare(dir, error)) << error;
  ResultFiles files(dir);
  ASSERT_TRUE(files.belongs_to("abc123", error)) << error;
  EXPECT_EQ(names_in(dir), (std::set<std::string>{".store-id"}));
  EXPECT_TRUE(files.belongs_to("abc123", error)) << error;
  EXPECT_FALSE(files.belongs_to("def456", error));
  EXPECT_NE(error.find("the result folder " + dir + " is the store abc123's, not this one's (def456"),
            std::string::npos)
      << error;
  TempDir other;
  ASSERT_TRUE(ResultFiles::prepare(other.file("r"), error)) << error;
  ResultFiles unowned(other.file("r"));
  ASSERT_TRUE(unowned.write("x-1", "bytes", name, error)) << error;
  EXPECT_FALSE(unowned.belongs_to("abc123", error));
  EXPECT_NE(error.find("holds result files but does not say whose"), std::string::npos) << error;
}

TEST(ResultFiles, RemoveAndSweepTouchOnlyResultFiles) {
  TempDir tmp;
  const std::string dir = tmp.file("r");
  std::string error, keep, drop, drop2;
  ASSERT_TRUE(ResultFiles::prepare(dir, error)) << error;
  ResultFiles files(dir);
  ASSERT_TRUE(files.write("x-1", "a", keep, error));
  ASSERT_TRUE(files.write("x-2", "b", drop, error));
  ASSERT_TRUE(files.write("x-3", "c", drop2, error));
  for (const char* other : {"notes.txt", "x.result.bak"}) std::fclose(std::fopen((dir + "/" + other).c_str(), "wb"));
  fs::create_directory(dir + "/sub.result");
  files.remove(drop2);
  files.remove(drop2);     // already gone: no error
  files.remove("../r");    // not a name write() makes: ignored
  EXPECT_TRUE(fs::exists(dir));
  EXPECT_EQ(files.sweep({keep}), 1u);
  EXPECT_EQ(names_in(dir), (std::set<std::string>{keep, "notes.txt", "x.result.bak", "sub.result"}));
}

TEST(ResultFiles, PrepareCreatesTheFolderOrNamesWhyNot) {
  TempDir tmp;
  std::string error;
  EXPECT_TRUE(ResultFiles::prepare(tmp.file("a/b/c"), error)) << error;
  EXPECT_TRUE(fs::is_directory(tmp.file("a/b/c")));
  EXPECT_TRUE(ResultFiles::prepare(tmp.file("a/b/c"), error)) << "an existing folder: " << error;
  std::fclose(std::fopen(tmp.file("plain").c_str(), "wb"));
  EXPECT_FALSE(ResultFiles::prepare(tmp.file("plain"), error));
  EXPECT_EQ(error, "cannot create the store's result folder " + tmp.file("plain") + ": a file of that name is in the way");
  EXPECT_FALSE(ResultFiles::prepare(tmp.file("plain/sub"), error));
  EXPECT_EQ(error.rfind("cannot create the store's result folder " + tmp.file("plain/sub") + ": ", 0), 0u) << error;
}

}  // namespace
}  // namespace impactsim::server
