// The SQLite store's checkpoints (sqlite_checkpoints.cpp): the WAL moved
// into the file by the background thread from 4 MiB, the bound a commit
// enforces itself, another process's reader that holds the WAL, and the
// removals of result files that wait for a checkpoint to put their
// commits on disk.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <chrono>
#include <optional>
#include <set>
#include <string>
#include <thread>

#include "sqlite_store.hpp"
#include "support/sqlite_fixtures.hpp"
#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

using impactsim::testing::TempDir;
using namespace store_testing;
using namespace sqlite_testing;

// ---------------------------------------------------------------- the WAL

// A store file at each page size: a new one's 4 KiB (SQLite's default),
// and the 64 KiB of a store made from 2026-12-22 to 12-25.
class WalAtPageSize : public ::testing::TestWithParam<int> {
 protected:
  void SetUp() override {
    path_ = tmp_.file("jobs.db");
    ASSERT_NO_FATAL_FAILURE(make_store_file(path_, page()));
  }
  int page() const { return GetParam(); }
  TempDir tmp_;
  std::string path_;
};

// The write-ahead log is checkpointed into the file by the store's own
// thread once it holds about 4 MiB, whatever the page size: not at
// SQLite's 1000 pages (64 MiB of an older store's 64 KiB pages), nor at 64
// of a new store's 4 KiB (256 KiB). 5 full results (a WAL of 2.9 MB at 64 KiB
// pages, where a result's commit writes ~9 pages) stay in the WAL; after 40
// (9 MB of results) the file has them, the WAL stayed within its bound and
// one commit, and every one reads back the same after the store is closed
// and opened again.
TEST_P(WalAtPageSize, TheWriteAheadLogIsCheckpointedInTheBackgroundFromFourMebibytes) {
  const std::string& path = path_;
  std::string error;
  auto store = SqliteStore::open(path, error, inline_results());
  ASSERT_NE(store, nullptr) << error;
  ASSERT_EQ(page_size_of(path), page());
  ASSERT_NO_FATAL_FAILURE(write_full_results(*store, 1, 5));
  EXPECT_GT(size_or_zero(path + "-wal"), 1u << 20);
  EXPECT_EQ(store->background_checkpoints(), 0u) << "checkpointed before 4 MiB";
  std::uintmax_t largest = 0;
  ASSERT_NO_FATAL_FAILURE(write_watching_the_wal(*store, path, 6, 40, largest));
  // What the file must get: all but what a WAL that started again near
  // the end may hold unasked for (under 4 MiB and a commit). Behaviour,
  // not speed: waited for as long as a loaded machine may need.
  const std::uintmax_t at_least = 40 * full_result().ByteSizeLong() - (5u << 20);
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while ((store->background_checkpoints() == 0 || size_or_zero(path) < at_least) &&
         std::chrono::steady_clock::now() < give_up)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_GE(store->background_checkpoints(), 1u);
  EXPECT_GE(size_or_zero(path), at_least) << "the file never got the WAL's results";
  EXPECT_LE(largest, (16u << 20) + (1u << 20)) << "the WAL outgrew its bound (16 MiB) and a commit";
  store.reset();
  std::unique_ptr<JobStore> again = open_ok(path);  // its quick_check passes
  ASSERT_NE(again, nullptr);
  const std::string expected = full_result().SerializeAsString();
  for (int i = 1; i <= 40; ++i) {
    const std::optional<v1::Result> back = again->get_result("x-" + std::to_string(i));
    ASSERT_TRUE(back.has_value()) << i;
    EXPECT_EQ(back->SerializeAsString(), expected) << i;
  }
}

