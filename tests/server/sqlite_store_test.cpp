// The SQLite backend's own cases: a memory store, files and folders that
// cannot be created, the exclusive lock, a read-only or damaged file refused
// at open, a full disk mid-transaction, and big results as files (written,
// read back or found damaged, removed, swept, the folder's owner). Its
// checkpoints are sqlite_checkpoints_test.cpp's; what every backend must do
// is job_store_test.cpp's.
#include "sqlite_store.hpp"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include "support/sqlite_fixtures.hpp"
#include "support/store_fixtures.hpp"
#include "support/temp_dir.hpp"

#include <google/protobuf/util/time_util.h>
#include <stdlib.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <thread>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"

namespace impactsim::server {
namespace {

namespace fs = std::filesystem;

using impactsim::testing::TempDir;
using namespace store_testing;
using namespace sqlite_testing;

// ---------------------------------------------------------------- opening

TEST(JobStoreOpen, MemoryStoreStartsEmpty) {
  auto store = open_ok(":memory:");
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(is_hex_id(store->server_id())) << store->server_id();
  EXPECT_EQ(store->server_id().size(), 6u);
  EXPECT_EQ(store->max_seq(), 0);
  EXPECT_TRUE(store->load_jobs().empty());
  EXPECT_TRUE(store->load_sweeps().empty());
  EXPECT_FALSE(store->get_result("nope-00000001").has_value());
}

// A new store's pages are SQLite's default 4 KiB (a result of 64 KiB or
// more is a file); a store made with 64 KiB pages, as from 2026-12-22 to
// 12-25, keeps them and works.
TEST(JobStoreOpen, ANewStoreHasSqlitesDefaultPagesAnOlderOneKeepsItsOwn) {
  TempDir tmp;
  const std::string fresh = tmp.file("fresh.db");
  ASSERT_NE(open_ok(fresh), nullptr);
  EXPECT_EQ(page_size_of(fresh), 4096);

  const std::string older = tmp.file("older.db");
  ASSERT_NO_FATAL_FAILURE(make_store_file(older, 65536));
  ASSERT_EQ(page_size_of(older), 65536);
  auto store = open_ok(older);
  ASSERT_NE(store, nullptr);
  {
    JobStore::Transaction tx(*store);
    const v1::Scenario scenario = paper_proto(core::Preset::baseline);
    ASSERT_TRUE(tx.put_job(1, make_job("x-00000001", v1::JOB_STATE_SUCCEEDED), &scenario));
    ASSERT_TRUE(tx.put_result("x-00000001", paper_result()));
    ASSERT_TRUE(tx.commit());
  }
  const std::optional<v1::Result> back = store->get_result("x-00000001");
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(back->SerializeAsString(), paper_result().SerializeAsString());
  EXPECT_EQ(page_size_of(older), 65536);
}

// The page cache keeps to its bound, on a new store and on an older one of
// 64 KiB pages, and a smaller bound is kept too (SQLite's own default,
// 2000 KiB, fails the lower bound on both).
TEST(JobStoreOpen, ThePageCacheStaysWithinItsBound) {
  TempDir tmp;
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  const v1::Result big = paper_result();  // ~0.3 MB with every sample
  int next = 1;
  // Writes `count` jobs with their results, then says how much the cache holds.
  auto fill = [&](SqliteStore& store, int count) {
    for (int i = 0; i < count; ++i, ++next) {
      JobStore::Transaction tx(store);
      const std::string id = "x-" + std::to_string(100000000 + next);
      EXPECT_TRUE(tx.put_job(next, make_job(id, v1::JOB_STATE_SUCCEEDED), &sc));
      EXPECT_TRUE(tx.put_result(id, big));
      EXPECT_TRUE(tx.commit());
    }
    return store.page_cache_used();
  };
  const std::int64_t bound = inline_results().page_cache_bytes;
  ASSERT_GE(bound, std::int64_t{4} << 20);
  std::string error;
  for (const int page : {4096, 65536}) {
    SCOPED_TRACE("pages of " + std::to_string(page) + " bytes");
    const std::string path = tmp.file("jobs-" + std::to_string(page) + ".db");
    ASSERT_NO_FATAL_FAILURE(make_store_file(path, page));
    for (int open = 0; open < 2; ++open) {  // a new file (or an older one), then opened again
      auto store = SqliteStore::open(path, error, inline_results());
      ASSERT_NE(store, nullptr) << error;
      ASSERT_EQ(page_size_of(path), page);
      // 60 results of ~0.3 MB: some 18 MB of pages pass through the cache.
      const std::int64_t used = fill(*store, 60);
      EXPECT_GT(used, bound / 2);
      EXPECT_LE(used, bound + bound / 8);  // each page's own header, ~300 bytes
    }
  }
  SqliteStore::Options small = inline_results();
  small.page_cache_bytes = std::int64_t{1} << 20;
  auto store = SqliteStore::open(tmp.file("small.db"), error, small);
  ASSERT_NE(store, nullptr) << error;
  const std::int64_t used = fill(*store, 20);
  EXPECT_GT(used, small.page_cache_bytes / 2);
  EXPECT_LE(used, small.page_cache_bytes + small.page_cache_bytes / 8);
}

TEST(JobStoreOpen, CreatesTheMissingDirectory) {
  TempDir tmp;
  ASSERT_FALSE(tmp.path().empty());
  const fs::path dir = tmp.path() / "not" / "yet" / "there";
  const std::string path = (dir / "jobs.db").string();
  ASSERT_FALSE(fs::exists(dir));
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(fs::is_directory(dir));
  EXPECT_TRUE(fs::is_regular_file(path));
  // Usable: a write lands.
  JobStore::Transaction tx(*store);
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  EXPECT_TRUE(tx.put_job(1, make_job("a-00000001", v1::JOB_STATE_QUEUED), &sc));
  EXPECT_TRUE(tx.commit());
}

TEST(JobStoreOpen, PathUnderARegularFileFailsNamingIt) {
  std::string error;
  auto store = JobStore::open("/etc/passwd/x/jobs.db", error);
  EXPECT_EQ(store, nullptr);
  EXPECT_NE(error.find("/etc/passwd"), std::string::npos) << error;
  std::printf("error: %s\n", error.c_str());
}

TEST(JobStoreOpen, FileUnderAPathThatIsAFileFailsNamingIt) {
  // The parent is a regular file itself: no directory can be created there.
  std::string error;
  auto store = JobStore::open("/etc/passwd/x", error);
  EXPECT_EQ(store, nullptr);
  EXPECT_NE(error.find("/etc/passwd"), std::string::npos) << error;
  std::printf("error: %s\n", error.c_str());
}

TEST(JobStoreOpen, UncreatableFileFailsNamingIt) {
  // /proc exists but no file can be created in it (not even by root).
  const std::string path = "/proc/impactsim-job-store-test.db";
  std::string error;
  auto store = JobStore::open(path, error);
  EXPECT_EQ(store, nullptr);
  EXPECT_NE(error.find(path), std::string::npos) << error;
  EXPECT_FALSE(fs::exists(path));
  std::printf("error: %s\n", error.c_str());
}

TEST(JobStoreOpen, ASecondServerOnTheSameFileIsRefusedNamingTheHolder) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  auto first = open_ok(path);
  ASSERT_NE(first, nullptr);
  std::string error;
  EXPECT_EQ(JobStore::open(path, error), nullptr);
  EXPECT_NE(error.find("the store " + path + " is in use by another impactsim-server (pid " +
                       std::to_string(getpid()) + ")"),
            std::string::npos)
      << error;
  EXPECT_NE(error.find(path + ".lock"), std::string::npos) << error;
  first.reset();  // the lock goes with its holder
  EXPECT_NE(open_ok(path), nullptr);
}

// Review: a symbolic link (or a hard link) to a store in use named another
// lock file, and a second server ran the first one's jobs.
TEST(JobStoreOpen, ASecondServerThroughALinkToTheSameFileIsRefused) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  auto first = open_ok(path);
  ASSERT_NE(first, nullptr);
  const std::string symlink = tmp.file("link.db"), hardlink = tmp.file("hard.db");
  ASSERT_EQ(::symlink("jobs.db", symlink.c_str()), 0);
  ASSERT_EQ(::link(path.c_str(), hardlink.c_str()), 0);
  std::string error;
  EXPECT_EQ(JobStore::open(symlink, error), nullptr);
  EXPECT_NE(error.find("the store " + symlink + " (" + path + ") is in use by another impactsim-server (pid " +
                       std::to_string(getpid()) + ")"),
            std::string::npos)
      << error;
  EXPECT_FALSE(fs::exists(symlink + ".lock")) << "the lock is the database's, beside it";
  EXPECT_FALSE(fs::exists(symlink + ".results"));
  error.clear();
  EXPECT_EQ(JobStore::open(hardlink, error), nullptr);
  EXPECT_NE(error.find("the store " + hardlink + " is in use by another impactsim-server under another name"),
            std::string::npos)
      << error;
  first.reset();
  // Alone, the store opens through its link, with its lock and results beside the file.
  EXPECT_NE(open_ok(symlink), nullptr);
  EXPECT_FALSE(fs::exists(symlink + ".results"));
}

