#include "pg_store.hpp"

#include "sweep_planner.hpp"

#include <google/protobuf/util/time_util.h>

#include <libpq-fe.h>
#include <poll.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <vector>

namespace impactsim::server {

namespace {

// A parameter of a statement: text, or bytes sent as binary (bytea).
struct Param {
  std::string value;
  bool binary = false;
  bool null = false;
};

Param text(std::string v) { return Param{std::move(v), false, false}; }
Param bytes(std::string v) { return Param{std::move(v), true, false}; }
Param integer(std::int64_t v) { return Param{std::to_string(v), false, false}; }
Param null_param() { return Param{"", false, true}; }

std::string trimmed(const char* s) {
  std::string e = s ? s : "";
  while (!e.empty() && (e.back() == '\n' || e.back() == ' ')) e.pop_back();
  return e;
}

std::int64_t big_endian_int(const char* p, int n) {
  std::int64_t v = 0;
  for (int i = 0; i < n; ++i) v = (v << 8) | static_cast<unsigned char>(p[i]);
  if (n == 4) v = static_cast<std::int32_t>(v);  // sign of an int4
  return v;
}

// The v1 schema. Every integer a query reads is cast to bigint (binary
// results: 8 bytes, big-endian).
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

// Any two servers migrating the same database at once: the second waits.
constexpr const char* kMigrationLock = "SELECT pg_advisory_xact_lock(727001700)";

std::string host_name() {
  char name[256] = {0};
  return gethostname(name, sizeof name - 1) == 0 ? std::string(name) : std::string("?");
}

}  // namespace

// One statement and its result (binary result format).
class PgStore::Query {
 public:
  Query(pg_conn* conn, const char* sql, const std::vector<Param>& params = {}) {
    std::vector<const char*> values;
    std::vector<int> lengths, formats;
    for (const Param& p : params) {
      values.push_back(p.null ? nullptr : p.value.data());
      lengths.push_back(static_cast<int>(p.value.size()));
      formats.push_back(p.binary ? 1 : 0);
    }
    res_ = PQexecParams(conn, sql, static_cast<int>(params.size()), nullptr, values.data(), lengths.data(),
                        formats.data(), 1);
    if (!ok()) error_ = trimmed(res_ ? PQresultErrorMessage(res_) : PQerrorMessage(conn));
  }
  ~Query() { PQclear(res_); }
  Query(const Query&) = delete;
  Query& operator=(const Query&) = delete;

  bool ok() const {
    const ExecStatusType s = res_ ? PQresultStatus(res_) : PGRES_FATAL_ERROR;
    return s == PGRES_COMMAND_OK || s == PGRES_TUPLES_OK;
  }
  const std::string& error() const { return error_; }
  int rows() const { return res_ ? PQntuples(res_) : 0; }
  bool is_null(int r, int c) const { return PQgetisnull(res_, r, c) != 0; }
  std::string bytes(int r, int c) const {
    return std::string(PQgetvalue(res_, r, c), static_cast<std::size_t>(PQgetlength(res_, r, c)));
  }
  std::int64_t integer(int r, int c) const { return big_endian_int(PQgetvalue(res_, r, c), PQgetlength(res_, r, c)); }
  // Rows an INSERT/UPDATE/DELETE touched.
  long affected() const { return res_ ? std::strtol(PQcmdTuples(res_), nullptr, 10) : 0; }

