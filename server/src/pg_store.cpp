// The PostgreSQL store: connection, schema, reads and the write batch. Its
// shared queue (claims, leases, LISTEN) is pg_queue.cpp.
#include "pg_store.hpp"

#include <libpq-fe.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "pg_query.hpp"

namespace impactsim::server {

using namespace pg;

namespace {

// The v1 schema. Every integer a query reads is cast to bigint (binary
// results: 8 bytes, big-endian: pg_query.hpp).
constexpr const char* kSchemaV1 = R"sql(
CREATE TABLE meta(key text PRIMARY KEY, value text NOT NULL);
CREATE SEQUENCE job_seq;
CREATE SEQUENCE sweep_seq;
CREATE SEQUENCE claim_seq;
CREATE TABLE jobs(
  seq bigint PRIMARY KEY,
  job_id text NOT NULL UNIQUE,
  state integer NOT NULL,
  idempotency_key text,
  sweep_id text,
  paced boolean NOT NULL DEFAULT false,
  job bytea NOT NULL,
  scenario bytea NOT NULL,
  owner text,
  claim bigint,
  lease_until timestamptz,
  finished timestamptz,
  cancel_requested boolean NOT NULL DEFAULT false);
CREATE UNIQUE INDEX jobs_idempotency_key ON jobs(idempotency_key) WHERE idempotency_key IS NOT NULL;
CREATE INDEX jobs_queued ON jobs(seq) WHERE state = 1;
CREATE INDEX jobs_running ON jobs(owner) WHERE state = 2;
CREATE INDEX jobs_sweep ON jobs(sweep_id) WHERE sweep_id IS NOT NULL;
CREATE INDEX jobs_finished ON jobs(finished) WHERE finished IS NOT NULL;
CREATE TABLE results(job_id text PRIMARY KEY, result bytea NOT NULL);
CREATE TABLE sweeps(sweep_id text PRIMARY KEY, pos bigserial, sweep bytea NOT NULL);
-- A job queued, claimed, re-queued, changed or deleted wakes every replica
-- that listens, saying which job and its state ("STATE JOB_ID"; 0 when
-- deleted): idle workers claim on a queued one, that job's watchers read it
-- again. Lease renewals touch neither column and wake nobody.
CREATE FUNCTION impactsim_notify() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  IF TG_OP = 'DELETE' THEN
    PERFORM pg_notify('impactsim_jobs', '0 ' || OLD.job_id);
  ELSE
    PERFORM pg_notify('impactsim_jobs', NEW.state || ' ' || NEW.job_id);
  END IF;
  RETURN NULL;
END $$;
CREATE TRIGGER jobs_changed AFTER INSERT OR DELETE OR UPDATE OF state, job ON jobs
  FOR EACH ROW EXECUTE FUNCTION impactsim_notify();
)sql";

// v2: a job's lost runs (Job.interrupted_runs, for the claim: a replica
// runs one such job at a time); a sweep whose jobs are all deleted says
// since when (its last row's end): it is deleted --retain-seconds after
// that. Sweeps already without jobs count from the migration.
constexpr const char* kSchemaV2 = R"sql(
ALTER TABLE jobs ADD COLUMN interrupted integer NOT NULL DEFAULT 0;
ALTER TABLE sweeps ADD COLUMN done timestamptz;
CREATE INDEX sweeps_done ON sweeps(done) WHERE done IS NOT NULL;
UPDATE sweeps s SET done = now() WHERE NOT EXISTS (SELECT 1 FROM jobs j WHERE j.sweep_id = s.sweep_id);
UPDATE schema_version SET version = 2;
)sql";

// Any two servers migrating the same database at once: the second waits.
constexpr const char* kMigrationLock = "SELECT pg_advisory_xact_lock(727001700)";

std::string host_name() {
  char name[256] = {0};
  return gethostname(name, sizeof name - 1) == 0 ? std::string(name) : std::string("?");
}

}  // namespace