TEST(JobStoreOpen, AReadOnlyFileIsRefusedAtOpenNotAtTheFirstSubmit) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  ASSERT_NE(open_ok(path), nullptr);
  // Root writes any file: the check runs as an unprivileged user, in a child.
  ASSERT_EQ(chmod(tmp.path().c_str(), 0777), 0);
  ASSERT_EQ(chmod(path.c_str(), 0444), 0);
  std::remove((path + ".lock").c_str());
  const pid_t child = fork();
  if (child == 0) {
    if (geteuid() == 0 && (setgid(65534) != 0 || setuid(65534) != 0)) _exit(3);
    std::string error;
    auto store = JobStore::open(path, error);
    const bool named = error.find("the store " + path + " is read-only") != std::string::npos;
    _exit(store == nullptr && named ? 0 : 1);
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "a read-only store was opened, or the error did not name it";
}

TEST(JobStoreOpen, ADamagedFileIsRefusedNamingTheCheck) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    JobStore::Transaction tx(*store);
    const v1::Scenario sc = paper_proto(core::Preset::proposed);
    for (int i = 1; i <= 50; ++i) ASSERT_TRUE(tx.put_job(i, make_job("x-" + std::to_string(i), v1::JOB_STATE_QUEUED), &sc));
    ASSERT_TRUE(tx.commit());
  }
  // Garbage over the second page (a b-tree page: the meta table's root).
  const int page = page_size_of(path);
  ASSERT_GT(page, 0);
  {
    std::FILE* f = std::fopen(path.c_str(), "r+b");
    ASSERT_NE(f, nullptr);
    std::fseek(f, page, SEEK_SET);
    const std::string garbage(static_cast<std::size_t>(page), '\xa5');
    std::fwrite(garbage.data(), 1, garbage.size(), f);
    std::fclose(f);
  }
  std::string error;
  EXPECT_EQ(JobStore::open(path, error), nullptr);
  EXPECT_NE(error.find("the store " + path + " is damaged (PRAGMA quick_check: "), std::string::npos) << error;
}

