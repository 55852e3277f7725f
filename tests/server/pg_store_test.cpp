// The PostgreSQL backend's own cases, against a real PostgreSQL the test
// starts: no password on the command line, an unreachable server and a
// refused login named, the schema created once and versioned (a newer one
// refused), and a PostgreSQL restart survived. The shared queue's cases
// are pg_queue_test.cpp's. What every backend must do is job_store_test.cpp's.
#include "pg_store.hpp"

#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <chrono>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <thread>
#include <vector>
#include <string>

#include "support/postgres.hpp"
#include "support/store_fixtures.hpp"

namespace impactsim::server {
namespace {

using impactsim::testing::PostgresServer;

using namespace store_testing;

TEST(PgStore, APasswordInTheUriIsRefusedWithoutRepeatingIt) {
  for (const std::string uri : {"postgresql://postgres:s3cret@127.0.0.1:5/db",
                                "postgres://postgres@127.0.0.1:5/db?password=s3cret"}) {
    std::string error;
    EXPECT_EQ(JobStore::open(uri, error), nullptr) << uri;
    EXPECT_NE(error.find("carries a password"), std::string::npos) << error;
    EXPECT_NE(error.find("PGPASSWORD"), std::string::npos) << error;
    EXPECT_EQ(error.find("s3cret"), std::string::npos) << error;
  }
}

TEST(PgStore, AnUnreachableServerIsNamed) {
  std::string error;
  // Port 1 on loopback: nothing listens there.
  EXPECT_EQ(JobStore::open("postgresql://postgres@127.0.0.1:1/impactsim", error), nullptr);
  EXPECT_NE(error.find("cannot open the store PostgreSQL 127.0.0.1:1/impactsim"), std::string::npos) << error;
  EXPECT_NE(error.find("refused"), std::string::npos) << error;
}

TEST(PgStore, AMissingDatabaseIsNamed) {
  std::string error;
  EXPECT_EQ(JobStore::open(postgres().uri("no_such_db"), error), nullptr);
  EXPECT_NE(error.find("no_such_db"), std::string::npos) << error;
  EXPECT_NE(error.find("does not exist"), std::string::npos) << error;
}

TEST(PgStore, TheSchemaIsCreatedOnceAndVersioned) {
  const std::string uri = postgres().fresh_database();
  const std::string db = uri.substr(uri.rfind('/') + 1);
  std::string id;
  {
    auto a = open_ok(uri);
    ASSERT_NE(a, nullptr);
    id = a->server_id();
    EXPECT_EQ(a->describe(), "PostgreSQL " + db + "@127.0.0.1:" + std::to_string(postgres().port()));
  }
  auto b = open_ok(uri);
  ASSERT_NE(b, nullptr);
  EXPECT_EQ(b->server_id(), id) << "one store, one id";
  // Exactly one version row, the current one.
  EXPECT_EQ(postgres().sql("DO $$ BEGIN IF (SELECT count(*) FROM schema_version) <> 1 OR "
                     "(SELECT max(version) FROM schema_version) <> " +
                         std::to_string(PgStore::kSchemaVersion) + " THEN RAISE EXCEPTION 'bad'; END IF; END $$",
                     db),
            "");
}

TEST(PgStore, WhatAStoreWroteIsReadAfterAReopen) {
  const std::string uri = postgres().fresh_database();
  v1::Scenario sc;
  sc.set_name("kept");
  {
    auto a = open_ok(uri);
    ASSERT_NE(a, nullptr);
    JobStore::Transaction tx(*a);
    ASSERT_TRUE(tx.put_job(1, job("x-00000001", v1::JOB_STATE_SUCCEEDED), &sc));
    v1::Result r;
    r.mutable_summary()->set_end_reason(v1::END_REASON_IMPACT);
    ASSERT_TRUE(tx.put_result("x-00000001", r));
    ASSERT_TRUE(tx.commit());
  }
  auto b = open_ok(uri);
  ASSERT_NE(b, nullptr);
  ASSERT_EQ(b->load_jobs().size(), 1u);
  EXPECT_EQ(b->max_seq(), 1);
  ASSERT_TRUE(b->get_result("x-00000001").has_value());
  EXPECT_EQ(b->get_result("x-00000001")->summary().end_reason(), v1::END_REASON_IMPACT);
  EXPECT_EQ(b->get_scenario("x-00000001")->name(), "kept");
}

// A version 1 database (sweeps without their `done` column) is migrated at
// open: a sweep it held without jobs counts its age from the migration.
TEST(PgStore, AVersionOneSchemaIsMigrated) {
  const std::string uri = postgres().fresh_database();
  const std::string db = uri.substr(uri.rfind('/') + 1);
  ASSERT_NE(open_ok(uri), nullptr);
  v1::Sweep jobless, running;
  jobless.set_sweep_id("jobless");
  jobless.add_rows()->set_job_id("gone");
  running.set_sweep_id("running");
  running.add_rows()->set_job_id("x-00000001");
  {
    auto a = open_ok(uri);
    ASSERT_NE(a, nullptr);
    JobStore::Transaction tx(*a);
    v1::Job j = job("x-00000001", v1::JOB_STATE_QUEUED);
    j.set_sweep_id("running");
    v1::Scenario sc;
    ASSERT_TRUE(tx.put_job(1, j, &sc));
    ASSERT_TRUE(tx.put_sweep(jobless));
    ASSERT_TRUE(tx.put_sweep(running));
    ASSERT_TRUE(tx.commit());
  }
  ASSERT_EQ(postgres().sql("ALTER TABLE sweeps DROP COLUMN done; ALTER TABLE jobs DROP COLUMN interrupted; "
                           "UPDATE schema_version SET version = 1",
                           db),
            "");
  ASSERT_NE(open_ok(uri), nullptr);
  EXPECT_EQ(postgres().sql("DO $$ BEGIN IF (SELECT max(version) FROM schema_version) <> 2 OR "
                           "(SELECT count(*) FROM sweeps WHERE done IS NOT NULL) <> 1 OR "
                           "(SELECT done FROM sweeps WHERE sweep_id = 'jobless') < now() - interval '1 minute' "
                           "THEN RAISE EXCEPTION 'not migrated'; END IF; END $$",
                           db),
            "");
}

TEST(PgStore, ASchemaNewerThanTheServerIsRefused) {
  const std::string uri = postgres().fresh_database();
  const std::string db = uri.substr(uri.rfind('/') + 1);
  ASSERT_NE(open_ok(uri), nullptr);
  ASSERT_EQ(postgres().sql("UPDATE schema_version SET version = 99", db), "");
  std::string error;
  EXPECT_EQ(JobStore::open(uri, error), nullptr);
  EXPECT_NE(error.find("its schema is version 99, newer than this server's (" +
                       std::to_string(PgStore::kSchemaVersion) + ")"),
            std::string::npos)
      << error;
}

TEST(PgStore, ARoleThatCannotWriteIsRefusedAtOpen) {
  const std::string uri = postgres().fresh_database();
  const std::string db = uri.substr(uri.rfind('/') + 1);
  ASSERT_NE(open_ok(uri), nullptr);  // the schema is there
  ASSERT_EQ(postgres().sql("DO $$ BEGIN IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname = 'reader') THEN "
                     "CREATE ROLE reader LOGIN; END IF; END $$"),
            "");
  ASSERT_EQ(postgres().sql("GRANT SELECT ON ALL TABLES IN SCHEMA public TO reader", db), "");
  std::string error;
  const std::string as_reader = "postgresql://reader@127.0.0.1:" + std::to_string(postgres().port()) + "/" + db;
  EXPECT_EQ(JobStore::open(as_reader, error), nullptr);
  EXPECT_NE(error.find("the store PostgreSQL " + db + "@127.0.0.1"), std::string::npos) << error;
  EXPECT_NE(error.find("permission denied"), std::string::npos) << error;
}

TEST(PgStore, APostgresRestartIsSurvived) {
  const std::string uri = postgres().fresh_database();
  auto store = open_ok(uri);
  ASSERT_NE(store, nullptr);
  v1::Scenario sc;
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, job("x-00000001", v1::JOB_STATE_QUEUED), &sc));
    ASSERT_TRUE(tx.commit());
  }
  std::string error;
  ASSERT_TRUE(postgres().restart(error)) << error;
  // The connection broke: the next read and the next transaction reconnect.
  EXPECT_EQ(store->load_jobs().size(), 1u) << store->last_error();
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(2, job("x-00000002", v1::JOB_STATE_QUEUED), &sc)) << store->last_error();
    ASSERT_TRUE(tx.commit()) << store->last_error();
  }
  ASSERT_TRUE(postgres().restart(error)) << error;
  {
    JobStore::Transaction tx(*store);  // the first statement after the break is a transaction's
    ASSERT_TRUE(tx.put_job(3, job("x-00000003", v1::JOB_STATE_QUEUED), &sc)) << store->last_error();
    ASSERT_TRUE(tx.commit()) << store->last_error();
  }
  EXPECT_EQ(store->load_jobs().size(), 3u);
}

