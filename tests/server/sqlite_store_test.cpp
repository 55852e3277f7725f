// The SQLite backend's own cases: a memory store, files and folders that
// cannot be created, the exclusive lock, a read-only or damaged file refused
// at open, and a full disk mid-transaction. What every backend must do is
// job_store_test.cpp's.
#include "sqlite_store.hpp"

#include <gtest/gtest.h>

#include "support/store_fixtures.hpp"
#include "support/temp_dir.hpp"

#include <google/protobuf/util/time_util.h>
#include <stdlib.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <set>
#include <string>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"

namespace impactsim::server {
namespace {

namespace fs = std::filesystem;

using impactsim::testing::TempDir;
using namespace store_testing;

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
  // Garbage over the second page (a b-tree page of the jobs table).
  {
    std::FILE* f = std::fopen(path.c_str(), "r+b");
    ASSERT_NE(f, nullptr);
    std::fseek(f, 4096, SEEK_SET);
    const std::string garbage(4096, '\xa5');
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
// nothing; the reason says what failed.
TEST(JobStoreTransaction, AFullDiskMidTransactionLeavesAllOrNothing) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  const v1::Result big = paper_result();  // ~0.3 MB with every sample

  rlimit saved{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &saved), 0);
  const auto previous = std::signal(SIGXFSZ, SIG_IGN);
  rlimit capped = saved;
  capped.rlim_cur = 3 << 20;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &capped), 0);
  std::vector<int> committed, refused;
  std::string reason;
  for (int i = 1; i <= 60; ++i) {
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
  // SQLite's words for it: "disk I/O error" (EFBIG, with the OS reason where
  // SQLite records it) or "database or disk is full" (ENOSPC).
  EXPECT_TRUE(reason.find("disk I/O error") != std::string::npos || reason.find("full") != std::string::npos)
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
}

}  // namespace
}  // namespace impactsim::server