// ---------------------------------------------------------------- transactions

// A disk that fills mid-transaction (the store's files capped with
// RLIMIT_FSIZE): SQLite rolls the transaction back by itself, and nothing
// put after the failure may persist on its own. Every transaction is all or
// nothing; the reason says what failed. With the results in the WAL, and
// as files: then the files of a refused transaction do not outlive it (or
// the next open's sweep), and every committed one's is there. With the
// results as files a transaction writes a few 4 KiB pages into the WAL: the
// cap is 1 MiB there (each result file is 0.3 MB), 3 MiB with the results
// in the WAL.
class FullDisk : public ::testing::TestWithParam<bool> {};

TEST_P(FullDisk, AFullDiskMidTransactionLeavesAllOrNothing) {
  const bool files = GetParam();
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  std::string error;
  std::unique_ptr<JobStore> store = SqliteStore::open(path, error, files ? SqliteStore::Options() : inline_results());
  ASSERT_NE(store, nullptr) << error;
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  const v1::Result big = paper_result();  // ~0.3 MB with every sample

  rlimit saved{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &saved), 0);
  const auto previous = std::signal(SIGXFSZ, SIG_IGN);
  rlimit capped = saved;
  capped.rlim_cur = files ? 1 << 20 : 3 << 20;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &capped), 0);
  std::vector<int> committed, refused;
  std::string reason;
  for (int i = 1; i <= (files ? 200 : 60); ++i) {
    // Two jobs and a result per transaction: the result is the one that fills the disk.
    JobStore::Transaction tx(*store);
    const std::string a = "f-" + std::to_string(2 * i), b = "f-" + std::to_string(2 * i + 1);
    bool ok = tx.put_job(2 * i, make_job(a, v1::JOB_STATE_SUCCEEDED), &sc);
    ok = tx.put_result(a, big) && ok;
    ok = tx.put_job(2 * i + 1, make_job(b, v1::JOB_STATE_QUEUED), &sc) && ok;
    if (ok && tx.commit()) {
      committed.push_back(i);
    } else {
      refused.push_back(i);
      if (reason.empty()) reason = store->last_error();
    }
  }
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &saved), 0);
  std::signal(SIGXFSZ, previous);
  ASSERT_FALSE(refused.empty()) << "the cap was never reached";
  ASSERT_FALSE(committed.empty());
  // SQLite's words for it, "disk I/O error" (EFBIG) or "database or disk is
  // full" (ENOSPC), and the reason: the OS's where SQLite records it, the
  // store's own where a failed write into the WAL left SQLite without one.
  EXPECT_TRUE(reason.find("disk I/O error (File too large") != std::string::npos ||
              reason.find("full") != std::string::npos)
      << reason;

  store.reset();
  store = open_ok(path);
  ASSERT_NE(store, nullptr);
  std::set<std::string> present;
  for (const StoredJob& j : store->load_jobs()) present.insert(j.job.job_id());
  for (int i : committed) {
    EXPECT_TRUE(present.count("f-" + std::to_string(2 * i))) << i;
    EXPECT_TRUE(present.count("f-" + std::to_string(2 * i + 1))) << i;
    EXPECT_TRUE(store->get_result("f-" + std::to_string(2 * i)).has_value()) << i;
  }
  for (int i : refused) {
    EXPECT_FALSE(present.count("f-" + std::to_string(2 * i))) << "half of a refused transaction persisted: " << i;
    EXPECT_FALSE(present.count("f-" + std::to_string(2 * i + 1))) << "half of a refused transaction persisted: " << i;
  }
  if (files) {
    std::size_t result_files = 0;
    for (const auto& e : fs::directory_iterator(path + ".results")) result_files += e.path().extension() == ".result";
    EXPECT_EQ(result_files, committed.size()) << "a refused transaction's file outlived it";
  }
}