// Reads have their own connection: a read that finds the server gone makes
// the store unreachable (a caller says UNAVAILABLE, not NOT_FOUND), even
// though the write connection has not noticed yet.
TEST(PgStore, AReadThatFindsTheServerDownMakesTheStoreUnreachable) {
  const std::string uri = postgres().fresh_database();
  auto store = open_ok(uri);
  ASSERT_NE(store, nullptr);
  v1::Scenario sc;
  {
    JobStore::Transaction tx(*store);
    ASSERT_TRUE(tx.put_job(1, job("x-00000001", v1::JOB_STATE_QUEUED), &sc));
    ASSERT_TRUE(tx.commit());
  }
  ASSERT_TRUE(store->queue()->get_job("x-00000001"));
  EXPECT_FALSE(store->unreachable());
  postgres().stop();
  EXPECT_FALSE(store->queue()->get_job("x-00000001"));
  EXPECT_TRUE(store->unreachable()) << "a failed read taken for a missing job";
  std::string error;
  ASSERT_TRUE(postgres().restart(error)) << error;
  EXPECT_TRUE(store->queue()->get_job("x-00000001")) << store->last_error();
  EXPECT_FALSE(store->unreachable());
}

// A statement held up by another session's lock fails at the store's
// statement timeout (review: a write waited as long as the lock was held,
// and every call behind it on the connection, the lease renewals too); the
// connection stays, and the next write after the lock goes succeeds. The
// lock holds for 60 s at most: without the timeout the write would succeed
// then, and the test fail.
TEST(PgStore, AStatementHeldUpByALockFailsAtTheTimeoutAndTheStoreGoesOn) {
  const std::string uri = postgres().fresh_database();
  std::string error;
  auto store = JobStore::open(uri, error, /*statement_timeout_seconds=*/0.5);
  ASSERT_NE(store, nullptr) << error;
  v1::Scenario sc;
  {
    testing::HeldLock lock(uri, "LOCK TABLE jobs IN EXCLUSIVE MODE", std::chrono::seconds(60));
    ASSERT_TRUE(lock.held());
    EXPECT_EQ(store->load_jobs().size(), 0u) << "reads are not held up by this lock";
    {
      JobStore::Transaction tx(*store);
      tx.put_job(1, job("x-00000001", v1::JOB_STATE_QUEUED), &sc);
      EXPECT_FALSE(tx.commit());
    }
    EXPECT_NE(store->last_error().find("canceling statement due to statement timeout"), std::string::npos)
        << store->last_error();
    EXPECT_FALSE(store->unreachable()) << "the connection stays";
    EXPECT_TRUE(store->held_up()) << "the store says why: its writes would wait as long";
  }
  {
    JobStore::Transaction tx(*store);
    EXPECT_TRUE(tx.put_job(1, job("x-00000001", v1::JOB_STATE_QUEUED), &sc)) << store->last_error();
    EXPECT_TRUE(tx.commit()) << store->last_error();
  }
  EXPECT_EQ(store->load_jobs().size(), 1u);
  {
    JobStore::Transaction tx(*store);  // a write refused at once, for another reason: not held up
    tx.put_job(1, job("x-00000001", v1::JOB_STATE_QUEUED), &sc);
    EXPECT_FALSE(tx.commit());
  }
  EXPECT_FALSE(store->held_up()) << store->last_error();
}

