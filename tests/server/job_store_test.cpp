// The SQLite job store: opening (memory, file, unwritable paths), the stable
// server id, jobs, results and sweeps round-tripping byte for byte, max_seq
// across a reopen and transactions that roll back unless committed.
#include "job_store.hpp"

#include <gtest/gtest.h>

#include "support/temp_dir.hpp"

#include <google/protobuf/util/time_util.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <sys/resource.h>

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

std::unique_ptr<JobStore> open_ok(const std::string& path) {
  std::string error;
  auto store = JobStore::open(path, error);
  EXPECT_NE(store, nullptr) << error;
  EXPECT_TRUE(store == nullptr || error.empty()) << error;
  return store;
}

v1::Scenario paper_proto(core::Preset preset) {
  return schema::to_proto(core::paper_scenario(preset));
}

v1::Job make_job(const std::string& id, v1::JobState state, const std::string& key = "") {
  v1::Job job;
  job.set_job_id(id);
  job.set_state(state);
  job.set_scenario_name("paper");
  job.set_idempotency_key(key);
  *job.mutable_submitted_at() = google::protobuf::util::TimeUtil::SecondsToTimestamp(1700000000);
  return job;
}

// A real result: the paper's baseline run, samples included.
v1::Result paper_result() {
  const core::Scenario s = core::paper_scenario(core::Preset::baseline);
  v1::Result r;
  schema::to_proto(core::simulate(s), s.name, r);
  return r;
}

v1::Sweep make_sweep(const std::string& id, int rows) {
  v1::Sweep s;
  s.set_sweep_id(id);
  s.add_axis_paths("simulation.dt");
  for (int i = 0; i < rows; ++i) {
    v1::SweepRow* row = s.add_rows();
    row->add_values(std::to_string(i));
    row->set_job_id(id + "-job" + std::to_string(i));
  }
  s.set_total(rows);
  return s;
}

bool is_hex_id(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  return true;
}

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

TEST(JobStoreOpen, ServerIdIsStableAcrossReopen) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  std::string id;
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    id = store->server_id();
    EXPECT_TRUE(is_hex_id(id)) << id;
  }
  for (int i = 0; i < 2; ++i) {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    EXPECT_EQ(store->server_id(), id);
  }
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

// Runs SQL on a store file with SQLite itself (the server closed), to damage it.
void raw_sql(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* msg = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &msg), SQLITE_OK) << (msg ? msg : "");
  sqlite3_free(msg);
  sqlite3_close(db);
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

// ---------------------------------------------------------------- jobs

TEST(JobStoreJobs, InsertThenUpdateRoundTrips) {
  auto store = open_ok(":memory:");
  ASSERT_NE(store, nullptr);
  const v1::Scenario sc = paper_proto(core::Preset::proposed);
  const std::string id = store->server_id() + "-00000001";
  v1::Job queued = make_job(id, v1::JOB_STATE_QUEUED, "key-1");
  queued.set_scenario_hash("0123456789abcdef");
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, queued, &sc)) << store->last_error();
    ASSERT_TRUE(tx.commit());
  }
  {
    auto jobs = store->load_jobs();
    ASSERT_EQ(jobs.size(), 1u);
    EXPECT_EQ(jobs[0].seq, 1);
    EXPECT_EQ(jobs[0].job.SerializeAsString(), queued.SerializeAsString());
    EXPECT_EQ(jobs[0].scenario.SerializeAsString(), sc.SerializeAsString());
  }
  // An update without a scenario replaces the job and keeps the scenario.
  v1::Job done = queued;
  done.set_state(v1::JOB_STATE_SUCCEEDED);
  done.set_progress(1.0);
  done.set_sim_time(1.18);
  done.mutable_summary()->set_end_reason(v1::END_REASON_IMPACT);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, done, nullptr)) << store->last_error();
    ASSERT_TRUE(tx.commit());
  }
  auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].seq, 1);
  EXPECT_EQ(jobs[0].job.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(jobs[0].job.SerializeAsString(), done.SerializeAsString());
  EXPECT_EQ(jobs[0].scenario.SerializeAsString(), sc.SerializeAsString());
  // Read back alone, by id.
  const std::optional<v1::Scenario> stored = store->get_scenario(id);
  ASSERT_TRUE(stored);
  EXPECT_EQ(stored->SerializeAsString(), sc.SerializeAsString());
  EXPECT_FALSE(store->get_scenario(id + "0"));
}