INSTANTIATE_TEST_SUITE_P(JobStoreTransaction, FullDisk, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& info) {
                           return info.param ? "results_as_files" : "results_in_the_wal";
                         });

// ---------------------------------------------------------------- result files

// A result with every sample is a file of its own in PATH.results/, written
// once; a summary stays a row (no file per job). Both read back the same,
// also after the store is opened again.
TEST(JobStoreResultFiles, ABigResultIsAFileBesideTheDatabaseASummaryARow) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    const std::uintmax_t wal_at_open = size_or_zero(path + "-wal");
    ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-1", full_result()));
    ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-2", summary_only()));
    // Written once: the WAL got the rows, not the result (as a row it
    // would hold the result's bytes and more).
    EXPECT_LT(size_or_zero(path + "-wal") - wal_at_open, full_result().ByteSizeLong());
  }
  const std::set<std::string> files = result_files(path);
  ASSERT_EQ(files.size(), 1u);
  EXPECT_EQ(files.begin()->rfind("x-1.", 0), 0u) << *files.begin();
  EXPECT_EQ(fs::file_size(path + ".results/" + *files.begin()), full_result().ByteSizeLong());
  EXPECT_EQ(count_rows(path, "result_files"), 1);
  EXPECT_EQ(count_rows(path, "results"), 1);
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->get_result("x-1")->SerializeAsString(), full_result().SerializeAsString());
  EXPECT_EQ(store->get_result("x-2")->SerializeAsString(), summary_only().SerializeAsString());
  EXPECT_EQ(store->describe(), "SQLite " + path + " (results of 64 KiB or more in " + path + ".results/)");
}

// A transaction that fails after it wrote a file removes that file, and
// the result committed before stays whole.
TEST(JobStoreResultFiles, ATransactionThatFailsAfterWritingAFileRemovesIt) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, make_job("x-1", v1::JOB_STATE_SUCCEEDED), &sc));
    ASSERT_TRUE(tx.put_result("x-1", full_result()));
    ASSERT_TRUE(tx.commit());
  }
  const std::set<std::string> committed = result_files(path);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_result("x-1", full_result()));
    ASSERT_TRUE(tx.put_result("x-2", full_result()));
    EXPECT_EQ(result_files(path).size(), 3u);
    EXPECT_FALSE(tx.put_job(2, make_job("x-1", v1::JOB_STATE_SUCCEEDED), &sc)) << "job_id is UNIQUE";
    EXPECT_FALSE(tx.commit());
  }
  EXPECT_EQ(result_files(path), committed);
  EXPECT_EQ(store->get_result("x-1")->SerializeAsString(), full_result().SerializeAsString());
  EXPECT_FALSE(store->get_result("x-2").has_value());
}

