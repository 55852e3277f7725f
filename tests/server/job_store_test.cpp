// The job store's suite, run unchanged against both backends (SQLite and a
// real PostgreSQL that the test starts): the stable server id, jobs, results
// and sweeps round-tripping byte for byte, a damaged row reported never
// skipped, max_seq across a reopen, the UNIQUE job id and transactions that
// are all or nothing. Each backend's own cases are in sqlite_store_test.cpp
// and pg_store_test.cpp.
#include "job_store.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <sqlite3.h>

#include <google/protobuf/util/time_util.h>

#include <cctype>
#include <memory>
#include <string>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "support/postgres.hpp"
#include "support/store_fixtures.hpp"
#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

using impactsim::testing::PostgresServer;
using impactsim::testing::TempDir;
using namespace store_testing;

// What the suite needs of a backend: a new empty store, and SQL run beside
// the store (to damage a row).
class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string fresh() = 0;
  virtual void raw_sql(const std::string& spec, const std::string& sql) = 0;
  virtual std::string bytes_literal(const std::string& hex) const = 0;
};

class SqliteBackend final : public Backend {
 public:
  std::string fresh() override { return tmp_.file("store-" + std::to_string(++n_) + "/jobs.db"); }
  void raw_sql(const std::string& path, const std::string& sql) override {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    char* msg = nullptr;
    EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &msg), SQLITE_OK) << (msg ? msg : "");
    sqlite3_free(msg);
    sqlite3_close(db);
  }
  std::string bytes_literal(const std::string& hex) const override { return "x'" + hex + "'"; }

 private:
  TempDir tmp_;
  int n_ = 0;
};

// One PostgreSQL server for the whole binary, a database per test.
class PostgresBackend final : public Backend {
 public:
  std::string fresh() override {
    if (!server()) return "";
    const std::string uri = server()->fresh_database();
    EXPECT_FALSE(uri.empty());
    return uri;
  }
  void raw_sql(const std::string& uri, const std::string& sql) override {
    ASSERT_NE(server(), nullptr);
    const std::string db = uri.substr(uri.rfind('/') + 1);
    EXPECT_EQ(server()->sql(sql, db), "");
  }
  std::string bytes_literal(const std::string& hex) const override { return "'\\x" + hex + "'::bytea"; }

  static PostgresServer* server() { return &store_testing::postgres(); }
};

class JobStoreTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (GetParam() == "sqlite") backend_ = std::make_unique<SqliteBackend>();
    else backend_ = std::make_unique<PostgresBackend>();
  }
  std::string fresh() { return backend_->fresh(); }
  Backend& backend() { return *backend_; }

 private:
  std::unique_ptr<Backend> backend_;
};

INSTANTIATE_TEST_SUITE_P(Backends, JobStoreTest, ::testing::Values("sqlite", "postgresql"),
                         [](const ::testing::TestParamInfo<std::string>& info) { return info.param; });

TEST_P(JobStoreTest, AFreshStoreIsEmpty) {
  auto store = open_ok(fresh());
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(is_hex_id(store->server_id())) << store->server_id();
  EXPECT_EQ(store->server_id().size(), 6u);
  EXPECT_EQ(store->max_seq(), 0);
  EXPECT_TRUE(store->load_jobs().empty());
  EXPECT_TRUE(store->load_sweeps().empty());
  EXPECT_TRUE(store->load_result_sizes().empty());
  EXPECT_FALSE(store->get_result("nope-00000001").has_value());
  EXPECT_FALSE(store->get_scenario("nope-00000001").has_value());
}

TEST_P(JobStoreTest, ServerIdIsStableAcrossReopen) {
  const std::string path = fresh();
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

TEST_P(JobStoreTest, InsertThenUpdateRoundTrips) {
  auto store = open_ok(fresh());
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

TEST_P(JobStoreTest, ARowThatDoesNotParseIsReportedNeverSkipped) {
  const std::string path = fresh();
  const v1::Scenario sc = paper_proto(core::Preset::proposed);
  // A summary: a row of the results table on every backend (a SQLite
  // store's big results are files, whose damage sqlite_store_test covers).
  v1::Result small;
  *small.mutable_summary() = paper_result().summary();
  {
    auto store = open_ok(path);
    ASSERT_NE(store, nullptr);
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, make_job("x-00000001", v1::JOB_STATE_SUCCEEDED), &sc));
    ASSERT_TRUE(tx.put_job(2, make_job("x-00000002", v1::JOB_STATE_SUCCEEDED), &sc));
    ASSERT_TRUE(tx.put_result("x-00000001", small));
    ASSERT_TRUE(tx.commit());
  }
  backend().raw_sql(path, "UPDATE jobs SET job = " + backend().bytes_literal("ffffffff") + " WHERE seq = 2");
  backend().raw_sql(path, "UPDATE results SET result = " + backend().bytes_literal("ffffffff") +
                              " WHERE job_id = 'x-00000001'");
  auto store = open_ok(path);
  ASSERT_NE(store, nullptr);
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 2u) << "a damaged row is reported, not skipped";
  EXPECT_FALSE(jobs[0].damaged);
  EXPECT_TRUE(jobs[1].damaged);
  EXPECT_EQ(jobs[1].seq, 2);
  EXPECT_EQ(jobs[1].job.job_id(), "x-00000002");
  std::string damage;
  EXPECT_FALSE(store->get_result("x-00000001", &damage));
  EXPECT_EQ(damage, "its row does not parse") << "a damaged result is not an absent one";
  EXPECT_FALSE(store->get_result("x-00000002", &damage));
  EXPECT_EQ(damage, "");
}

