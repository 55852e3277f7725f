// What the PostgreSQL store's two halves share (pg_store.cpp: the store;
// pg_queue.cpp: the shared queue): statement parameters, one statement and
// its binary result, and a job read from its row. Private to the server.
#pragma once

#include <libpq-fe.h>

#include <cstring>

#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "job_store.hpp"

namespace impactsim::server::pg {

// A parameter of a statement: text, or bytes sent as binary (bytea).
struct Param {
  std::string value;
  bool binary = false;
  bool null = false;
};

inline Param text(std::string v) { return Param{std::move(v), false, false}; }
inline Param bytes(std::string v) { return Param{std::move(v), true, false}; }
inline Param integer(std::int64_t v) { return Param{std::to_string(v), false, false}; }
inline Param seconds(double s) { return Param{std::to_string(s), false, false}; }
inline Param null_param() { return Param{"", false, true}; }

inline std::string trimmed(const char* s) {
  std::string e = s ? s : "";
  while (!e.empty() && (e.back() == '\n' || e.back() == ' ')) e.pop_back();
  return e;
}

// Every integer a query reads is cast to bigint: 8 bytes, big-endian.
inline std::int64_t big_endian_int(const char* p, int n) {
  std::int64_t v = 0;
  for (int i = 0; i < n; ++i) v = (v << 8) | static_cast<unsigned char>(p[i]);
  if (n == 4) v = static_cast<std::int32_t>(v);  // sign of an int4
  return v;
}

// One statement and its result (binary result format).
class Query {
 public:
  Query(PGconn* conn, const char* sql, const std::vector<Param>& params = {}) {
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
  // Failed because it was held up: a statement timeout (57014) or a lock it
  // could not get in time (55P03).
  bool held_up() const {
    const char* state = res_ ? PQresultErrorField(res_, PG_DIAG_SQLSTATE) : nullptr;
    return state != nullptr && (std::strcmp(state, "57014") == 0 || std::strcmp(state, "55P03") == 0);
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

// A job read from its row: the state column is the truth (a re-queue sets
// only the column); a job back in the queue has not started. A row that
// does not parse is reported damaged, with its seq and id only.
inline StoredJob row_job(std::int64_t seq, const std::string& blob, const std::string& job_id, std::int64_t state) {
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

// ... with its scenario: damaged too if that does not parse.
inline StoredJob row_job(std::int64_t seq, const std::string& blob, const std::string& job_id, std::int64_t state,
                         const std::string& scenario) {
  StoredJob j = row_job(seq, blob, job_id, state);
  if (!j.damaged && !j.scenario.ParseFromString(scenario)) {
    j = StoredJob();
    j.seq = seq;
    j.job.set_job_id(job_id);
    j.damaged = true;
  }
  return j;
}

}  // namespace impactsim::server::pg