std::unique_ptr<PgStore> PgStore::open(const std::string& uri, std::string& error,
                                       double statement_timeout_seconds) {
  // The password, if any, must not be on the command line, where every user
  // of the machine reads it (ps, /proc/PID/cmdline).
  char* parse_error = nullptr;
  PQconninfoOption* options = PQconninfoParse(uri.c_str(), &parse_error);
  if (options == nullptr) {
    error = "--store: not a PostgreSQL connection URI: " + trimmed(parse_error);
    PQfreemem(parse_error);
    return nullptr;
  }
  bool has_password = false;
  for (PQconninfoOption* o = options; o->keyword != nullptr; ++o)
    if (std::strcmp(o->keyword, "password") == 0 && o->val != nullptr && o->val[0] != '\0') has_password = true;
  PQconninfoFree(options);
  if (has_password) {
    error = "--store: the PostgreSQL URI carries a password; a command line is readable by every user of "
            "the machine. Give it in PGPASSWORD or a password file (PGPASSFILE, ~/.pgpass, or passfile=... "
            "in the URI) instead";
    return nullptr;
  }

  std::unique_ptr<PgStore> store(new PgStore());
  store->uri_ = uri;
  store->statement_timeout_ms_ = std::lround(std::clamp(statement_timeout_seconds, 0.0, 2147483.0) * 1000.0);
  std::lock_guard<std::mutex> lock(store->mutex_);
  if (!store->connected()) {
    error = "cannot open the store " + store->describe() + ": " + store->last_error();
    return nullptr;
  }
  if (!store->migrate(error)) {
    error = "cannot use the store " + store->describe() + ": " + error;
    return nullptr;
  }
  {
    Query put(store->conn_, "INSERT INTO meta(key, value) VALUES('server_id', $1) ON CONFLICT (key) DO NOTHING",
              {text(new_store_id())});
    Query get(store->conn_, "SELECT value FROM meta WHERE key = 'server_id'");
    if (!put.ok() || !get.ok() || get.rows() != 1) {
      error = "cannot write to the store " + store->describe() + ": " + (put.ok() ? get.error() : put.error());
      return nullptr;
    }
    store->server_id_ = get.bytes(0, 0);
  }
  // The write probe: refused now (a read-only replica, a role without
  // rights), not at the first submit.
  Query probe(store->conn_,
              "INSERT INTO meta(key, value) VALUES('opened_by', $1) ON CONFLICT (key) DO UPDATE SET value = "
              "EXCLUDED.value",
              {text("pid " + std::to_string(getpid()) + " on " + host_name())});
  if (!probe.ok()) {
    error = "cannot write to the store " + store->describe() + ": " + probe.error();
    return nullptr;
  }
  Query max(store->conn_, "SELECT COALESCE(MAX(seq), 0)::bigint FROM jobs");
  if (max.ok() && max.rows() == 1) store->note_seq(max.integer(0, 0));
  return store;
}

PgStore::~PgStore() {
  stop_listening_ = true;
  if (listener_.joinable()) listener_.join();
  PQfinish(conn_);
  PQfinish(read_conn_);
}

bool PgStore::unreachable() {
  // Either connection: a read that found the server gone broke only the
  // read connection (and its caller must say UNAVAILABLE, not NOT_FOUND).
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (conn_ == nullptr || PQstatus(conn_) != CONNECTION_OK) return true;
  }
  std::lock_guard<std::mutex> lock(read_mutex_);
  return read_conn_ != nullptr && PQstatus(read_conn_) != CONNECTION_OK;
}

bool PgStore::connected() { return connect(conn_, true); }

