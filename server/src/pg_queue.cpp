// The PostgreSQL store's shared queue (shared_queue.hpp): claims, leases,
// re-queues, cancels, reads of every replica's jobs, retention and the
// LISTEN connection. The store itself is pg_store.cpp.
#include <google/protobuf/util/time_util.h>
#include <poll.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <thread>

#include "pg_query.hpp"
#include "pg_store.hpp"
#include "sweep_planner.hpp"
#include "timestamp.hpp"

namespace impactsim::server {

using namespace pg;

void PgStore::set_replica(const std::string& replica) {
  std::lock_guard<std::mutex> lock(mutex_);
  replica_ = replica;
}

std::int64_t PgStore::next_value(const char* sequence) {
  std::int64_t value = 0;
  read((std::string("SELECT nextval('") + sequence + "')::bigint").c_str(), {}, [&](const Query& q) {
    if (q.rows() == 1) value = q.integer(0, 0);
  });
  return value;
}

std::int64_t PgStore::next_job_seq() { return next_value("job_seq"); }
std::int64_t PgStore::next_sweep_seq() { return next_value("sweep_seq"); }

std::int64_t PgStore::queued_count() {
  std::int64_t n = -1;
  read("SELECT count(*)::bigint FROM jobs WHERE state = 1", {}, [&](const Query& q) {
    if (q.rows() == 1) n = q.integer(0, 0);
  });
  return n;
}

std::optional<StoredJob> PgStore::claim(bool paced_ok, double lease_seconds, bool suspect_ok) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return std::nullopt;
  Query q(conn_,
          "UPDATE jobs SET state = 2, owner = $1, claim = nextval('claim_seq'), "
          "lease_until = now() + make_interval(secs => $2::float8) "
          "WHERE seq = (SELECT seq FROM jobs WHERE state = 1 AND ($3::boolean OR NOT paced) "
          "AND ($4::boolean OR interrupted = 0) ORDER BY seq FOR UPDATE SKIP LOCKED LIMIT 1) "
          "RETURNING seq, job, job_id, scenario, claim",
          {text(replica_), seconds(lease_seconds), text(paced_ok ? "true" : "false"),
           text(suspect_ok ? "true" : "false")});
  if (!q.ok()) {
    set_error(q.error());
    return std::nullopt;
  }
  if (q.rows() != 1) return std::nullopt;
  StoredJob j = row_job(q.integer(0, 0), q.bytes(0, 1), q.bytes(0, 2), v1::JOB_STATE_RUNNING, q.bytes(0, 3));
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

int PgStore::requeue_where(const std::string& where, const std::vector<std::string>& params, int lost_runs_up_to) {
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
    if (rows.integer(r, 3) == 0 && lost_runs_up_to > 0) {
      // A lost run: counted in the job, which may end here (a job that
      // takes its replica down must not take every replica down in turn).
      StoredJob j = row_job(seq, rows.bytes(r, 1), rows.bytes(r, 2), v1::JOB_STATE_RUNNING);
      const bool ends = !j.damaged && count_interrupted_run(j.job, lost_runs_up_to);
      if (!ends) requeue(j.job);
      ok = j.damaged ? run("UPDATE jobs SET state = 1, owner = NULL, claim = NULL, lease_until = NULL "
                           "WHERE seq = $1::bigint",
                           {integer(seq)})
                     : run("UPDATE jobs SET state = $2::integer, job = $3, owner = NULL, claim = NULL, "
                           "lease_until = NULL, finished = CASE WHEN $2::integer = 4 THEN now() END, "
                           "interrupted = $4::integer WHERE seq = $1::bigint",
                           {integer(seq), integer(j.job.state()), bytes(j.job.SerializeAsString()),
                            integer(j.job.interrupted_runs())});
    } else if (rows.integer(r, 3) == 0) {
      ok = run("UPDATE jobs SET state = 1, owner = NULL, claim = NULL, lease_until = NULL WHERE seq = $1::bigint",
               {integer(seq)});
    } else {
      // A cancel was asked for while it ran: it ends here, not in the queue.
      StoredJob j = row_job(seq, rows.bytes(r, 1), rows.bytes(r, 2), v1::JOB_STATE_CANCELLED);
      j.job.set_error("cancelled by request; the replica running it stopped before it could end it");
      j.job.mutable_summary()->set_end_reason(v1::END_REASON_CANCELLED);
      *j.job.mutable_finished_at() = now_timestamp();
      ok = run("UPDATE jobs SET state = 5, job = $2, owner = NULL, claim = NULL, lease_until = NULL, "
               "finished = now() WHERE seq = $1::bigint",
               {integer(seq), bytes(j.job.SerializeAsString())});
    }
    if (!ok) return -1;
  }
  return rows.rows();
}