// A result whose file is missing, cut short or altered is damaged, never an
// absent result nor a wrong one, and the damage names the file.
TEST(JobStoreResultFiles, AMissingShortOrAlteredFileIsDamageNamingTheFile) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  for (const char* id : {"x-1", "x-2", "x-3", "x-4"}) ASSERT_NO_FATAL_FAILURE(put_result_now(*store, id, full_result()));
  std::map<std::string, std::string> file_of;
  for (const std::string& name : result_files(path)) file_of[name.substr(0, 3)] = path + ".results/" + name;
  ASSERT_EQ(file_of.size(), 4u);
  fs::remove(file_of["x-1"]);
  fs::resize_file(file_of["x-2"], 1000);
  {
    std::FILE* f = std::fopen(file_of["x-3"].c_str(), "r+b");
    ASSERT_NE(f, nullptr);
    std::fseek(f, 100000, SEEK_SET);
    const int c = std::fgetc(f);
    std::fseek(f, 100000, SEEK_SET);
    std::fputc(c ^ 0x10, f);
    std::fclose(f);
  }
  const std::pair<const char*, const char*> expected[] = {
      {"x-1", " is missing"}, {"x-2", " is 1000 bytes, not "}, {"x-3", " does not have the bytes that were written"}};
  for (const auto& [id, words] : expected) {
    std::string damage;
    EXPECT_FALSE(store->get_result(id, &damage).has_value()) << id;
    EXPECT_NE(damage.find("its file " + file_of[id] + words), std::string::npos) << id << ": " << damage;
  }
  std::string damage = "unset";
  EXPECT_TRUE(store->get_result("x-4", &damage).has_value());
  EXPECT_EQ(damage, "");
}

// A crash between a file's write and its commit, or between a commit and
// the removal it allowed, leaves a file that no row names: the next open
// removes it, and nothing else of the folder.
TEST(JobStoreResultFiles, FilesNoRowNamesAreRemovedAtOpen) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-1", full_result()));
  }
  const std::set<std::string> named = result_files(path);
  ASSERT_EQ(named.size(), 1u);
  for (const char* stray : {"x-2.17.result", "notes.txt"}) {
    std::FILE* f = std::fopen((path + ".results/" + stray).c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::fputs("left behind", f);
    std::fclose(f);
  }
  std::string error;
  auto store = SqliteStore::open(path, error);
  ASSERT_NE(store, nullptr) << error;
  EXPECT_EQ(result_files(path), named);
  EXPECT_EQ(store->swept_files(), 1u);
  // The server's startup line says so.
  EXPECT_EQ(store->describe(), "SQLite " + path + " (results of 64 KiB or more in " + path +
                                   ".results/; 1 result file(s) that no row named removed at open)");
  EXPECT_TRUE(fs::exists(path + ".results/notes.txt")) << "not a result file: not the store's to remove";
  EXPECT_TRUE(store->get_result("x-1").has_value());
}

// A result file that cannot be made fails its transaction, naming the
// file and the reason, and the transaction's other writes do not persist.
TEST(JobStoreResultFiles, AFileThatCannotBeWrittenFailsItsTransactionNamingIt) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  fs::remove_all(path + ".results");
  { std::FILE* f = std::fopen((path + ".results").c_str(), "wb"); ASSERT_NE(f, nullptr); std::fclose(f); }
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, make_job("x-1", v1::JOB_STATE_SUCCEEDED), &sc));
    EXPECT_FALSE(tx.put_result("x-1", full_result()));
    EXPECT_FALSE(tx.commit());
  }
  EXPECT_NE(store->last_error().find("cannot create the result file " + path + ".results/x-1."), std::string::npos)
      << store->last_error();
  EXPECT_NE(store->last_error().find("Not a directory"), std::string::npos) << store->last_error();
  EXPECT_TRUE(store->load_jobs().empty()) << "half of a failed transaction persisted";
  // A summary is still a row: the store goes on taking what it can.
  ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-2", summary_only()));
}