bool PgStore::connect(pg_conn*& conn, bool main) {
  if (conn != nullptr && PQstatus(conn) == CONNECTION_OK) return true;
  if (conn != nullptr) {
    PQreset(conn);
  } else {
    // The URI last, so that what it says wins over these defaults. TCP
    // keepalives: a database host gone without a word is noticed within
    // about 11 s (5 idle, then 3 probes 2 s apart), not after the kernel's
    // two hours.
    const char* keys[] = {"application_name", "connect_timeout", "keepalives", "keepalives_idle",
                          "keepalives_interval", "keepalives_count", "dbname", nullptr};
    const char* values[] = {"impactsim-server", "10", "1", "5", "2", "3", uri_.c_str(), nullptr};
    conn = PQconnectdbParams(keys, values, 1);
  }
  if (conn != nullptr && PQstatus(conn) == CONNECTION_OK) {
    // PostgreSQL's NOTICEs ("relation ... already exists, skipping") are not
    // the server's to print.
    PQsetNoticeProcessor(conn, [](void*, const char*) {}, nullptr);
    // The statement timeout bounds a statement held up by a lock or an
    // overloaded database (review: a submit waited as long as another
    // session's lock on the jobs table, the lease renewals with it). Set in
    // the session, so that PGOPTIONS and a URI's options= still apply
    // (review: a connection option replaced them); 0 leaves the database's
    // own setting.
    if (statement_timeout_ms_ > 0) {
      const std::string set = "SET statement_timeout = " + std::to_string(statement_timeout_ms_);
      PGresult* r = PQexec(conn, set.c_str());
      const bool ok = PQresultStatus(r) == PGRES_COMMAND_OK;
      if (!ok) set_error("cannot set the statement timeout: " + trimmed(PQresultErrorMessage(r)));
      PQclear(r);
      if (!ok) return false;
    }
    if (!main) return true;
    const char* host = PQhost(conn);
    where_ = std::string(PQdb(conn)) + "@" + (host && host[0] == '/' ? std::string(host) : std::string(host ? host : "")) +
             ":" + PQport(conn);
    return true;
  }
  set_error(conn ? trimmed(PQerrorMessage(conn)) : "out of memory");
  if (main && where_.empty()) {
    // Where it was meant to go, for the message: the URI without credentials.
    const std::size_t at = uri_.rfind('@');
    where_ = at == std::string::npos ? uri_ : uri_.substr(at + 1);
  }
  return false;
}

bool PgStore::migrate(std::string& error) {
  // The simple protocol: the schema is several statements in one string.
  auto run = [&](const char* sql) {
    PGresult* r = PQexec(conn_, sql);
    const bool ok = r != nullptr && (PQresultStatus(r) == PGRES_COMMAND_OK || PQresultStatus(r) == PGRES_TUPLES_OK);
    if (!ok) error = trimmed(r ? PQresultErrorMessage(r) : PQerrorMessage(conn_));
    PQclear(r);
    return ok;
  };
  if (!run("BEGIN") || !run(kMigrationLock) ||
      !run("CREATE TABLE IF NOT EXISTS schema_version(version integer NOT NULL)")) {
    run("ROLLBACK");
    return false;
  }
  Query v(conn_, "SELECT COALESCE(MAX(version), 0)::bigint FROM schema_version");
  if (!v.ok() || v.rows() != 1) {
    error = v.error();
    run("ROLLBACK");
    return false;
  }
  const std::int64_t version = v.integer(0, 0);
  if (version > kSchemaVersion) {
    error = "its schema is version " + std::to_string(version) + ", newer than this server's (" +
            std::to_string(kSchemaVersion) + "); run a server at least as new as the one that wrote it";
    run("ROLLBACK");
    return false;
  }
  // Each version's steps, in order.
  if (version < 1 && (!run(kSchemaV1) || !run("INSERT INTO schema_version(version) VALUES(1)"))) {
    const std::string why = error;
    run("ROLLBACK");
    error = "creating the schema: " + why;
    return false;
  }
  if (version < 2 && !run(kSchemaV2)) {
    const std::string why = error;
    run("ROLLBACK");
    error = "migrating the schema to version 2: " + why;
    return false;
  }
  return run("COMMIT");
}

