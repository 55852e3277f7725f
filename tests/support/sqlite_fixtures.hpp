// What the SQLite store's tests share (sqlite_store_test,
// sqlite_checkpoints_test): full results to write, the files and rows to
// look at, and store options that keep results in the WAL.
#pragma once

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <set>
#include <string>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "sqlite_store.hpp"
#include "support/store_fixtures.hpp"

namespace impactsim::server::sqlite_testing {

namespace fs = std::filesystem;
using namespace store_testing;

// The page size the file's header records (bytes 16-17, big-endian; 1 means 65536).
inline int page_size_of(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return -1;
  unsigned char header[18] = {};
  const std::size_t got = std::fread(header, 1, sizeof header, f);
  std::fclose(f);
  if (got != sizeof header) return -1;
  const int size = header[16] << 8 | header[17];
  return size == 1 ? 65536 : size;
}

// The paper's baseline with every sample, as the server stores it (columns).
inline const v1::Result& full_result() {
  static const v1::Result full = [] {
    core::Scenario scenario = core::paper_scenario(core::Preset::baseline);
    scenario.simulation.sample_every = 1;
    const core::Result run = core::simulate(scenario);
    v1::Result r;
    schema::to_proto(run, scenario.name, r, false);
    schema::to_columns(run.samples, 1, *r.mutable_columns());
    return r;
  }();
  return full;
}

// Writes `count` full paper results, one transaction each, from job `first` on.
inline void write_full_results(JobStore& store, int first, int count) {
  ASSERT_GT(full_result().ByteSizeLong(), 200000u);
  const v1::Scenario proto = paper_proto(core::Preset::baseline);
  for (int i = first; i < first + count; ++i) {
    JobStore::Transaction tx(store);
    const std::string id = "x-" + std::to_string(i);
    ASSERT_TRUE(tx.put_job(i, make_job(id, v1::JOB_STATE_SUCCEEDED), &proto));
    ASSERT_TRUE(tx.put_result(id, full_result()));
    ASSERT_TRUE(tx.commit());
  }
}

// A store file of `page` bytes pages at `path`: a new one (SQLite's default
// 4 KiB), or one made before with other pages (64 KiB from 2026-12-22 to 12-25).
inline void make_store_file(const std::string& path, int page) {
  if (page == 4096) return;  // a new store's
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  const std::string sql = "PRAGMA page_size=" + std::to_string(page) + "; CREATE TABLE before(x)";
  ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
}

inline std::uintmax_t size_or_zero(const std::string& path) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  return ec ? 0 : size;
}

// Writes full results `first`..`last`, one commit each, into the store at
// `path`; `largest`: the WAL file's largest size meanwhile.
inline void write_watching_the_wal(JobStore& store, const std::string& path, int first, int last, std::uintmax_t& largest) {
  largest = 0;
  for (int i = first; i <= last; ++i) {
    ASSERT_NO_FATAL_FAILURE(write_full_results(store, i, 1));
    largest = std::max(largest, size_or_zero(path + "-wal"));
  }
}

// Every result a row of the database, however big: what the WAL's tests
// write through it.
inline SqliteStore::Options inline_results() {
  SqliteStore::Options options;
  options.result_file_bytes = SIZE_MAX;
  return options;
}

// Checkpoints at the bound alone (the background thread kept off): from 1
// MiB, bounded at 2 MiB.
inline SqliteStore::Options bound_only() {
  SqliteStore::Options wal = inline_results();
  wal.checkpoint_bytes = 1 << 20;
  wal.wal_limit_bytes = 2 << 20;
  wal.background = false;
  return wal;
}

// The result files (*.result) of the store at `path`, by name.
inline std::set<std::string> result_files(const std::string& path) {
  std::set<std::string> names;
  std::error_code ec;
  for (fs::directory_iterator it(path + ".results", ec), end; !ec && it != end; it.increment(ec))
    if (it->path().extension() == ".result") names.insert(it->path().filename().string());
  return names;
}

inline std::int64_t count_rows(const std::string& path, const std::string& table) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* q = nullptr;
  std::int64_t n = -1;
  if (sqlite3_prepare_v2(db, ("SELECT count(*) FROM " + table).c_str(), -1, &q, nullptr) == SQLITE_OK &&
      sqlite3_step(q) == SQLITE_ROW)
    n = sqlite3_column_int64(q, 0);
  sqlite3_finalize(q);
  sqlite3_close(db);
  return n;
}

inline void put_result_now(JobStore& store, const std::string& id, const v1::Result& r) {
  JobStore::Transaction tx(store);
  ASSERT_TRUE(tx.put_result(id, r)) << store.last_error();
  ASSERT_TRUE(tx.commit()) << store.last_error();
}

inline v1::Result summary_only() {
  v1::Result small;
  *small.mutable_summary() = full_result().summary();
  return small;
}

}  // namespace impactsim::server::sqlite_testing