// The bound: with no background checkpoints (the thread kept off), a commit
// that finds the WAL at its bound checkpoints it first, and the WAL is
// written again from its start. 40 full results (9 MB) through a WAL
// bounded at 2 MiB: it never holds more than the bound and one result.
TEST_P(WalAtPageSize, TheWriteAheadLogStaysWithinItsBound) {
  const std::string& path = path_;
  std::string error;
  auto store = SqliteStore::open(path, error, bound_only());
  ASSERT_NE(store, nullptr) << error;
  std::uintmax_t largest = 0;
  ASSERT_NO_FATAL_FAILURE(write_watching_the_wal(*store, path, 1, 40, largest));
  // The bound, less a frame, and one commit: the result and ~9 pages.
  const std::uintmax_t one_commit = full_result().ByteSizeLong() + 9 * (static_cast<std::uintmax_t>(page()) + 24);
  EXPECT_LE(largest, (2u << 20) + one_commit) << "the WAL outgrew its bound";
  EXPECT_GE(store->bound_checkpoints(), 3u);
  EXPECT_EQ(store->background_checkpoints(), 0u);
  EXPECT_GT(size_or_zero(path), 6u << 20) << "the file did not get the checkpointed results";
}

INSTANTIATE_TEST_SUITE_P(SqliteCheckpoints, WalAtPageSize, ::testing::Values(65536, 4096),
                         [](const ::testing::TestParamInfo<int>& info) {
                           return "pages_of_" + std::to_string(info.param);
                         });

// Another process reading the file (the sqlite3 shell, a backup) keeps the
// bound's checkpoint from finishing: the commits go on, each without
// waiting for that reader, and the checkpoint is tried again only as the
// WAL grows by another checkpoint's worth, not at every commit. Once the
// reader is gone the next one finishes and the WAL starts again.
TEST(SqliteCheckpoints, AReaderThatHoldsTheWriteAheadLogDelaysTheBoundNotTheCommits) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  std::string error;
  auto store = SqliteStore::open(path, error, bound_only());
  ASSERT_NE(store, nullptr) << error;
  ASSERT_NO_FATAL_FAILURE(write_full_results(*store, 1, 1));
  sqlite3* reader = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path.c_str(), &reader, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(reader, "BEGIN; SELECT count(*) FROM jobs;", nullptr, nullptr, nullptr), SQLITE_OK);
  std::uintmax_t largest = 0;
  ASSERT_NO_FATAL_FAILURE(write_watching_the_wal(*store, path, 2, 40, largest));
  EXPECT_GT(largest, 4u << 20) << "the reader did not hold the WAL";
  EXPECT_GE(store->failed_checkpoints(), 1u);
  EXPECT_LE(store->failed_checkpoints(), 1 + largest / (1u << 20)) << "tried at every commit";
  EXPECT_EQ(store->bound_checkpoints(), 0u);
  ASSERT_EQ(sqlite3_exec(reader, "COMMIT", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(reader);
  for (int i = 41; i <= 60 && store->bound_checkpoints() == 0; ++i)
    ASSERT_NO_FATAL_FAILURE(write_full_results(*store, i, 1));
  EXPECT_GE(store->bound_checkpoints(), 1u) << "never checkpointed once the reader was gone";
}

// ---------------------------------------------------------------- removals

// A file leaves only after the commit of the transaction that replaced or
// deleted its result has reached the disk (a checkpoint that copied the
// whole WAL); a transaction rolled back leaves no file of its own.
TEST(SqliteCheckpoints, AFileIsRemovedOnlyOnceItsReplacementOrDeletionIsOnDisk) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  std::string error;
  auto store = SqliteStore::open(path, error);
  ASSERT_NE(store, nullptr) << error;
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, make_job("x-1", v1::JOB_STATE_SUCCEEDED), &sc));
    ASSERT_TRUE(tx.put_result("x-1", full_result()));
    ASSERT_TRUE(tx.commit());
  }
  const std::set<std::string> first = result_files(path);
  ASSERT_EQ(first.size(), 1u);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_result("x-1", full_result()));
    EXPECT_EQ(result_files(path).size(), 2u) << "the replacement is written before the commit";
    ASSERT_TRUE(tx.commit());
  }
  EXPECT_EQ(result_files(path).size(), 2u) << "removed before its removal's commit was on disk";
  EXPECT_EQ(store->pending_removals(), 1u);
  ASSERT_TRUE(store->checkpoint());
  EXPECT_EQ(store->pending_removals(), 0u);
  const std::set<std::string> second = result_files(path);
  ASSERT_EQ(second.size(), 1u);
  EXPECT_NE(*second.begin(), *first.begin()) << "a replacement is a new file";
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_result("x-1", full_result()));
    ASSERT_TRUE(tx.delete_job("x-1"));
  }  // rolled back
  ASSERT_TRUE(store->checkpoint());
  EXPECT_EQ(result_files(path), second) << "a rolled-back transaction left or removed a file";
  ASSERT_TRUE(store->get_result("x-1").has_value());
  {
    // Twice in one transaction, then a summary in the file's place.
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_result("x-1", full_result()));
    ASSERT_TRUE(tx.put_result("x-1", full_result()));
    ASSERT_TRUE(tx.put_result("x-1", summary_only()));
    ASSERT_TRUE(tx.commit());
  }
  ASSERT_TRUE(store->checkpoint());
  EXPECT_TRUE(result_files(path).empty());
  EXPECT_EQ(store->get_result("x-1")->SerializeAsString(), summary_only().SerializeAsString());
  ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-1", full_result()));
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.delete_job("x-1"));
    ASSERT_TRUE(tx.commit());
  }
  EXPECT_EQ(result_files(path).size(), 1u);
  EXPECT_FALSE(store->get_result("x-1").has_value());
  EXPECT_TRUE(store->load_result_sizes().empty());
  ASSERT_TRUE(store->checkpoint());
  EXPECT_TRUE(result_files(path).empty());
}

