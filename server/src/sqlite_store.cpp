#include "sqlite_store.hpp"

#include <sqlite3.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <system_error>
#include <unordered_set>

#include "store_lock.hpp"

namespace impactsim::server {

namespace {

// RAII prepared statement: prepared here and finalized at the end of its
// scope, or (`cached`) one the store prepared once, only reset here.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql) { sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr); }
  explicit Statement(sqlite3_stmt* cached) : stmt_(cached), owned_(false) {}
  ~Statement() {
    if (owned_) {
      sqlite3_finalize(stmt_);
    } else if (stmt_ != nullptr) {
      sqlite3_reset(stmt_);
      sqlite3_clear_bindings(stmt_);
    }
  }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  sqlite3_stmt* get() const { return stmt_; }
  bool ok() const { return stmt_ != nullptr; }
  void bind(int i, std::int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
  void bind(int i, const std::string& v) {
    sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  void bind_blob(int i, const std::string& v) {
    sqlite3_bind_blob(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  // Not copied: `v` must outlive this Statement (declared before it).
  void bind_blob_static(int i, const std::string& v) {
    sqlite3_bind_blob(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_STATIC);
  }
  void bind_null(int i) { sqlite3_bind_null(stmt_, i); }
  int step() { return sqlite3_step(stmt_); }
  std::string blob(int col) const {
    const void* p = sqlite3_column_blob(stmt_, col);
    const int n = sqlite3_column_bytes(stmt_, col);
    return p ? std::string(static_cast<const char*>(p), static_cast<std::size_t>(n)) : std::string();
  }
  std::string text(int col) const {
    const unsigned char* p = sqlite3_column_text(stmt_, col);
    return p ? std::string(reinterpret_cast<const char*>(p)) : std::string();
  }
  std::int64_t integer(int col) const { return sqlite3_column_int64(stmt_, col); }

 private:
  sqlite3_stmt* stmt_ = nullptr;
  bool owned_ = true;
};

constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS jobs(
  seq INTEGER PRIMARY KEY,
  job_id TEXT NOT NULL UNIQUE,
  state INTEGER NOT NULL,
  idempotency_key TEXT,
  job BLOB NOT NULL,
  scenario BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS results(job_id TEXT PRIMARY KEY, result BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS result_files(
  job_id TEXT PRIMARY KEY,
  file TEXT NOT NULL,
  bytes INTEGER NOT NULL,
  checksum INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS sweeps(sweep_id TEXT PRIMARY KEY, sweep BLOB NOT NULL);
)sql";

}  // namespace

std::unique_ptr<SqliteStore> SqliteStore::open(const std::string& path, std::string& error,
                                               const Options& options) {
  std::unique_ptr<SqliteStore> store(new SqliteStore());
  store->path_ = path;
  store->options_ = options;
  if (path != ":memory:") {
    const std::filesystem::path parent = std::filesystem::path(path).parent_path();
    std::error_code ec;
    if (!parent.empty()) std::filesystem::create_directories(parent, ec);
    if (ec) {
      error = "cannot create the store directory " + parent.string() + ": " + ec.message();
      return nullptr;
    }
  }
  // The database's own name (symbolic links resolved): its lock and its
  // result folder are beside it, whatever name leads to it.
  std::string real_path = path;
  if (path != ":memory:") {
    std::error_code ec;
    const std::filesystem::path real = std::filesystem::weakly_canonical(path, ec);
    if (!ec) real_path = real.string();
    if ((store->lock_fd_ = lock_store(path, real_path, error)) < 0) return nullptr;
    store->marks_path_ = real_path + ".running";
    if ((store->file_lock_fd_ = lock_database_file(path, error)) < 0) return nullptr;
  }
  if (sqlite3_open_v2(path.c_str(), &store->db_,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                      nullptr) != SQLITE_OK) {
    error = "cannot open the store " + path + ": " + store->sqlite_error();
    return nullptr;
  }
  sqlite3_busy_timeout(store->db_, kBusyTimeoutMs);
  // SQLite opens a file it may not write read-only without a word, and the
  // server would answer every submit INTERNAL: refuse it now.
  if (sqlite3_db_readonly(store->db_, "main") == 1) {
    error = "the store " + path + " is read-only (check the file's permissions and owner); the server needs to write it";
    return nullptr;
  }
  // A damaged file is refused before anything is read from it.
  if (path != ":memory:") {
    Statement check(store->db_, "PRAGMA quick_check");
    const int rc = check.ok() ? check.step() : SQLITE_ERROR;
    const std::string verdict = rc == SQLITE_ROW ? check.text(0) : store->sqlite_error();
    if (verdict != "ok") {
      error = "the store " + path + " is damaged (PRAGMA quick_check: " + verdict.substr(0, 300) +
              "); restore it from a backup, or move it away with its result folder " + path +
              ".results to start with an empty store";
      return nullptr;
    }
  }
  // A new store's pages are 4 KiB (SQLite's default; a store made before
  // keeps its own, a page size is fixed once a file has tables). From
  // 2026-12-22 to 12-25 they were 64 KiB, for full results of 230 KB as
  // rows (4 pages, not 57); since a result of 64 KiB or more is a file
  // beside the store, a row is a summary of ~1.4 KB, and a commit of a few
  // of them wrote 64 KiB frames: 27 MB of WAL a 1000-point sweep (9 MB at
  // 4 KiB). Against 64 KiB pages, A/B on 2026-12-25: 8 clients' single
  // summaries-only jobs 1098-1114 -> 1202-1227 jobs/s, with full results
  // 508-537 -> 576-593, one client's p50 2.01 -> 1.56-1.72 ms; 300-point
  // full-result sweeps 4.5 % faster, summaries sweeps the same (16 KiB
  // pages: as 4 KiB, within the noise). Before the journal mode: a WAL
  // file keeps the size.
  if (!store->exec("PRAGMA page_size=4096")) {
    error = "cannot initialise the store " + path + ": " + store->last_error();
    return nullptr;
  }
  // WAL: readers never wait for the writer; NORMAL: a committed transaction
  // survives a crash of this process (not necessarily a power cut).
  if (path != ":memory:" && !store->exec("PRAGMA journal_mode=WAL")) {
    error = "cannot use the store " + path + ": " + store->last_error();
    return nullptr;
  }
  // After the page size, in KiB: SQLite's page count for the cache is
  // computed from the page size it knows when the cache is first used.
  const std::string cache_size =
      "PRAGMA cache_size=-" + std::to_string(std::max<std::int64_t>(1, options.page_cache_bytes >> 10));
  if (!store->exec("PRAGMA synchronous=NORMAL") || !store->exec(cache_size.c_str()) || !store->exec(kSchema)) {
    error = "cannot initialise the store " + path + ": " + store->last_error();
    return nullptr;
  }
  {
    Statement get(store->db_, "SELECT value FROM meta WHERE key = 'server_id'");
    if (get.ok() && get.step() == SQLITE_ROW) store->server_id_ = get.text(0);
  }
  if (store->server_id_.empty()) {
    store->server_id_ = new_store_id();
    Statement put(store->db_, "INSERT INTO meta(key, value) VALUES('server_id', ?1)");
    put.bind(1, store->server_id_);
    if (!put.ok() || put.step() != SQLITE_DONE) {
      error = "cannot write to the store " + path + ": " + store->sqlite_error();
      return nullptr;
    }
  }
  // The write probe: the store can be written now, not only at the first submit.
  const std::string probe =
      "INSERT OR REPLACE INTO meta(key, value) VALUES('opened_by_pid', '" + std::to_string(getpid()) + "')";
  if (!store->exec(probe.c_str())) {
    error = "cannot write to the store " + path + ": " + store->last_error();
    return nullptr;
  }
  if (path != ":memory:") {
    const std::string folder = real_path + ".results";
    if (!ResultFiles::prepare(folder, error)) return nullptr;
    store->files_ = std::make_unique<ResultFiles>(folder);
    if (!store->files_->belongs_to(store->server_id_, error)) return nullptr;
  }
  {
    // Finalized before the checkpoint below, which its read would hold off
    // (SQLITE_LOCKED: a WAL left by a crash stayed until the next commits'
    // checkpoints, before 2026-12-24).
    Statement max(store->db_, "SELECT COALESCE(MAX(seq), 0) FROM jobs");
    if (max.ok() && max.step() == SQLITE_ROW) store->note_seq(max.integer(0));
  }
  if (path != ":memory:" && !store->start_checkpointer(error)) return nullptr;
  if (store->files_) store->sweep_result_files();
  return store;
}

std::int64_t SqliteStore::page_cache_used() const {
  int current = 0, highwater = 0;
  if (sqlite3_db_status(db_, SQLITE_DBSTATUS_CACHE_USED, &current, &highwater, 0) != SQLITE_OK) return -1;
  return current;
}

std::string SqliteStore::describe() const {
  std::string d = "SQLite " + path_;
  if (!files_) return d;
  d += " (results of " + std::to_string(options_.result_file_bytes >> 10) + " KiB or more in " + files_->dir() + "/";
  if (swept_files_ > 0)
    d += "; " + std::to_string(swept_files_) + " result file(s) that no row named removed at open";
  return d + ")";
}

// The files no row names (a crash between a file's write and its commit,
// or between a commit and the removal it allowed), removed only from a
// state on disk (the WAL a crash left behind checkpointed at open) and a
// complete list of the rows: never on a list that failed midway.
void SqliteStore::sweep_result_files() {
  if (!opened_durable_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  std::unordered_set<std::string> named;
  Statement files(db_, "SELECT file FROM result_files");
  int rc = files.ok() ? files.step() : SQLITE_ERROR;
  for (; rc == SQLITE_ROW; rc = files.step()) named.insert(files.text(0));
  if (rc == SQLITE_DONE) swept_files_ = files_->sweep(named);
}

SqliteStore::~SqliteStore() {
  if (checkpointer_.joinable()) {
    {
      std::lock_guard<std::mutex> lock(checkpoint_mu_);
      stopping_ = true;
    }
    checkpoint_cv_.notify_one();
    checkpointer_.join();
  }
  sqlite3_close_v2(checkpoint_db_);  // before the last connection, which checkpoints the rest
  for (const auto& [sql, stmt] : prepared_) sqlite3_finalize(stmt);
  sqlite3_close_v2(db_);
  if (file_lock_fd_ >= 0) ::close(file_lock_fd_);  // after SQLite's own descriptors
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the lock
}

sqlite3_stmt* SqliteStore::prepared(const char* sql) {
  auto it = prepared_.find(sql);
  if (it != prepared_.end()) return it->second;
  sqlite3_stmt* stmt = nullptr;
  if (sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt, nullptr) != SQLITE_OK) return nullptr;
  prepared_.emplace(sql, stmt);
  return stmt;
}

bool SqliteStore::exec(const char* sql) {
  char* msg = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &msg) == SQLITE_OK) return true;
  sqlite3_free(msg);  // the same text as sqlite3_errmsg, which sqlite_error() extends
  set_error(sqlite_error());
  return false;
}

std::string SqliteStore::sqlite_error() const {
  if (!db_) return "out of memory";
  std::string e = sqlite3_errmsg(db_);
  // The operating system's reason, when there is one: "disk I/O error (File too large)".
  const int code = sqlite3_extended_errcode(db_) & 0xff;
  const int os = sqlite3_system_errno(db_);
  if (os != 0 && (code == SQLITE_IOERR || code == SQLITE_FULL || code == SQLITE_CANTOPEN))
    e += std::string(" (") + std::strerror(os) + ")";
  else if (code == SQLITE_IOERR || code == SQLITE_FULL)
    e += full_disk_reason();
  return e;
}

// A write into the WAL that fails leaves SQLite without its errno (the
// rollback's calls come first): the reason is looked for here, a file at
// the process's size limit or a file system with no room.
std::string SqliteStore::full_disk_reason() const {
  if (path_ == ":memory:") return "";
  constexpr std::uintmax_t kLargestWrite = std::uintmax_t{2} << 16;  // an older store's 64 KiB page and frame, twice
  rlimit limit{};
  if (getrlimit(RLIMIT_FSIZE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY) {
    for (const std::string& file : {path_ + "-wal", path_}) {  // commits write the WAL
      std::error_code ec;
      const std::uintmax_t size = std::filesystem::file_size(file, ec);
      if (!ec && size + kLargestWrite >= limit.rlim_cur)
        return std::string(" (") + std::strerror(EFBIG) + ": " + file + " is at the file size limit, " +
               std::to_string(static_cast<unsigned long long>(limit.rlim_cur)) + " bytes)";
    }
  }
  std::error_code ec;
  const std::filesystem::path dir = std::filesystem::absolute(path_, ec).parent_path();
  const std::filesystem::space_info room = std::filesystem::space(dir, ec);
  if (!ec && room.available < kLargestWrite)
    return std::string(" (") + std::strerror(ENOSPC) + ": " + std::to_string(room.available) + " bytes free in " +
           dir.string() + ")";
  return "";
}

std::vector<StoredJob> SqliteStore::load_jobs() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<StoredJob> jobs;
  Statement q(db_, "SELECT seq, job, scenario, job_id FROM jobs ORDER BY seq");
  while (q.ok() && q.step() == SQLITE_ROW) {
    StoredJob j;
    j.seq = q.integer(0);
    if (!j.job.ParseFromString(q.blob(1)) || !j.scenario.ParseFromString(q.blob(2)) ||
        j.job.job_id() != q.text(3)) {
      j = StoredJob();
      j.seq = q.integer(0);
      j.job.set_job_id(q.text(3));
      j.damaged = true;
    }
    jobs.push_back(std::move(j));
  }
  return jobs;
}

std::map<std::string, std::size_t> SqliteStore::load_result_sizes() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::map<std::string, std::size_t> sizes;
  Statement q(db_, "SELECT job_id, length(result) FROM results UNION ALL SELECT job_id, bytes FROM result_files");
  while (q.ok() && q.step() == SQLITE_ROW) sizes[q.text(0)] = static_cast<std::size_t>(q.integer(1));
  return sizes;
}

std::vector<v1::Sweep> SqliteStore::load_sweeps() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<v1::Sweep> sweeps;
  Statement q(db_, "SELECT sweep FROM sweeps ORDER BY rowid");
  while (q.ok() && q.step() == SQLITE_ROW) {
    v1::Sweep s;
    if (s.ParseFromString(q.blob(0))) sweeps.push_back(std::move(s));
  }
  return sweeps;
}

std::optional<v1::Result> SqliteStore::get_result(const std::string& job_id, std::string* damage) {
  if (damage) damage->clear();
  std::string bytes, from = "its row";
  {
    // The file is read under the lock too: retention cannot remove it midway.
    std::lock_guard<std::mutex> lock(mutex_);
    Statement f(prepared("SELECT file, bytes, checksum FROM result_files WHERE job_id = ?1"));
    f.bind(1, job_id);
    if (f.ok() && f.step() == SQLITE_ROW) {
      std::string problem = "its file " + f.text(0) + " is not beside a memory store";
      std::optional<std::string> read =
          files_ ? files_->read(f.text(0), static_cast<std::uint64_t>(f.integer(1)),
                                static_cast<std::uint64_t>(f.integer(2)), problem)
                 : std::nullopt;
      if (!read) {
        if (damage) *damage = problem;
        return std::nullopt;
      }
      bytes = std::move(*read);
      from = "its file " + files_->path(f.text(0));
    } else {
      Statement q(prepared("SELECT result FROM results WHERE job_id = ?1"));
      q.bind(1, job_id);
      if (!q.ok() || q.step() != SQLITE_ROW) return std::nullopt;
      bytes = q.blob(0);
    }
  }
  v1::Result r;
  if (!r.ParseFromString(bytes)) {
    if (damage) *damage = from + " does not parse";
    return std::nullopt;
  }
  return r;
}

std::optional<v1::Scenario> SqliteStore::get_scenario(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mutex_);
  Statement q(prepared("SELECT scenario FROM jobs WHERE job_id = ?1"));
  q.bind(1, job_id);
  if (!q.ok() || q.step() != SQLITE_ROW) return std::nullopt;
  v1::Scenario s;
  if (!s.ParseFromString(q.blob(0))) return std::nullopt;
  return s;
}

// One transaction, holding the store's mutex from BEGIN IMMEDIATE to COMMIT
// or ROLLBACK.
class SqliteStore::SqliteBatch final : public JobStore::Batch {
 public:
  explicit SqliteBatch(SqliteStore& store);
  ~SqliteBatch() override;  // rolls back unless committed
  bool put_job(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario, const Guard& guard) override;
  bool put_result(const std::string& job_id, const std::string& result) override;
  bool put_sweep(const v1::Sweep& sweep) override;
  bool delete_job(const std::string& job_id) override;
  bool delete_sweep(const std::string& sweep_id) override;
  bool commit() override;