 private:
  PGresult* res_ = nullptr;
  std::string error_;
};

std::unique_ptr<PgStore> PgStore::open(const std::string& uri, std::string& error) {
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
}

bool PgStore::unreachable() {
  std::lock_guard<std::mutex> lock(mutex_);
  return conn_ == nullptr || PQstatus(conn_) != CONNECTION_OK;
}

bool PgStore::connected() {
  if (conn_ != nullptr && PQstatus(conn_) == CONNECTION_OK) return true;
  if (conn_ != nullptr) {
    PQreset(conn_);
  } else {
    // The URI last, so that what it says wins over these defaults.
    const char* keys[] = {"application_name", "connect_timeout", "dbname", nullptr};
    const char* values[] = {"impactsim-server", "10", uri_.c_str(), nullptr};
    conn_ = PQconnectdbParams(keys, values, 1);
  }
  if (conn_ != nullptr && PQstatus(conn_) == CONNECTION_OK) {
    // PostgreSQL's NOTICEs ("relation ... already exists, skipping") are not
    // the server's to print.
    PQsetNoticeProcessor(conn_, [](void*, const char*) {}, nullptr);
    const char* host = PQhost(conn_);
    where_ = std::string(PQdb(conn_)) + "@" + (host && host[0] == '/' ? std::string(host) : std::string(host ? host : "")) +
             ":" + PQport(conn_);
    return true;
  }
  set_error(conn_ ? trimmed(PQerrorMessage(conn_)) : "out of memory");
  if (where_.empty()) {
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
  // Each version's steps, in order; today there is one.
  if (version < 1 && (!run(kSchemaV1) || !run("INSERT INTO schema_version(version) VALUES(1)"))) {
    const std::string why = error;
    run("ROLLBACK");
    error = "creating the schema: " + why;
    return false;
  }
  return run("COMMIT");
}

std::vector<StoredJob> PgStore::load_jobs() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<StoredJob> jobs;
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, "SELECT seq, job, scenario, job_id FROM jobs ORDER BY seq");
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    for (int r = 0; r < q.rows(); ++r) {
      StoredJob j;
      j.seq = q.integer(r, 0);
      if (!j.job.ParseFromString(q.bytes(r, 1)) || !j.scenario.ParseFromString(q.bytes(r, 2)) ||
          j.job.job_id() != q.bytes(r, 3)) {
        j = StoredJob();
        j.seq = q.integer(r, 0);
        j.job.set_job_id(q.bytes(r, 3));
        j.damaged = true;
      }
      jobs.push_back(std::move(j));
    }
    break;
  }
  return jobs;
}

std::map<std::string, std::size_t> PgStore::load_result_sizes() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::map<std::string, std::size_t> sizes;
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, "SELECT job_id, octet_length(result)::bigint FROM results");
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    for (int r = 0; r < q.rows(); ++r) sizes[q.bytes(r, 0)] = static_cast<std::size_t>(q.integer(r, 1));
    break;
  }
  return sizes;
}

std::vector<v1::Sweep> PgStore::load_sweeps() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<v1::Sweep> sweeps;
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, "SELECT sweep FROM sweeps ORDER BY pos");
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    for (int r = 0; r < q.rows(); ++r) {
      v1::Sweep s;
      if (s.ParseFromString(q.bytes(r, 0))) sweeps.push_back(std::move(s));
    }
    break;
  }
  return sweeps;
}

std::optional<v1::Result> PgStore::get_result(const std::string& job_id, bool* damaged) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (damaged) *damaged = false;
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, "SELECT result FROM results WHERE job_id = $1", {text(job_id)});
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    if (q.rows() != 1) return std::nullopt;
    v1::Result r;
    if (!r.ParseFromString(q.bytes(0, 0))) {
      if (damaged) *damaged = true;
      return std::nullopt;
    }
    return r;
  }
  return std::nullopt;
}

std::optional<v1::Scenario> PgStore::get_scenario(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, "SELECT scenario FROM jobs WHERE job_id = $1", {text(job_id)});
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    if (q.rows() != 1) return std::nullopt;
    v1::Scenario s;
    if (!s.ParseFromString(q.bytes(0, 0))) return std::nullopt;
    return s;
  }
  return std::nullopt;
}