// Retention deletes many results at once: from kRemovalsPerCheckpoint on,
// their commit asks the checkpointer for a pass, and their files go without
// waiting for 4 MiB of WAL.
TEST(SqliteCheckpoints, ManyRemovalsAskForACheckpointOfTheirOwn) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  std::string error;
  auto store = SqliteStore::open(path, error);
  ASSERT_NE(store, nullptr) << error;
  const int n = static_cast<int>(SqliteStore::kRemovalsPerCheckpoint);
  {
    JobStore::Transaction tx(*store);
    for (int i = 0; i < n; ++i) ASSERT_TRUE(tx.put_result("x-" + std::to_string(i), full_result()));
    ASSERT_TRUE(tx.commit());
  }
  ASSERT_EQ(result_files(path).size(), static_cast<std::size_t>(n));
  {
    JobStore::Transaction tx(*store);
    for (int i = 0; i < n; ++i) ASSERT_TRUE(tx.delete_job("x-" + std::to_string(i)));
    ASSERT_TRUE(tx.commit());
  }
  // Behaviour, not speed: waited for as long as a loaded machine may need.
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (!result_files(path).empty() && std::chrono::steady_clock::now() < give_up)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_TRUE(result_files(path).empty());
  EXPECT_EQ(store->pending_removals(), 0u);
}

// Removals still waiting when the store closes are the next open's sweep's.
TEST(SqliteCheckpoints, RemovalsWaitingAtCloseAreSweptAtTheNextOpen) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  std::set<std::string> kept;
  {
    std::string error;
    auto store = SqliteStore::open(path, error);
    ASSERT_NE(store, nullptr) << error;
    ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-1", full_result()));
    ASSERT_NO_FATAL_FAILURE(put_result_now(*store, "x-1", full_result()));
    ASSERT_EQ(store->pending_removals(), 1u);
    ASSERT_EQ(result_files(path).size(), 2u);
  }
  std::string error;
  auto store = SqliteStore::open(path, error);
  ASSERT_NE(store, nullptr) << error;
  EXPECT_EQ(store->swept_files(), 1u);
  EXPECT_EQ(result_files(path).size(), 1u);
  EXPECT_EQ(store->get_result("x-1")->SerializeAsString(), full_result().SerializeAsString());
}

}  // namespace
}  // namespace impactsim::server