std::vector<StoredJob> PgStore::load_jobs() {
  std::vector<StoredJob> jobs;
  read("SELECT seq, job, job_id, state::bigint, scenario FROM jobs ORDER BY seq", {}, [&](const Query& q) {
    for (int r = 0; r < q.rows(); ++r)
      jobs.push_back(row_job(q.integer(r, 0), q.bytes(r, 1), q.bytes(r, 2), q.integer(r, 3), q.bytes(r, 4)));
  });
  return jobs;
}

std::map<std::string, std::size_t> PgStore::load_result_sizes() {
  std::map<std::string, std::size_t> sizes;
  read("SELECT job_id, octet_length(result)::bigint FROM results", {}, [&](const Query& q) {
    for (int r = 0; r < q.rows(); ++r) sizes[q.bytes(r, 0)] = static_cast<std::size_t>(q.integer(r, 1));
  });
  return sizes;
}

std::vector<v1::Sweep> PgStore::load_sweeps() {
  std::vector<v1::Sweep> sweeps;
  read("SELECT sweep FROM sweeps ORDER BY pos", {}, [&](const Query& q) {
    for (int r = 0; r < q.rows(); ++r) {
      v1::Sweep s;
      if (s.ParseFromString(q.bytes(r, 0))) sweeps.push_back(std::move(s));
    }
  });
  return sweeps;
}

std::optional<v1::Result> PgStore::get_result(const std::string& job_id, std::string* damage) {
  if (damage) damage->clear();
  std::optional<v1::Result> result;
  read("SELECT result FROM results WHERE job_id = $1", {text(job_id)}, [&](const Query& q) {
    if (q.rows() != 1) return;
    if (!result.emplace().ParseFromString(q.bytes(0, 0))) {
      result.reset();
      if (damage) *damage = "its row does not parse";
    }
  });
  return result;
}

std::optional<v1::Scenario> PgStore::get_scenario(const std::string& job_id) {
  std::optional<v1::Scenario> scenario;
  read("SELECT scenario FROM jobs WHERE job_id = $1", {text(job_id)}, [&](const Query& q) {
    if (q.rows() == 1 && !scenario.emplace().ParseFromString(q.bytes(0, 0))) scenario.reset();
  });
  return scenario;
}

bool PgStore::read(const char* sql, const std::vector<Param>& params, const std::function<void(const Query&)>& use) {
  // Reads have their own connection, so that they do not wait behind the
  // writes, claims and lease rounds on the main one. A connection broken
  // since its last use (a PostgreSQL restart) fails once; the read is tried
  // again on a new one.
  std::lock_guard<std::mutex> lock(read_mutex_);
  for (int attempt = 0; attempt < 2 && connect(read_conn_, false); ++attempt) {
    Query q(read_conn_, sql, params);
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    use(q);
    return true;
  }
  return false;
}

// One transaction, holding the store's connection from BEGIN to COMMIT or
// ROLLBACK. PostgreSQL refuses every statement after a failed one until the
// rollback; this batch runs none.
class PgStore::PgBatch final : public JobStore::Batch {
 public:
  explicit PgBatch(PgStore& store) : store_(store), lock_(store.mutex_) {
    store_.held_up_ = false;
    // A connection that broke since its last use (a PostgreSQL restart)
    // fails at BEGIN, before anything is written: connect again, once.
    for (int attempt = 0; attempt < 2 && !open_; ++attempt) {
      if (!store_.connected()) break;
      Query q(store_.conn_, "BEGIN");
      open_ = q.ok();
      if (!open_) store_.set_error(q.error());
      if (!open_ && PQstatus(store_.conn_) == CONNECTION_OK) break;
    }
    failed_ = !open_;
  }
  ~PgBatch() override {
    if (open_) {
      Query q(store_.conn_, "ROLLBACK");
    }
  }