// One transaction, holding the store's connection from BEGIN to COMMIT or
// ROLLBACK. PostgreSQL refuses every statement after a failed one until the
// rollback; this batch runs none.
class PgStore::PgBatch final : public JobStore::Batch {
 public:
  explicit PgBatch(PgStore& store) : store_(store), lock_(store.mutex_) {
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

  bool put_result(const std::string& job_id, const v1::Result& result) override {
    if (!open_ || failed_) return false;
    return run("INSERT INTO results(job_id, result) VALUES($1, $2) "
               "ON CONFLICT (job_id) DO UPDATE SET result = EXCLUDED.result",
               {text(job_id), bytes(result.SerializeAsString())});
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

  bool commit() override {
    if (!open_) return false;
    if (failed_) return false;  // the destructor rolls back
    open_ = false;
    return run("COMMIT", {});
  }

 private:
  bool run(const char* sql, const std::vector<Param>& params) {
    Query q(store_.conn_, sql, params);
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

// ---------------------------------------------------------------- the shared queue

namespace {

// A job read from its row: the state column is the truth (a re-queue sets
// only the column); a job back in the queue has not started.
StoredJob row_job(std::int64_t seq, const std::string& blob, const std::string& job_id, std::int64_t state) {
  StoredJob j;
  j.seq = seq;
  if (!j.job.ParseFromString(blob) || j.job.job_id() != job_id) {
    j = StoredJob();
    j.seq = seq;
    j.job.set_job_id(job_id);
    j.damaged = true;
    return j;
  }
  const auto st = static_cast<v1::JobState>(state);
  if (j.job.state() != st && st == v1::JOB_STATE_QUEUED) {
    j.job.set_progress(0);
    j.job.set_sim_time(0);
    j.job.clear_started_at();
  }
  j.job.set_state(st);
  return j;
}

Param seconds(double s) { return Param{std::to_string(s), false, false}; }

}  // namespace

void PgStore::set_replica(const std::string& replica) {
  std::lock_guard<std::mutex> lock(mutex_);
  replica_ = replica;
}

std::int64_t PgStore::next_value(const char* sequence) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::string sql = std::string("SELECT nextval('") + sequence + "')::bigint";
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, sql.c_str());
    if (q.ok() && q.rows() == 1) return q.integer(0, 0);
    set_error(q.error());
  }
  return 0;
}

std::int64_t PgStore::next_job_seq() { return next_value("job_seq"); }
std::int64_t PgStore::next_sweep_seq() { return next_value("sweep_seq"); }

std::optional<StoredJob> PgStore::claim(bool paced_ok, double lease_seconds) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return std::nullopt;
  Query q(conn_,
          "UPDATE jobs SET state = 2, owner = $1, claim = nextval('claim_seq'), "
          "lease_until = now() + make_interval(secs => $2::float8) "
          "WHERE seq = (SELECT seq FROM jobs WHERE state = 1 AND ($3::boolean OR NOT paced) "
          "ORDER BY seq FOR UPDATE SKIP LOCKED LIMIT 1) "
          "RETURNING seq, job, job_id, scenario, claim",
          {text(replica_), seconds(lease_seconds), text(paced_ok ? "true" : "false")});
  if (!q.ok()) {
    set_error(q.error());
    return std::nullopt;
  }
  if (q.rows() != 1) return std::nullopt;
  StoredJob j = row_job(q.integer(0, 0), q.bytes(0, 1), q.bytes(0, 2), v1::JOB_STATE_RUNNING);
  if (!j.damaged && !j.scenario.ParseFromString(q.bytes(0, 3))) {
    j.damaged = true;
    j.job = v1::Job();
    j.job.set_job_id(q.bytes(0, 2));
  }
  j.claim = q.integer(0, 4);
  return j;
}

namespace {
// A set of claims as a PostgreSQL array literal: {1,2,3}.
std::string array_of(const std::vector<std::int64_t>& v) {
  std::string a = "{";
  for (std::size_t i = 0; i < v.size(); ++i) a += (i ? "," : "") + std::to_string(v[i]);
  return a + "}";
}
}  // namespace

std::optional<std::vector<SharedQueue::Held>> PgStore::renew(double lease_seconds,
                                                             const std::vector<std::int64_t>& claims) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return std::nullopt;
  Query q(conn_,
          "UPDATE jobs SET lease_until = now() + make_interval(secs => $2::float8) "
          "WHERE owner = $1 AND state = 2 AND claim = ANY($3::bigint[]) "
          "RETURNING job_id, claim, cancel_requested::integer::bigint",
          {text(replica_), seconds(lease_seconds), text(array_of(claims))});
  if (!q.ok()) {
    set_error(q.error());
    return std::nullopt;
  }
  std::vector<Held> held;
  for (int r = 0; r < q.rows(); ++r) held.push_back({q.bytes(r, 0), q.integer(r, 1), q.integer(r, 2) != 0});
  // A claim of this replica's that is not listed (nothing here runs it, or
  // a worker is still taking it on) is not renewed: it expires, and goes
  // back to the queue, unless a later round lists it.
  return held;
}