// The statement timeout is SET in the session, so PGOPTIONS still applies
// (review: a connection option replaced it, and the tables went to the
// wrong schema); 0 leaves the database's own statement_timeout.
TEST(PgStore, PgoptionsAndTheDatabasesOwnTimeoutStillApply) {
  const std::string uri = postgres().fresh_database();
  const std::string db = uri.substr(uri.rfind('/') + 1);
  ASSERT_EQ(postgres().sql("CREATE SCHEMA imp; ALTER DATABASE " + db + " SET statement_timeout = '700ms'", db), "");
  setenv("PGOPTIONS", "-c search_path=imp", 1);
  std::string error;
  auto store = JobStore::open(uri, error, /*statement_timeout_seconds=*/0);
  unsetenv("PGOPTIONS");
  ASSERT_NE(store, nullptr) << error;
  EXPECT_EQ(postgres().sql("SELECT count(*) FROM imp.jobs", db), "") << "the schema PGOPTIONS named";
  testing::HeldLock lock(uri + "?options=-c%20search_path%3Dimp", "LOCK TABLE jobs IN EXCLUSIVE MODE",
                         std::chrono::seconds(60));
  ASSERT_TRUE(lock.held());
  v1::Scenario sc;
  JobStore::Transaction tx(*store);
  tx.put_job(1, job("x-00000001", v1::JOB_STATE_QUEUED), &sc);
  EXPECT_FALSE(tx.commit()) << "the database's own 700 ms";
  EXPECT_NE(store->last_error().find("statement timeout"), std::string::npos) << store->last_error();
}

TEST(PgStore, WhileTheServerIsDownWritesFailNamingTheReason) {
  const std::string uri = postgres().fresh_database();
  auto store = open_ok(uri);
  ASSERT_NE(store, nullptr);
  postgres().stop();
  v1::Scenario sc;
  {
    JobStore::Transaction tx(*store);
    EXPECT_FALSE(tx.put_job(1, job("x-00000001", v1::JOB_STATE_QUEUED), &sc));
    EXPECT_FALSE(tx.commit());
  }
  EXPECT_FALSE(store->last_error().empty());
  EXPECT_TRUE(store->load_jobs().empty());
  std::string error;
  ASSERT_TRUE(postgres().restart(error)) << error;
  JobStore::Transaction tx(*store);
  EXPECT_TRUE(tx.put_job(1, job("x-00000001", v1::JOB_STATE_QUEUED), &sc)) << store->last_error();
  EXPECT_TRUE(tx.commit());
}

}  // namespace
}  // namespace impactsim::server