  bool put_job(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario, const Guard& guard) override {
    if (!open_ || failed_) return false;
    if (scenario != nullptr) {
      if (!run("INSERT INTO jobs(seq, job_id, state, idempotency_key, sweep_id, paced, job, scenario) "
               "VALUES($1::bigint, $2, $3::integer, $4, $5, $6::boolean, $7, $8)",
               {integer(seq), text(job.job_id()), integer(job.state()),
                job.idempotency_key().empty() ? null_param() : text(job.idempotency_key()),
                job.sweep_id().empty() ? null_param() : text(job.sweep_id()),
                text(scenario->stream().realtime_factor() > 0 ? "true" : "false"),
                bytes(job.SerializeAsString()), bytes(scenario->SerializeAsString())}))
        return false;
      store_.note_seq(seq);
      return true;
    }
    if (guard.claim > 0) {
      // A claimed job is written only under the claim that holds it.
      Query q(store_.conn_,
              "UPDATE jobs SET state = $2::integer, job = $3, "
              "owner = CASE WHEN $2::integer = 2 THEN owner END, "
              "lease_until = CASE WHEN $2::integer = 2 THEN lease_until END, "
              "finished = CASE WHEN $2::integer IN (3, 4, 5) THEN now() END "
              "WHERE seq = $1::bigint AND claim = $4::bigint AND state = 2",
              {integer(seq), integer(job.state()), bytes(job.SerializeAsString()), integer(guard.claim)});
      if (!q.ok()) return fail(q.error());
      if (q.affected() != 1 && !guard.may_miss)
        return fail("job " + job.job_id() + " is not this replica's any more (its lease expired and it went "
                    "back to the queue, or was claimed again): this replica's late write is dropped");
      return true;
    }
    Query q(store_.conn_,
            "UPDATE jobs SET state = $2::integer, job = $3, "
            "finished = CASE WHEN $2::integer IN (3, 4, 5) THEN COALESCE(finished, now()) END "
            "WHERE seq = $1::bigint",
            {integer(seq), integer(job.state()), bytes(job.SerializeAsString())});
    if (!q.ok()) return fail(q.error());
    if (q.affected() != 1) return fail("no job with sequence number " + std::to_string(seq) + " to update");
    return true;
  }

  bool put_result(const std::string& job_id, const std::string& result) override {
    if (!open_ || failed_) return false;
    return run("INSERT INTO results(job_id, result) VALUES($1, $2) "
               "ON CONFLICT (job_id) DO UPDATE SET result = EXCLUDED.result",
               {text(job_id), bytes(result)});
  }

  bool put_sweep(const v1::Sweep& sweep) override {
    if (!open_ || failed_) return false;
    return run("INSERT INTO sweeps(sweep_id, sweep) VALUES($1, $2) "
               "ON CONFLICT (sweep_id) DO UPDATE SET sweep = EXCLUDED.sweep",
               {text(sweep.sweep_id()), bytes(sweep.SerializeAsString())});
  }

  bool delete_job(const std::string& job_id) override {
    if (!open_ || failed_) return false;
    return run("DELETE FROM results WHERE job_id = $1", {text(job_id)}) &&
           run("DELETE FROM jobs WHERE job_id = $1", {text(job_id)});
  }

  bool delete_sweep(const std::string& sweep_id) override {
    if (!open_ || failed_) return false;
    return run("DELETE FROM sweeps WHERE sweep_id = $1", {text(sweep_id)});
  }

  bool commit() override {
    if (!open_) return false;
    if (failed_) return false;  // the destructor rolls back
    open_ = false;
    return run("COMMIT", {});
  }

 private:
  bool run(const char* sql, const std::vector<Param>& params) {
    Query q(store_.conn_, sql, params);
    if (!q.ok() && q.held_up()) store_.held_up_ = true;
    return q.ok() || fail(q.error());
  }
  bool fail(const std::string& why) {
    failed_ = true;
    store_.set_error(why);
    return false;
  }

  PgStore& store_;
  std::unique_lock<std::mutex> lock_;
  bool open_ = false;
  bool failed_ = false;
};

std::unique_ptr<JobStore::Batch> PgStore::begin() { return std::make_unique<PgBatch>(*this); }

}  // namespace impactsim::server