int PgStore::requeue_where(const std::string& where, const std::vector<std::string>& params) {
  std::vector<Param> p;
  for (const std::string& v : params) p.push_back(text(v));
  auto run = [&](const char* sql, const std::vector<Param>& ps) {
    Query q(conn_, sql, ps);
    if (!q.ok()) set_error(q.error());
    return q.ok();
  };
  const std::string select = "SELECT seq, job, job_id, cancel_requested::integer::bigint FROM jobs "
                             "WHERE state = 2 AND " + where + " FOR UPDATE SKIP LOCKED";
  Query rows(conn_, select.c_str(), p);
  if (!rows.ok()) {
    set_error(rows.error());
    return -1;
  }
  for (int r = 0; r < rows.rows(); ++r) {
    const std::int64_t seq = rows.integer(r, 0);
    bool ok;
    if (rows.integer(r, 3) == 0) {
      ok = run("UPDATE jobs SET state = 1, owner = NULL, claim = NULL, lease_until = NULL WHERE seq = $1::bigint",
               {integer(seq)});
    } else {
      // A cancel was asked for while it ran: it ends here, not in the queue.
      StoredJob j = row_job(seq, rows.bytes(r, 1), rows.bytes(r, 2), v1::JOB_STATE_CANCELLED);
      j.job.set_error("cancelled by request; the replica running it stopped before it could end it");
      j.job.mutable_summary()->set_end_reason(v1::END_REASON_CANCELLED);
      *j.job.mutable_finished_at() = google::protobuf::util::TimeUtil::GetCurrentTime();
      ok = run("UPDATE jobs SET state = 5, job = $2, owner = NULL, claim = NULL, lease_until = NULL, "
               "finished = now() WHERE seq = $1::bigint",
               {integer(seq), bytes(j.job.SerializeAsString())});
    }
    if (!ok) return -1;
  }
  return rows.rows();
}

int PgStore::requeue_expired() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return 0;
  Query begin(conn_, "BEGIN");
  if (!begin.ok()) return 0;
  const int n = requeue_where("lease_until < now()", {});
  Query end(conn_, n >= 0 ? "COMMIT" : "ROLLBACK");
  return n >= 0 && end.ok() ? n : 0;
}

int PgStore::give_back(std::int64_t claim) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return 0;
  Query begin(conn_, "BEGIN");
  if (!begin.ok()) return 0;
  const int n = requeue_where("claim = $1::bigint", {std::to_string(claim)});
  Query end(conn_, n >= 0 ? "COMMIT" : "ROLLBACK");
  return n >= 0 && end.ok() ? n : 0;
}

int PgStore::release_mine() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return 0;
  Query begin(conn_, "BEGIN");
  if (!begin.ok()) return 0;
  const int n = requeue_where("owner = $1", {replica_});
  Query end(conn_, n >= 0 ? "COMMIT" : "ROLLBACK");
  return n >= 0 && end.ok() ? n : 0;
}

std::optional<StoredJob> PgStore::job_where(const char* sql, const std::string& arg) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, sql, {text(arg)});
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    if (q.rows() != 1) return std::nullopt;
    return row_job(q.integer(0, 0), q.bytes(0, 1), q.bytes(0, 2), q.integer(0, 3));
  }
  return std::nullopt;
}

std::optional<StoredJob> PgStore::get_job(const std::string& job_id) {
  return job_where("SELECT seq, job, job_id, state::bigint FROM jobs WHERE job_id = $1", job_id);
}

std::optional<StoredJob> PgStore::find_by_key(const std::string& key) {
  return job_where("SELECT seq, job, job_id, state::bigint FROM jobs WHERE idempotency_key = $1", key);
}

bool PgStore::list(v1::JobState state, std::int64_t from, int limit, bool newest_first,
                   std::vector<StoredJob>& out) {
  std::lock_guard<std::mutex> lock(mutex_);
  const char* sql = newest_first
                        ? "SELECT seq, job, job_id, state::bigint FROM jobs WHERE ($1::bigint = 0 OR seq < $1::bigint) "
                          "AND ($2::integer = 0 OR state = $2::integer) ORDER BY seq DESC LIMIT $3::integer"
                        : "SELECT seq, job, job_id, state::bigint FROM jobs WHERE seq > $1::bigint "
                          "AND ($2::integer = 0 OR state = $2::integer) ORDER BY seq LIMIT $3::integer";
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, sql, {integer(from), integer(state), integer(limit)});
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    for (int r = 0; r < q.rows(); ++r)
      out.push_back(row_job(q.integer(r, 0), q.bytes(r, 1), q.bytes(r, 2), q.integer(r, 3)));
    return true;
  }
  return false;
}

std::optional<v1::Sweep> PgStore::get_sweep(const std::string& sweep_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, "SELECT sweep FROM sweeps WHERE sweep_id = $1", {text(sweep_id)});
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    v1::Sweep s;
    if (q.rows() != 1 || !s.ParseFromString(q.bytes(0, 0))) return std::nullopt;
    return s;
  }
  return std::nullopt;
}