TEST_P(JobStoreTest, LoadedInSeqOrderAndSurviveReopen) {
  const std::string path = fresh();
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

TEST_P(JobStoreTest, MaxSeqAfterReopen) {
  const std::string path = fresh();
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

TEST_P(JobStoreTest, DuplicateJobIdIsAnErrorThatNamesTheConstraint) {
  auto store = open_ok(fresh());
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
  // SQLite: "UNIQUE constraint failed: jobs.job_id"; PostgreSQL: "duplicate
  // key value violates unique constraint "jobs_job_id_key"".
  std::string error = store->last_error();
  for (char& c : error) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  EXPECT_NE(error.find("unique"), std::string::npos) << store->last_error();
  EXPECT_NE(error.find("job_id"), std::string::npos) << store->last_error();
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].seq, 1);
  EXPECT_EQ(jobs[0].job.SerializeAsString(), first.SerializeAsString());
}

TEST_P(JobStoreTest, RoundTripByteIdentical) {
  const std::string path = fresh();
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

TEST_P(JobStoreTest, PutAgainReplaces) {
  auto store = open_ok(fresh());
  ASSERT_NE(store, nullptr);
  v1::Result first;
  first.mutable_summary()->set_end_reason(v1::END_REASON_CANCELLED);
  const v1::Result second = paper_result();
  // Small over big and back (a SQLite store's row, then its file, then its row).
  const v1::Result* const in_turn[] = {&first, &second, &first, &second};
  for (const v1::Result* r : in_turn) {
    {
      JobStore::Transaction tx(*store);
      ASSERT_TRUE(tx.put_result("x-00000001", *r));
      ASSERT_TRUE(tx.commit());
    }
    const auto got = store->get_result("x-00000001");
    ASSERT_TRUE(got.has_value());
    EXPECT_EQ(got->SerializeAsString(), r->SerializeAsString());
    const auto sizes = store->load_result_sizes();
    ASSERT_EQ(sizes.size(), 1u);
    EXPECT_EQ(sizes.at("x-00000001"), r->ByteSizeLong());
  }
}

TEST_P(JobStoreTest, RoundTripInInsertionOrderAndReplace) {
  const std::string path = fresh();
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

TEST_P(JobStoreTest, DestroyedWithoutCommitLeavesNothing) {
  const std::string path = fresh();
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

TEST_P(JobStoreTest, NothingIsWrittenAfterCommit) {
  auto store = open_ok(fresh());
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

TEST_P(JobStoreTest, ResultSizesAreTheStoredBytes) {
  auto store = open_ok(fresh());
  ASSERT_NE(store, nullptr);
  const v1::Result big = paper_result();
  v1::Result small;
  small.mutable_summary()->set_end_reason(v1::END_REASON_CANCELLED);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_result("x-00000001", big));
    ASSERT_TRUE(tx.put_result("x-00000002", small));
    ASSERT_TRUE(tx.commit());
  }
  const auto sizes = store->load_result_sizes();
  ASSERT_EQ(sizes.size(), 2u);
  EXPECT_EQ(sizes.at("x-00000001"), big.ByteSizeLong());
  EXPECT_EQ(sizes.at("x-00000002"), small.ByteSizeLong());
}

TEST_P(JobStoreTest, DeleteJobTakesItsResultAndNothingElse) {
  auto store = open_ok(fresh());
  ASSERT_NE(store, nullptr);
  const v1::Scenario sc = paper_proto(core::Preset::baseline);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, make_job("x-00000001", v1::JOB_STATE_SUCCEEDED), &sc));
    ASSERT_TRUE(tx.put_job(2, make_job("x-00000002", v1::JOB_STATE_SUCCEEDED), &sc));
    ASSERT_TRUE(tx.put_result("x-00000001", v1::Result()));
    ASSERT_TRUE(tx.put_result("x-00000002", v1::Result()));
    ASSERT_TRUE(tx.commit());
  }
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.delete_job("x-00000001"));
    ASSERT_TRUE(tx.commit());
  }
  const auto jobs = store->load_jobs();
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].job.job_id(), "x-00000002");
  EXPECT_FALSE(store->get_result("x-00000001").has_value());
  EXPECT_TRUE(store->get_result("x-00000002").has_value());
  EXPECT_FALSE(store->get_scenario("x-00000001").has_value());
}

TEST_P(JobStoreTest, UpdatingAJobThatIsNotThereFailsTheTransaction) {
  auto store = open_ok(fresh());
  ASSERT_NE(store, nullptr);
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_sweep(make_sweep("x-s00000001", 1)));
    EXPECT_FALSE(tx.put_job(9, make_job("x-00000009", v1::JOB_STATE_RUNNING), nullptr));
    EXPECT_FALSE(tx.put_sweep(make_sweep("x-s00000002", 1))) << "nothing runs after a failure";
    EXPECT_FALSE(tx.commit());
  }
  EXPECT_NE(store->last_error().find("no job with sequence number 9"), std::string::npos) << store->last_error();
  EXPECT_TRUE(store->load_sweeps().empty()) << "all or nothing";
}

// Review: libpq's key=value form was opened as a SQLite file of that name
// (a private store per replica, silently).
TEST(JobStoreOpen, ALibpqKeyValueStringIsRefusedNamingTheUriForm) {
  std::string error;
  EXPECT_EQ(JobStore::open("host=127.0.0.1 port=5432 dbname=jobs user=me", error), nullptr);
  EXPECT_NE(error.find("looks like a libpq key=value connection string"), std::string::npos) << error;
  EXPECT_NE(error.find("postgresql://USER@HOST:PORT/DATABASE"), std::string::npos) << error;
  EXPECT_FALSE(std::filesystem::exists("host=127.0.0.1 port=5432 dbname=jobs user=me"));
}

}  // namespace
}  // namespace impactsim::server