// A database moved away (or another restored in its place) without its
// result folder: the new database's open would sweep the other store's
// results. The folder says whose it is, and another store's is refused.
TEST(JobStoreResultFiles, AnotherStoresResultFolderIsRefusedAtOpenAndKept) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  std::string owner;
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    owner = store->server_id();
    ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-1", full_result()));
  }
  const std::set<std::string> files = result_files(path);
  ASSERT_EQ(files.size(), 1u);
  fs::rename(path, tmp.file("moved.db"));
  std::string error;
  EXPECT_EQ(JobStore::open(path, error), nullptr);
  EXPECT_NE(error.find("the result folder " + path + ".results is the store " + owner + "'s, not this one's"),
            std::string::npos)
      << error;
  EXPECT_EQ(result_files(path), files) << "another store's results were removed";
  // Both moved back together: it opens, with its result.
  fs::remove(path);
  fs::rename(tmp.file("moved.db"), path);
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(store->get_result("x-1").has_value());
}

TEST(JobStoreResultFiles, AFolderWithResultFilesThatSaysNotWhoseIsRefused) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  fs::create_directories(path + ".results");
  { std::FILE* f = std::fopen((path + ".results/x-1.7.result").c_str(), "wb"); ASSERT_NE(f, nullptr); std::fclose(f); }
  std::string error;
  EXPECT_EQ(JobStore::open(path, error), nullptr);
  EXPECT_NE(error.find("the result folder " + path + ".results holds result files but does not say whose"),
            std::string::npos)
      << error;
  EXPECT_TRUE(fs::exists(path + ".results/x-1.7.result"));
}

TEST(JobStoreResultFiles, AFileWhereTheResultFolderGoesIsRefusedAtOpenNamingIt) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  { std::FILE* f = std::fopen((path + ".results").c_str(), "wb"); ASSERT_NE(f, nullptr); std::fclose(f); }
  std::string error;
  EXPECT_EQ(JobStore::open(path, error), nullptr);
  EXPECT_NE(error.find("cannot create the store's result folder " + path + ".results"), std::string::npos) << error;
}

TEST(JobStoreResultFiles, AResultFolderThatCannotBeWrittenIsRefusedAtOpen) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  ASSERT_NE(open_ok(path), nullptr);
  // Root writes anywhere: the check runs as an unprivileged user, in a child.
  ASSERT_EQ(chmod(tmp.path().c_str(), 0777), 0);
  for (const std::string& f : {path, path + "-wal", path + "-shm", path + ".lock"}) chmod(f.c_str(), 0666);
  ASSERT_EQ(chmod((path + ".results").c_str(), 0555), 0);
  const pid_t child = fork();
  if (child == 0) {
    if (geteuid() == 0 && (setgid(65534) != 0 || setuid(65534) != 0)) _exit(3);
    std::string error;
    auto store = JobStore::open(path, error);
    const bool named = error.find("the store's result folder " + path + ".results cannot be written") != std::string::npos;
    _exit(store == nullptr && named ? 0 : 1);
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "a store whose result folder is read-only was opened, or the error did not name it";
}

// A store made before result files keeps its big results as rows: they read
// back, and a result put again becomes a file, its row gone.
TEST(JobStoreResultFiles, AnOlderStoresResultRowsReadBackAndGiveWayToFiles) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  {
    std::string error;
    auto before = SqliteStore::open(path, error, inline_results());
    ASSERT_NE(before, nullptr) << error;
    ASSERT_NO_FATAL_FAILURE(put_result_now(*before, "x-1", full_result()));
    ASSERT_NO_FATAL_FAILURE(put_result_now(*before, "x-2", full_result()));
  }
  EXPECT_TRUE(result_files(path).empty());
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->get_result("x-1")->SerializeAsString(), full_result().SerializeAsString());
  ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-2", full_result()));
  EXPECT_EQ(result_files(path).size(), 1u);
  EXPECT_EQ(count_rows(path, "results"), 1);
  EXPECT_EQ(store->get_result("x-2")->SerializeAsString(), full_result().SerializeAsString());
  const auto sizes = store->load_result_sizes();
  EXPECT_EQ(sizes.size(), 2u);
}

// A memory store has no folder: its results, however big, are rows.
TEST(JobStoreResultFiles, AMemoryStoreKeepsEveryResultInTheDatabase) {
  auto store = open_ok(":memory:");
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->describe(), "SQLite :memory:");
  ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-1", full_result()));
  EXPECT_EQ(store->get_result("x-1")->SerializeAsString(), full_result().SerializeAsString());
  EXPECT_FALSE(fs::exists(":memory:.results"));
}

}  // namespace
}  // namespace impactsim::server