int PgStore::requeue_expired(int max_interrupted_runs) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return 0;
  Query begin(conn_, "BEGIN");
  if (!begin.ok()) return 0;
  const int n = requeue_where("lease_until < now()", {}, std::max(1, max_interrupted_runs));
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
  std::optional<StoredJob> job;
  read(sql, {text(arg)}, [&](const Query& q) {
    if (q.rows() == 1) job = row_job(q.integer(0, 0), q.bytes(0, 1), q.bytes(0, 2), q.integer(0, 3));
  });
  return job;
}

std::optional<StoredJob> PgStore::get_job(const std::string& job_id) {
  return job_where("SELECT seq, job, job_id, state::bigint FROM jobs WHERE job_id = $1", job_id);
}

std::optional<StoredJob> PgStore::find_by_key(const std::string& key) {
  return job_where("SELECT seq, job, job_id, state::bigint FROM jobs WHERE idempotency_key = $1", key);
}

bool PgStore::list(v1::JobState state, std::int64_t from, int limit, bool newest_first,
                   std::vector<StoredJob>& out) {
  const char* sql = newest_first
                        ? "SELECT seq, job, job_id, state::bigint FROM jobs WHERE ($1::bigint = 0 OR seq < $1::bigint) "
                          "AND ($2::integer = 0 OR state = $2::integer) ORDER BY seq DESC LIMIT $3::integer"
                        : "SELECT seq, job, job_id, state::bigint FROM jobs WHERE seq > $1::bigint "
                          "AND ($2::integer = 0 OR state = $2::integer) ORDER BY seq LIMIT $3::integer";
  return read(sql, {integer(from), integer(state), integer(limit)}, [&](const Query& q) {
    for (int r = 0; r < q.rows(); ++r)
      out.push_back(row_job(q.integer(r, 0), q.bytes(r, 1), q.bytes(r, 2), q.integer(r, 3)));
  });
}

std::optional<v1::Sweep> PgStore::get_sweep(const std::string& sweep_id) {
  std::optional<v1::Sweep> sweep;
  read("SELECT sweep FROM sweeps WHERE sweep_id = $1", {text(sweep_id)}, [&](const Query& q) {
    if (q.rows() == 1 && !sweep.emplace().ParseFromString(q.bytes(0, 0))) sweep.reset();
  });
  return sweep;
}