 private:
  // After a failed statement: no further statement runs in this
  // transaction. SQLite rolls a transaction back by itself on some errors
  // (SQLITE_FULL, SQLITE_IOERR, ...); statements after that would run in
  // autocommit mode and persist on their own.
  bool fail();
  // The job's result file, if it has one: its row goes, and the file once
  // this transaction has committed.
  bool drop_result_file(const std::string& job_id);
  bool run(const char* sql, const std::string& job_id);  // a statement of one job_id
  SqliteStore& store_;
  std::unique_lock<std::mutex> lock_;
  bool open_ = false;
  bool failed_ = false;
  std::vector<std::string> written_;   // result files made here: removed unless committed
  std::vector<std::string> obsolete_;  // result files this transaction unlinks from their rows
};

std::unique_ptr<JobStore::Batch> SqliteStore::begin() { return std::make_unique<SqliteBatch>(*this); }

SqliteStore::SqliteBatch::SqliteBatch(SqliteStore& store) : store_(store), lock_(store.mutex_) {
  store_.bound_wal();
  open_ = store_.exec("BEGIN IMMEDIATE");
}

SqliteStore::SqliteBatch::~SqliteBatch() {
  if (open_ && sqlite3_get_autocommit(store_.db_) == 0) store_.exec("ROLLBACK");
  for (const std::string& name : written_) store_.files_->remove(name);  // cleared by a commit
}

bool SqliteStore::SqliteBatch::fail() {
  failed_ = true;
  if (open_ && sqlite3_get_autocommit(store_.db_) != 0) open_ = false;  // SQLite rolled it back
  return false;
}

bool SqliteStore::SqliteBatch::put_job(std::int64_t seq, const v1::Job& job, const v1::Scenario* scenario,
                                       const Guard& /*guard: no claims without a shared queue*/) {
  if (!open_ || failed_) return false;
  std::string job_blob, scenario_blob;
  job.SerializeToString(&job_blob);
  bool ok;
  if (scenario != nullptr) {
    scenario->SerializeToString(&scenario_blob);
    Statement s(store_.prepared(
        "INSERT INTO jobs(seq, job_id, state, idempotency_key, job, scenario) VALUES(?1, ?2, ?3, ?4, ?5, ?6)"));
    s.bind(1, seq);
    s.bind(2, job.job_id());
    s.bind(3, static_cast<std::int64_t>(job.state()));
    if (job.idempotency_key().empty()) s.bind_null(4); else s.bind(4, job.idempotency_key());
    s.bind_blob_static(5, job_blob);
    s.bind_blob_static(6, scenario_blob);
    ok = s.ok() && s.step() == SQLITE_DONE;
    if (ok) store_.note_seq(seq);
  } else {
    Statement s(store_.prepared("UPDATE jobs SET state = ?2, job = ?3 WHERE seq = ?1"));
    s.bind(1, seq);
    s.bind(2, static_cast<std::int64_t>(job.state()));
    s.bind_blob_static(3, job_blob);
    ok = s.ok() && s.step() == SQLITE_DONE;
    if (ok && sqlite3_changes(store_.db_) != 1) {
      store_.set_error("no job with sequence number " + std::to_string(seq) + " to update");
      return fail();
    }
  }
  if (!ok) {
    store_.set_error(store_.sqlite_error());
    return fail();
  }
  return true;
}

bool SqliteStore::SqliteBatch::run(const char* sql, const std::string& job_id) {
  Statement s(store_.prepared(sql));
  s.bind(1, job_id);
  if (s.ok() && s.step() == SQLITE_DONE) return true;
  store_.set_error(store_.sqlite_error());
  return fail();
}

bool SqliteStore::SqliteBatch::drop_result_file(const std::string& job_id) {
  if (!store_.files_) return true;  // a memory store has none
  {
    Statement q(store_.prepared("SELECT file FROM result_files WHERE job_id = ?1"));  // reset before the DELETE
    q.bind(1, job_id);
    const int rc = q.ok() ? q.step() : SQLITE_ERROR;
    if (rc == SQLITE_DONE) return true;
    if (rc != SQLITE_ROW) {
      store_.set_error(store_.sqlite_error());
      return fail();
    }
    obsolete_.push_back(q.text(0));
  }
  return run("DELETE FROM result_files WHERE job_id = ?1", job_id);
}

bool SqliteStore::SqliteBatch::put_result(const std::string& job_id, const std::string& result) {
  if (!open_ || failed_ || !drop_result_file(job_id)) return false;
  if (store_.files_ && result.size() >= store_.options_.result_file_bytes) {
    std::string name, error;
    if (!store_.files_->write(job_id, result, name, error)) {
      store_.set_error(error);
      return fail();
    }
    written_.push_back(name);
    if (!run("DELETE FROM results WHERE job_id = ?1", job_id)) return false;
    Statement s(store_.prepared("INSERT INTO result_files(job_id, file, bytes, checksum) VALUES(?1, ?2, ?3, ?4)"));
    s.bind(1, job_id);
    s.bind(2, name);
    s.bind(3, static_cast<std::int64_t>(result.size()));
    s.bind(4, static_cast<std::int64_t>(content_checksum(result)));
    if (s.ok() && s.step() == SQLITE_DONE) return true;
  } else {
    Statement s(store_.prepared("INSERT OR REPLACE INTO results(job_id, result) VALUES(?1, ?2)"));
    s.bind(1, job_id);
    s.bind_blob_static(2, result);
    if (s.ok() && s.step() == SQLITE_DONE) return true;
  }
  store_.set_error(store_.sqlite_error());
  return fail();
}

bool SqliteStore::SqliteBatch::delete_job(const std::string& job_id) {
  if (!open_ || failed_ || !drop_result_file(job_id)) return false;
  return run("DELETE FROM results WHERE job_id = ?1", job_id) && run("DELETE FROM jobs WHERE job_id = ?1", job_id);
}

bool SqliteStore::SqliteBatch::delete_sweep(const std::string& sweep_id) {
  if (!open_ || failed_) return false;
  return run("DELETE FROM sweeps WHERE sweep_id = ?1", sweep_id);
}

bool SqliteStore::SqliteBatch::put_sweep(const v1::Sweep& sweep) {
  if (!open_ || failed_) return false;
  std::string blob;
  sweep.SerializeToString(&blob);
  Statement s(store_.prepared("INSERT OR REPLACE INTO sweeps(sweep_id, sweep) VALUES(?1, ?2)"));
  s.bind(1, sweep.sweep_id());
  s.bind_blob_static(2, blob);
  if (s.ok() && s.step() == SQLITE_DONE) return true;
  store_.set_error(store_.sqlite_error());
  return fail();
}

bool SqliteStore::SqliteBatch::commit() {
  if (!open_) return false;
  open_ = false;
  if (failed_) {
    if (sqlite3_get_autocommit(store_.db_) == 0) store_.exec("ROLLBACK");
    return false;
  }
  if (store_.exec("COMMIT")) {
    written_.clear();
    // Not yet: at synchronous=NORMAL this commit reaches the disk with the
    // next checkpoint, and a power cut before it would bring back rows that
    // name these files.
    store_.defer_removals(obsolete_);
    return true;
  }
  // A COMMIT that failed may still have reached the WAL whole (a failure
  // after its frames were written), and the next open would find the
  // transaction: its files stay, for that open's sweep to keep or remove.
  written_.clear();
  if (sqlite3_get_autocommit(store_.db_) == 0) store_.exec("ROLLBACK");
  return false;
}

}  // namespace impactsim::server