std::optional<std::vector<v1::Job>> PgStore::sweep_jobs(const std::string& sweep_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (int attempt = 0; attempt < 2 && connected(); ++attempt) {
    Query q(conn_, "SELECT seq, job, job_id, state::bigint FROM jobs WHERE sweep_id = $1", {text(sweep_id)});
    if (!q.ok()) {
      set_error(q.error());
      continue;
    }
    std::vector<v1::Job> jobs;
    for (int r = 0; r < q.rows(); ++r)
      jobs.push_back(row_job(q.integer(r, 0), q.bytes(r, 1), q.bytes(r, 2), q.integer(r, 3)).job);
    return jobs;
  }
  return std::nullopt;
}

SharedQueue::Cancel PgStore::cancel(const std::string& job_id, v1::Job& job) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return Cancel::failed;
  auto run = [&](const char* sql, const std::vector<Param>& params) {
    Query q(conn_, sql, params);
    if (!q.ok()) set_error(q.error());
    return q.ok();
  };
  if (!run("BEGIN", {})) return Cancel::failed;
  Query row(conn_, "SELECT seq, job, job_id, state::bigint FROM jobs WHERE job_id = $1 FOR UPDATE", {text(job_id)});
  if (!row.ok() || row.rows() != 1) {
    if (!row.ok()) set_error(row.error());
    run("ROLLBACK", {});
    return row.ok() ? Cancel::not_found : Cancel::failed;
  }
  StoredJob j = row_job(row.integer(0, 0), row.bytes(0, 1), row.bytes(0, 2), row.integer(0, 3));
  Cancel outcome = Cancel::finished;
  bool ok = true;
  if (j.job.state() == v1::JOB_STATE_QUEUED) {
    j.job.set_state(v1::JOB_STATE_CANCELLED);
    j.job.set_error("cancelled by request before it started");
    j.job.mutable_summary()->set_end_reason(v1::END_REASON_CANCELLED);
    *j.job.mutable_finished_at() = google::protobuf::util::TimeUtil::GetCurrentTime();
    ok = run("UPDATE jobs SET state = 5, job = $2, finished = now() WHERE seq = $1::bigint",
             {integer(j.seq), bytes(j.job.SerializeAsString())});
    outcome = Cancel::cancelled;
  } else if (j.job.state() == v1::JOB_STATE_RUNNING) {
    ok = run("UPDATE jobs SET cancel_requested = true WHERE seq = $1::bigint", {integer(j.seq)});
    outcome = Cancel::requested;
  }
  if (!ok || !run("COMMIT", {})) {
    run("ROLLBACK", {});
    return Cancel::failed;
  }
  job = j.job;
  return outcome;
}

namespace {
// Job ids as a PostgreSQL text[] literal, each quoted.
std::string text_array(const std::vector<std::string>& ids) {
  std::string a = "{";
  for (std::size_t i = 0; i < ids.size(); ++i) {
    a += i ? ",\"" : "\"";
    for (char c : ids[i]) {
      if (c == '"' || c == '\\') a += '\\';
      a += c;
    }
    a += '"';
  }
  return a + "}";
}
}  // namespace