TEST(JobStoreJobs, ARowThatDoesNotParseIsReportedNeverSkipped) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  const v1::Scenario sc = paper_proto(core::Preset::proposed);
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, make_job("x-00000001", v1::JOB_STATE_SUCCEEDED), &sc));
    ASSERT_TRUE(tx.put_job(2, make_job("x-00000002", v1::JOB_STATE_SUCCEEDED), &sc));
    ASSERT_TRUE(tx.put_result("x-00000001", paper_result()));
    ASSERT_TRUE(tx.commit());
  }
  raw_sql(path, "UPDATE jobs SET job = x'ffffffff' WHERE seq = 2; "
                "UPDATE results SET result = x'ffffffff' WHERE job_id = 'x-00000001';");
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 2u) << "a damaged row is reported, not skipped";
  EXPECT_FALSE(jobs[0].damaged);
  EXPECT_TRUE(jobs[1].damaged);
  EXPECT_EQ(jobs[1].seq, 2);
  EXPECT_EQ(jobs[1].job.job_id(), "x-00000002");
  bool damaged = false;
  EXPECT_FALSE(store->get_result("x-00000001", &damaged));
  EXPECT_TRUE(damaged) << "a damaged result is not an absent one";
  EXPECT_FALSE(store->get_result("x-00000002", &damaged));
  EXPECT_FALSE(damaged);
}

TEST(JobStoreJobs, LoadedInSeqOrderAndSurviveReopen) {
  TempDir tmp;
  const std::string path = tmp.file("store/jobs.db");
  const v1::Scenario a = paper_proto(core::Preset::baseline);
  const v1::Scenario b = paper_proto(core::Preset::min_norm);
  std::string sid;
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    sid = store->server_id();
    JobStore::Transaction tx(*store);
    // Written out of order, one without an idempotency key.
    ASSERT_TRUE(tx.put_job(5, make_job(sid + "-00000005", v1::JOB_STATE_RUNNING, "k5"), &a));
    ASSERT_TRUE(tx.put_job(2, make_job(sid + "-00000002", v1::JOB_STATE_QUEUED), &b));
    ASSERT_TRUE(tx.commit());
  }
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 2u);
  EXPECT_EQ(jobs[0].seq, 2);
  EXPECT_EQ(jobs[0].job.job_id(), sid + "-00000002");
  EXPECT_EQ(jobs[0].job.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(jobs[0].scenario.SerializeAsString(), b.SerializeAsString());
  EXPECT_EQ(jobs[1].seq, 5);
  EXPECT_EQ(jobs[1].job.job_id(), sid + "-00000005");
  EXPECT_EQ(jobs[1].job.idempotency_key(), "k5");
  EXPECT_EQ(jobs[1].job.state(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(jobs[1].scenario.SerializeAsString(), a.SerializeAsString());
}

TEST(JobStoreJobs, MaxSeqAfterReopen) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    EXPECT_EQ(store->max_seq(), 0);
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(3, make_job("x-00000003", v1::JOB_STATE_QUEUED), &sc));
    ASSERT_TRUE(tx.put_job(7, make_job("x-00000007", v1::JOB_STATE_QUEUED), &sc));
    ASSERT_TRUE(tx.put_job(4, make_job("x-00000004", v1::JOB_STATE_QUEUED), &sc));
    ASSERT_TRUE(tx.commit());
  }
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->max_seq(), 7);
}

TEST(JobStoreJobs, DuplicateJobIdIsAnErrorThatNamesTheConstraint) {
  auto store = open_ok(":memory:");
  ASSERT_NE(store, nullptr);
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  const v1::Job first = make_job("x-00000001", v1::JOB_STATE_QUEUED);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, first, &sc));
    ASSERT_TRUE(tx.commit());
  }
  {
    JobStore::Transaction tx(*store);
    // Same job id under another seq: job_id is UNIQUE.
    EXPECT_FALSE(tx.put_job(2, make_job("x-00000001", v1::JOB_STATE_RUNNING), &sc));
  }  // rolled back
  EXPECT_NE(store->last_error().find("UNIQUE"), std::string::npos) << store->last_error();
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].seq, 1);
  EXPECT_EQ(jobs[0].job.SerializeAsString(), first.SerializeAsString());
}

// ---------------------------------------------------------------- results

TEST(JobStoreResults, RoundTripByteIdentical) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  const v1::Result result = paper_result();
  ASSERT_GT(result.samples_size(), 1000);
  ASSERT_TRUE(result.summary().has_first_impact());
  const std::string bytes = result.SerializeAsString();
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    {
      JobStore::Transaction tx(*store);
      ASSERT_TRUE(tx.put_result("x-00000001", result)) << store->last_error();
      ASSERT_TRUE(tx.commit());
    }
    const auto got = store->get_result("x-00000001");
    ASSERT_TRUE(got.has_value());
    EXPECT_EQ(got->SerializeAsString(), bytes);
    EXPECT_EQ(got->summary().first_impact().impulse(), result.summary().first_impact().impulse());
    EXPECT_FALSE(store->get_result("x-00000002").has_value());
  }
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  const auto got = store->get_result("x-00000001");
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->SerializeAsString(), bytes);
}