std::optional<std::vector<v1::Job>> PgStore::sweep_jobs(const std::string& sweep_id) {
  std::vector<v1::Job> jobs;
  if (!read("SELECT seq, job, job_id, state::bigint FROM jobs WHERE sweep_id = $1", {text(sweep_id)},
            [&](const Query& q) {
              for (int r = 0; r < q.rows(); ++r)
                jobs.push_back(row_job(q.integer(r, 0), q.bytes(r, 1), q.bytes(r, 2), q.integer(r, 3)).job);
            }))
    return std::nullopt;
  return jobs;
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
    *j.job.mutable_finished_at() = now_timestamp();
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

bool PgStore::release_key(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!connected()) return false;
  auto run = [&](const char* sql, const std::vector<Param>& params) {
    Query q(conn_, sql, params);
    if (!q.ok()) set_error(q.error());
    return q.ok();
  };
  if (!run("BEGIN", {})) return false;
  Query row(conn_, "SELECT seq, job, job_id, state::bigint FROM jobs WHERE job_id = $1 FOR UPDATE", {text(job_id)});
  bool ok = row.ok();
  if (!ok) set_error(row.error());
  if (ok && row.rows() == 1) {
    StoredJob j = row_job(row.integer(0, 0), row.bytes(0, 1), row.bytes(0, 2), row.integer(0, 3));
    j.job.clear_idempotency_key();
    ok = j.damaged ? run("UPDATE jobs SET idempotency_key = NULL WHERE seq = $1::bigint", {integer(j.seq)})
                   : run("UPDATE jobs SET idempotency_key = NULL, job = $2 WHERE seq = $1::bigint",
                         {integer(j.seq), bytes(j.job.SerializeAsString())});
  }
  if (!ok || !run("COMMIT", {})) {
    run("ROLLBACK", {});
    return false;
  }
  return true;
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

int PgStore::evict(double retain_seconds, std::size_t retain_bytes, int max_jobs, std::size_t retain_jobs) {
  if ((retain_seconds <= 0 && retain_bytes == 0 && retain_jobs == 0) || max_jobs <= 0) return 0;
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
  // Sweeps whose jobs are all gone, --retain-seconds after their last row's end.
  auto drop_old_sweeps = [&] {
    return run("DELETE FROM sweeps WHERE $1::float8 > 0 AND done < now() - make_interval(secs => $1::float8)",
               {seconds(retain_seconds)});
  };
  // Finished jobs, newest first, with the bytes of their results and of all
  // newer ones and their place: past the age, the byte budget or the count,
  // they go.
  Query old(conn_,
            "SELECT job_id FROM (SELECT j.job_id, j.finished, "
            "sum(COALESCE(octet_length(r.result), 0)) OVER (ORDER BY j.finished DESC, j.seq DESC) AS upto, "
            "row_number() OVER (ORDER BY j.finished DESC, j.seq DESC) AS place "
            "FROM jobs j LEFT JOIN results r USING (job_id) WHERE j.finished IS NOT NULL) t "
            "WHERE ($1::float8 > 0 AND finished < now() - make_interval(secs => $1::float8)) "
            "OR ($2::bigint > 0 AND upto > $2::bigint) OR ($4::bigint > 0 AND place > $4::bigint) "
            "ORDER BY finished LIMIT $3::bigint",
            {seconds(retain_seconds), integer(static_cast<std::int64_t>(retain_bytes)), integer(max_jobs),
             integer(static_cast<std::int64_t>(retain_jobs))});
  if (!old.ok()) {
    set_error(old.error());
    return fail();
  }
  if (old.rows() == 0) {
    if (!drop_old_sweeps() || !run("COMMIT", {})) return fail();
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
  std::vector<v1::Sweep> sweeps;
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
    if (have) sweeps.push_back(std::move(sweep));
  }
  if (!run("DELETE FROM results WHERE job_id = ANY($1::text[])", {text(id_array)}) ||
      !run("DELETE FROM jobs WHERE job_id = ANY($1::text[])", {text(id_array)}))
    return fail();
  // The sweeps keep what their jobs said; one whose jobs are now all gone
  // says since when (its last row's end), and goes --retain-seconds after
  // it (review: sweeps were kept for ever, whatever the retention).
  for (const v1::Sweep& sweep : sweeps) {
    std::vector<std::string> row_ids;
    for (const v1::SweepRow& sr : sweep.rows()) row_ids.push_back(sr.job_id());
    Query left(conn_, "SELECT count(*)::bigint FROM jobs WHERE job_id = ANY($1::text[])", {text(text_array(row_ids))});
    if (!left.ok() || left.rows() != 1) {
      set_error(left.error());
      return fail();
    }
    const std::string blob = sweep.SerializeAsString();
    bool ok;
    if (left.integer(0, 0) > 0) {
      ok = run("UPDATE sweeps SET sweep = $2 WHERE sweep_id = $1", {text(sweep.sweep_id()), bytes(blob)});
    } else {
      const google::protobuf::Timestamp last = last_row_end(sweep);
      const double since = static_cast<double>(last.seconds()) + last.nanos() * 1e-9;
      ok = run("UPDATE sweeps SET sweep = $2, done = to_timestamp($3::float8) WHERE sweep_id = $1",
               {text(sweep.sweep_id()), bytes(blob), seconds(since)});
    }
    if (!ok) return fail();
  }
  if (!drop_old_sweeps() || !run("COMMIT", {})) return fail();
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
      // Its notices are not the server's to print, as the other
      // connections' (review: a restart of the database printed its FATAL
      // line on the server's stderr, unprefixed; the lost connection is
      // noticed and made again below).
      if (conn != nullptr) PQsetNoticeProcessor(conn, [](void*, const char*) {}, nullptr);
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