int PgStore::evict(double retain_seconds, std::size_t retain_bytes) {
  if (retain_seconds <= 0 && retain_bytes == 0) return 0;
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return -1;
  auto run = [&](const char* sql, const std::vector<Param>& params) {
    Query q(conn_, sql, params);
    if (!q.ok()) set_error(q.error());
    return q.ok();
  };
  if (!run("BEGIN", {})) return -1;
  auto fail = [&] {
    run("ROLLBACK", {});
    return -1;
  };
  // One replica at a time; the others skip this round.
  Query turn(conn_, "SELECT pg_try_advisory_xact_lock(727001702)::integer::bigint");
  if (!turn.ok() || turn.rows() != 1) return fail();
  if (turn.integer(0, 0) == 0) {
    run("ROLLBACK", {});
    return 0;
  }
  // Finished jobs, newest first, with the bytes of their results and of all
  // newer ones: past the age, or past the byte budget, they go.
  Query old(conn_,
            "SELECT job_id FROM (SELECT j.job_id, j.finished, "
            "sum(COALESCE(octet_length(r.result), 0)) OVER (ORDER BY j.finished DESC, j.seq DESC) AS upto "
            "FROM jobs j LEFT JOIN results r USING (job_id) WHERE j.finished IS NOT NULL) t "
            "WHERE ($1::float8 > 0 AND finished < now() - make_interval(secs => $1::float8)) "
            "OR ($2::bigint > 0 AND upto > $2::bigint)",
            {seconds(retain_seconds), integer(static_cast<std::int64_t>(retain_bytes))});
  if (!old.ok()) {
    set_error(old.error());
    return fail();
  }
  if (old.rows() == 0) {
    run("ROLLBACK", {});
    return 0;
  }
  std::vector<std::string> ids;
  for (int r = 0; r < old.rows(); ++r) ids.push_back(old.bytes(r, 0));
  const std::string id_array = text_array(ids);
  // A sweep's rows keep what their jobs said.
  Query of_sweeps(conn_,
                  "SELECT seq, job, job_id, state::bigint, sweep_id FROM jobs "
                  "WHERE job_id = ANY($1::text[]) AND sweep_id IS NOT NULL ORDER BY sweep_id",
                  {text(id_array)});
  if (!of_sweeps.ok()) {
    set_error(of_sweeps.error());
    return fail();
  }
  for (int r = 0; r < of_sweeps.rows();) {
    const std::string sweep_id = of_sweeps.bytes(r, 4);
    Query row(conn_, "SELECT sweep FROM sweeps WHERE sweep_id = $1 FOR UPDATE", {text(sweep_id)});
    v1::Sweep sweep;
    const bool have = row.ok() && row.rows() == 1 && sweep.ParseFromString(row.bytes(0, 0));
    for (; r < of_sweeps.rows() && of_sweeps.bytes(r, 4) == sweep_id; ++r) {
      if (!have) continue;
      const StoredJob j = row_job(of_sweeps.integer(r, 0), of_sweeps.bytes(r, 1), of_sweeps.bytes(r, 2),
                                  of_sweeps.integer(r, 3));
      for (v1::SweepRow& sr : *sweep.mutable_rows())
        if (sr.job_id() == j.job.job_id()) fill_row(j.job, sr);
    }
    if (have && !run("UPDATE sweeps SET sweep = $2 WHERE sweep_id = $1",
                     {text(sweep_id), bytes(sweep.SerializeAsString())}))
      return fail();
  }
  if (!run("DELETE FROM results WHERE job_id = ANY($1::text[])", {text(id_array)}) ||
      !run("DELETE FROM jobs WHERE job_id = ANY($1::text[])", {text(id_array)}) || !run("COMMIT", {}))
    return fail();
  return static_cast<int>(ids.size());
}

void PgStore::on_change(std::function<void(const std::vector<Change>&)> wake) {
  // One listener at a time; nullptr stops it (its owner is going away).
  stop_listening_ = true;
  if (listener_.joinable()) listener_.join();
  stop_listening_ = false;
  wake_ = std::move(wake);
  if (wake_) listener_ = std::thread([this] { listen_loop(); });
}

void PgStore::listen_loop() {
  pg_conn* conn = nullptr;
  while (!stop_listening_) {
    if (conn == nullptr || PQstatus(conn) != CONNECTION_OK) {
      PQfinish(conn);
      // TCP keepalives: a connection cut off without a word is noticed
      // within about 11 s, and then made again.
      const char* keys[] = {"application_name", "connect_timeout", "keepalives", "keepalives_idle",
                            "keepalives_interval", "keepalives_count", "dbname", nullptr};
      const char* values[] = {"impactsim-server listener", "10", "1", "5", "2", "3", uri_.c_str(), nullptr};
      conn = PQconnectdbParams(keys, values, 1);
      PGresult* r = PQstatus(conn) == CONNECTION_OK ? PQexec(conn, "LISTEN impactsim_jobs") : nullptr;
      const bool listening = r != nullptr && PQresultStatus(r) == PGRES_COMMAND_OK;
      PQclear(r);
      if (!listening) {
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
        continue;
      }
      wake_({});  // whatever happened while this replica was not listening
    }
    pollfd fd{PQsocket(conn), POLLIN, 0};
    if (poll(&fd, 1, 200) <= 0) continue;  // 200 ms: the stop flag is seen
    if (PQconsumeInput(conn) == 0) continue;  // broken: connect again
    std::vector<Change> changes;
    while (PGnotify* n = PQnotifies(conn)) {
      const std::string payload = n->extra ? n->extra : "";
      const std::size_t space = payload.find(' ');
      if (space != std::string::npos)
        changes.push_back({payload.substr(space + 1),
                           static_cast<v1::JobState>(std::atoi(payload.substr(0, space).c_str()))});
      PQfreemem(n);
    }
    if (!changes.empty()) wake_(changes);
  }
  PQfinish(conn);
}

}  // namespace impactsim::server