TEST(JobStoreResults, PutAgainReplaces) {
  auto store = open_ok(":memory:");
  ASSERT_NE(store, nullptr);
  v1::Result first;
  first.mutable_summary()->set_end_reason(v1::END_REASON_CANCELLED);
  const v1::Result second = paper_result();
  for (const v1::Result* r : {static_cast<const v1::Result*>(&first), &second}) {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_result("x-00000001", *r));
    ASSERT_TRUE(tx.commit());
  }
  const auto got = store->get_result("x-00000001");
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->SerializeAsString(), second.SerializeAsString());
}

// ---------------------------------------------------------------- sweeps

TEST(JobStoreSweeps, RoundTripInInsertionOrderAndReplace) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  const v1::Sweep s2 = make_sweep("x-s00000009", 2);
  const v1::Sweep s1 = make_sweep("x-s00000001", 3);
  v1::Sweep s2_new = s2;
  s2_new.set_finished(2);
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    {
      JobStore::Transaction tx(*store);
      ASSERT_TRUE(tx.put_sweep(s2));
      ASSERT_TRUE(tx.put_sweep(s1));
      ASSERT_TRUE(tx.commit());
    }
    const auto sweeps = store->load_sweeps();
    ASSERT_EQ(sweeps.size(), 2u);
    EXPECT_EQ(sweeps[0].SerializeAsString(), s2.SerializeAsString());
    EXPECT_EQ(sweeps[1].SerializeAsString(), s1.SerializeAsString());
    {
      JobStore::Transaction tx(*store);
      ASSERT_TRUE(tx.put_sweep(s2_new));
      ASSERT_TRUE(tx.commit());
    }
  }
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  const auto sweeps = store->load_sweeps();
  ASSERT_EQ(sweeps.size(), 2u);
  bool saw_new = false, saw_s1 = false;
  for (const auto& s : sweeps) {
    if (s.sweep_id() == s2.sweep_id()) saw_new = s.SerializeAsString() == s2_new.SerializeAsString();
    if (s.sweep_id() == s1.sweep_id()) saw_s1 = s.SerializeAsString() == s1.SerializeAsString();
  }
  EXPECT_TRUE(saw_new);
  EXPECT_TRUE(saw_s1);
}

// ---------------------------------------------------------------- transactions

TEST(JobStoreTransaction, DestroyedWithoutCommitLeavesNothing) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  v1::Result result;
  result.mutable_summary()->set_end_reason(v1::END_REASON_DURATION);
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    {
      JobStore::Transaction tx(*store);
      ASSERT_TRUE(tx.put_job(1, make_job("x-00000001", v1::JOB_STATE_QUEUED), &sc));
      ASSERT_TRUE(tx.put_result("x-00000001", result));
      ASSERT_TRUE(tx.put_sweep(make_sweep("x-s00000001", 1)));
    }  // no commit
    EXPECT_TRUE(store->load_jobs().empty());
    EXPECT_FALSE(store->get_result("x-00000001").has_value());
    EXPECT_TRUE(store->load_sweeps().empty());
    // The store is unlocked and usable afterwards.
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(2, make_job("x-00000002", v1::JOB_STATE_QUEUED), &sc));
    ASSERT_TRUE(tx.commit());
  }
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].job.job_id(), "x-00000002");
  EXPECT_EQ(store->max_seq(), 2);
  EXPECT_FALSE(store->get_result("x-00000001").has_value());
  EXPECT_TRUE(store->load_sweeps().empty());
}

TEST(JobStoreTransaction, NothingIsWrittenAfterCommit) {
  auto store = open_ok(":memory:");
  ASSERT_NE(store, nullptr);
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  JobStore::Transaction tx(*store);
  ASSERT_TRUE(tx.put_job(1, make_job("x-00000001", v1::JOB_STATE_QUEUED), &sc));
  ASSERT_TRUE(tx.commit());
  EXPECT_FALSE(tx.commit());
  EXPECT_FALSE(tx.put_job(2, make_job("x-00000002", v1::JOB_STATE_QUEUED), &sc));
  EXPECT_FALSE(tx.put_result("x-00000001", v1::Result()));
  EXPECT_FALSE(tx.put_sweep(make_sweep("x-s00000001", 1)));
}

}  // namespace
}  // namespace impactsim::server

namespace impactsim::server {
namespace {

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
