#include "remote.hpp"


#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <ctime>
#include <deque>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <random>
#include <sstream>
#include <thread>

#include "batch.hpp"
#include "ci.hpp"
#include "exit_codes.hpp"
#include "local_commands.hpp"
#include "monte_carlo.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "grpc/health/v1/health.grpc.pb.h"
#include "impactsim/v1/service.grpc.pb.h"
#include "report.hpp"
#include "text_out.hpp"

#include "remote_jobs.hpp"

namespace impactsim::client {

std::chrono::milliseconds sweep_poll_interval(std::chrono::steady_clock::duration elapsed, int finished,
                                              int total) {
  using std::chrono::milliseconds;
  const double waited = std::chrono::duration<double, std::milli>(elapsed).count();
  if (finished <= 0) return milliseconds(static_cast<long>(std::clamp(waited / 4.0, 2.0, 50.0)));
  const double left = waited * static_cast<double>(total - finished) / finished;
  return milliseconds(static_cast<long>(std::clamp(left / 4.0, 5.0, 100.0)));
}

namespace {

// Submits the points as a sweep, follows it, and prints the table.
int remote_batch(const Connection& c, const BatchOptions& o, std::vector<std::string> names,
                 const std::vector<v1::SweepAxis>& axes, std::ostream& out, std::ostream& err) {
  v1::Scenario scenario;
  if (!load(o.file, o.overrides, scenario, err)) return kExitInvalidInput;
  if (!batch_expectations_fit(o, scenario, err)) return kExitInvalidInput;
  // The note --local prints when an axis sets the preset.
  std::vector<BatchPoint> axis_values;
  for (const v1::SweepAxis& a : axes)
    for (const std::string& v : a.values()) axis_values.push_back({{v}, {a.path() + "=" + v}});
  note_preset_overrides(scenario, axis_values, err);
  Client client(c);
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = scenario;
  *req.mutable_axes() = {axes.begin(), axes.end()};
  if (o.random > 0) {
    // The server draws the trials (the same code, the same seed: the same
    // trials as --local); the sweep's axis paths name the values drawn.
    if (o.random > std::numeric_limits<std::int32_t>::max()) {
      err << "error: --random must be at most " << std::numeric_limits<std::int32_t>::max() << "\n";
      return kExitInvalidInput;
    }
    req.mutable_random()->set_trials(static_cast<std::int32_t>(o.random));
    req.mutable_random()->set_seed(o.seed);
    for (const std::string& p : o.perturb) req.mutable_random()->add_perturb(p);
  }
  req.set_idempotency_key(random_key());
  v1::Sweep sweep;
  grpc::Status st = client.call(&v1::Simulation::Stub::SubmitSweep, req, &sweep);
  if (!st.ok()) {
    const int code = report(st, c, err, client.draining());
    // A server refuses a sweep with an invalid point whole (it checks every
    // point before it queues any): --junit still gets its report, one
    // error saying why, as a malformed ci suite's does.
    if (code != kExitInvalidInput || o.junit_path.empty()) return code;
    NamedRun refused{"sweep " + o.file, false, "refused by the server: " + st.error_message(), v1::Summary(), 0};
    return finish_expectations({}, {refused}, VerdictOptions{"impactctl", o.junit_path, o.strict, nullptr}, code,
                               err);
  }
  const bool tty = isatty(STDERR_FILENO);
  if (names.empty()) names.assign(sweep.axis_paths().begin(), sweep.axis_paths().end());
  const int total = sweep.rows_size();
  // The finished jobs, a page of rows per GetSweep, read while the sweep
  // runs: each poll takes the finished rows from `from` on, up to the first
  // unfinished one, so that at the end only the last page is left. A row
  // without its job (evicted by the server's retention) is asked for by
  // GetJob, which says what became of it.
  std::vector<BatchRow> rows;
  rows.reserve(static_cast<std::size_t>(total));
  auto take = [&](const v1::Job& job) {
    BatchRow row;
    const v1::SweepRow& r = sweep.rows(static_cast<int>(rows.size()));
    row.labels.assign(r.values().begin(), r.values().end());
    row.valid = true;
    row.summary = summary_of(job);
    rows.push_back(std::move(row));
  };
  auto get_job = [&](const std::string& id, v1::Job& job) {
    v1::GetJobRequest one;
    one.set_job_id(id);
    return client.call(&v1::Simulation::Stub::GetJob, one, &job);
  };
  // A row's job that GetJob does not find: the server's retention deleted it
  // before this client read it (a retention tighter than the sweep). Its
  // summary is gone with it; the row alone is not what --local prints.
  auto report_row = [&](const grpc::Status& failed, int row) -> int {
    if (failed.error_code() != grpc::StatusCode::NOT_FOUND) return report(failed, c, err, client.draining());
    const v1::SweepRow& r = sweep.rows(row);
    std::string labels;
    for (int l = 0; l < r.values_size() && l < static_cast<int>(names.size()); ++l)
      labels += (l ? ", " : "") + names[static_cast<std::size_t>(l)] + "=" + r.values(l);
    err << "error: sweep " << sweep.sweep_id() << ", row " << row << " (" << labels << "): its job "
        << r.job_id() << " was deleted by the server's retention before it was read (the server's "
        << "--retain-jobs, --retain-bytes or --retain-seconds is tighter than this sweep); " << rows.size()
        << " of " << total << " rows were read\n";
    return kExitJobFailed;
  };
  // Polled often while the sweep is short of its end, at most every 100 ms:
  // the wait is a quarter of what the rate so far says is left.
  const auto started = std::chrono::steady_clock::now();
  // What the server's pages hold: the page's rows alone (page_rows_only),
  // every row of the sweep (a server older than page_rows_only: its pages
  // are read once the sweep is done, as each copies the whole sweep; until
  // then progress-only polls), or nothing (older than include_jobs: every
  // row by GetJob, at the end).
  enum class Pages { rows_alone, every_row, none };
  Pages pages = Pages::rows_alone;
  bool stalled = false;  // the last page took no row: wait before the next
  for (int from = 0; from < total;) {
    if (sweep.finished() < total || stalled) {
      if (tty) {
        char buf[96];
        std::snprintf(buf, sizeof buf, "\rsweep %s: %d/%d jobs done", sweep.sweep_id().c_str(),
                      sweep.finished(), total);
        err << buf << std::flush;
      }
      std::this_thread::sleep_for(
          sweep_poll_interval(std::chrono::steady_clock::now() - started, sweep.finished(), total));
    }
    const bool read_rows = pages == Pages::rows_alone || (pages == Pages::every_row && sweep.finished() >= total);
    v1::GetSweepRequest get;
    get.set_sweep_id(sweep.sweep_id());
    if (read_rows) {
      get.set_include_jobs(true);
      get.set_jobs_from(from);
      get.set_page_rows_only(true);
    } else {
      get.set_progress_only(true);
    }
    v1::Sweep page;
    st = client.call(&v1::Simulation::Stub::GetSweep, get, &page);
    if (!st.ok()) return report(st, c, err, client.draining());
    sweep.set_finished(page.finished());
    stalled = false;
    if (!read_rows) {
      if (pages != Pages::none || page.finished() < total) continue;
      for (; from < total; ++from) {
        v1::Job job;
        st = get_job(sweep.rows(from).job_id(), job);
        if (!st.ok()) return report_row(st, from);
        take(job);
      }
      break;
    }
    // The page's rows are rows(i − rows_from).
    const int base = page.rows_from();
    const int end = page.jobs_end();
    if (!(end > from && end <= total && base <= from && end - base <= page.rows_size())) {
      pages = Pages::none;
      continue;
    }
    if (page.rows_size() > end - base) pages = Pages::every_row;
    const int first = from;
    for (; from < end; ++from) {
      const v1::SweepRow& r = page.rows(from - base);
      if (!terminal(r.state())) break;  // the next poll reads from here
      if (r.has_job()) {
        take(r.job());
        continue;
      }
      v1::Job job;
      st = get_job(r.job_id(), job);
      if (!st.ok()) return report_row(st, from);
      take(job);
    }
    stalled = from == first;
  }
  if (tty) err << "\n";
  return finish_batch(o, names, rows, out, err);
}

}  // namespace

namespace {

// "ipv4:h1:p1,h2:p2" or "h1:p1,h2:p2": several servers, a channel per
// distinct address. Anything else (one address, dns:///...) is one target.
std::vector<std::string> server_list(const std::string& target) {
  std::string list = target;
  if (list.rfind("ipv4:", 0) == 0) list = list.substr(5);
  if (list.find(',') == std::string::npos || list.find("://") != std::string::npos) return {target};
  return schema::split(list, ',');
}

// A sweep spread over several servers by the client: each point is a job on
// one server (round robin over the live ones); a server that stops
// answering has its unfinished jobs resubmitted to the others.
int distributed_sweep(const Connection& c, const std::vector<std::string>& servers,
                      const BatchOptions& o, std::vector<std::string> names,
                      std::vector<BatchPoint> points, std::ostream& out, std::ostream& err) {
  v1::Scenario base;
  if (!load(o.file, o.overrides, base, err)) return kExitInvalidInput;
  if (!batch_expectations_fit(o, base, err)) return kExitInvalidInput;
  note_preset_overrides(base, points, err);
  if (o.random > 0) {
    // Monte Carlo: the trials are drawn here, as --local draws them, and
    // each is the scenario with --set of the values drawn.
    schema::TrialPlan plan;
    if (!plan_trials(base, o.random, o.seed, o.perturb, plan, err)) return kExitInvalidInput;
    base = std::move(plan.canonical);
    names = std::move(plan.label_names);
    points = std::move(plan.points);
  }
  std::vector<Connection> conns(servers.size(), c);
  std::vector<std::unique_ptr<Client>> clients;
  for (std::size_t s = 0; s < servers.size(); ++s) {
    conns[s].server = servers[s];
    conns[s].retries = 1;  // a dead server is given up quickly; its jobs move on
    clients.push_back(std::make_unique<Client>(conns[s]));
  }
  std::vector<bool> alive(servers.size(), true);
  std::vector<int> ran(servers.size(), 0);
  struct Task {
    v1::Scenario scenario;
    int server = -1;
    std::string job_id;
    bool done = false;
  };
  std::vector<Task> tasks(points.size());
  std::vector<BatchRow> rows(points.size());
  std::size_t next_server = 0;
  const std::string key_prefix = random_key();
  auto place = [&](std::size_t i) {
    for (std::size_t attempt = 0; attempt < servers.size(); ++attempt) {
      const std::size_t s = next_server++ % servers.size();
      if (!alive[s]) continue;
      v1::SubmitScenarioRequest req;
      *req.mutable_scenario() = tasks[i].scenario;
      req.set_idempotency_key(key_prefix + "/" + std::to_string(i) + "@" + std::to_string(s));
      v1::Job job;
      const grpc::Status st = clients[s]->call(&v1::Simulation::Stub::SubmitScenario, req, &job);
      if (st.ok()) {
        tasks[i].server = static_cast<int>(s);
        tasks[i].job_id = job.job_id();
        return true;
      }
      if (st.error_code() == grpc::StatusCode::UNAVAILABLE ||
          st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
        alive[s] = false;
        continue;
      }
      rows[i].error = st.error_message();
      tasks[i].done = true;
      return true;
    }
    return false;
  };
  for (std::size_t i = 0; i < points.size(); ++i) {
    rows[i].labels = points[i].labels;
    tasks[i].scenario = base;
    std::vector<schema::Issue> issues;
    for (const std::string& a : points[i].assignments)
      for (auto& issue : schema::apply_assignment(tasks[i].scenario, a)) issues.push_back(issue);
    if (!issues.empty()) {
      rows[i].error = schema::format_issues(issues);
      tasks[i].done = true;
      continue;
    }
    if (!place(i)) {
      err << "error: none of the servers " << c.server << " answers\n";
      return kExitUnreachable;
    }
  }
  const bool tty = isatty(STDERR_FILENO);
  std::size_t finished = 0;
  while (finished < tasks.size()) {
    finished = 0;
    for (std::size_t i = 0; i < tasks.size(); ++i) {
      Task& t = tasks[i];
      if (t.done) {
        ++finished;
        continue;
      }
      const std::size_t s = static_cast<std::size_t>(t.server);
      v1::GetJobRequest get;
      get.set_job_id(t.job_id);
      v1::Job job;
      const grpc::Status st = alive[s] ? clients[s]->call(&v1::Simulation::Stub::GetJob, get, &job)
                                       : grpc::Status(grpc::StatusCode::UNAVAILABLE, "given up");
      const bool server_gone = !st.ok() && (st.error_code() == grpc::StatusCode::UNAVAILABLE ||
                                            st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED);
      // A draining server cancels its queued jobs: they belong elsewhere.
      const bool shut_down = st.ok() && job.state() == v1::JOB_STATE_CANCELLED && job.cancelled_by_shutdown();
      if (!st.ok() && !server_gone) {
        t.done = true;
        rows[i].error = st.error_message();
        ++finished;
        continue;
      }
      if (server_gone || shut_down) {
        if (server_gone) alive[s] = false;
        if (!place(i)) {
          err << "error: every server of " << c.server << " stopped answering\n";
          return kExitUnreachable;
        }
        continue;
      }
      if (job.state() >= v1::JOB_STATE_SUCCEEDED) {
        t.done = true;
        rows[i].valid = true;
        rows[i].summary = summary_of(job);
        ++ran[s];
        ++finished;
      }
    }
    if (tty) {
      char buf[96];
      std::snprintf(buf, sizeof buf, "\rsweep over %zu servers: %zu/%zu jobs done", servers.size(), finished,
                    tasks.size());
      err << buf << std::flush;
    }
    if (finished < tasks.size()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (tty) err << "\n";
  err << "jobs per server:";
  for (std::size_t s = 0; s < servers.size(); ++s)
    err << " " << servers[s] << "=" << ran[s] << (alive[s] ? "" : " (stopped answering)");
  err << "\n";
  return finish_batch(o, names, rows, out, err);
}

}  // namespace

int run_remote_sweep(const Connection& c, const BatchOptions& o, std::ostream& out, std::ostream& err) {
  if (!sweep_mode_ok(o, err)) return kExitInvalidInput;
  std::vector<Axis> parsed;
  if (!parse_axes(o.axes, parsed, err)) return kExitInvalidInput;
  const std::vector<std::string> servers = server_list(c.server);
  if (o.random > 0) {
    if (servers.size() > 1) return distributed_sweep(c, servers, o, {}, {}, out, err);
    return remote_batch(c, o, {}, {}, out, err);
  }
  if (servers.size() > 1) {
    std::vector<std::string> names;
    for (const Axis& a : parsed) names.push_back(a.path);
    return distributed_sweep(c, servers, o, names, grid(parsed), out, err);
  }
  std::vector<v1::SweepAxis> axes;
  std::vector<std::string> names;
  for (const Axis& axis : parsed) {
    v1::SweepAxis a;
    a.set_path(axis.path);
    for (const std::string& v : axis.values) a.add_values(v);
    names.push_back(axis.path);
    axes.push_back(std::move(a));
  }
  return remote_batch(c, o, names, axes, out, err);
}

int run_remote_compare(const Connection& c, const BatchOptions& o, std::ostream& out, std::ostream& err) {
  // Each variant is a set of overrides: one job per variant, submitted as a
  // one-axis sweep would not fit (the overrides differ in their paths).
  v1::Scenario base;
  if (!load(o.file, o.overrides, base, err)) return kExitInvalidInput;
  if (!batch_expectations_fit(o, base, err)) return kExitInvalidInput;
  Client client(c);
  std::vector<BatchRow> rows;
  std::vector<std::string> ids;
  const std::vector<BatchPoint> points = variants(o.variants);
  note_preset_overrides(base, points, err);
  for (const BatchPoint& p : points) {
    BatchRow row;
    row.labels = p.labels;
    v1::Scenario s = base;
    std::vector<schema::Issue> issues;
    for (const std::string& a : p.assignments)
      for (auto& i : schema::apply_assignment(s, a)) issues.push_back(i);
    v1::Job job;
    int code = 0;
    if (!issues.empty()) {
      row.error = schema::format_issues(issues);
    } else if (std::ostringstream why; !submit(client, s, "", job, why, code)) {
      err << why.str();
      if (code != kExitInvalidInput) return code;
      // The server's reason, as --local's row has its own (review: the
      // JUnit message said only "rejected by the server").
      std::string reason = why.str();
      if (reason.rfind("error: ", 0) == 0) reason.erase(0, 7);
      while (!reason.empty() && reason.back() == '\n') reason.pop_back();
      row.error = "rejected by the server: " + reason;
    } else {
      row.valid = true;
    }
    ids.push_back(job.job_id());
    rows.push_back(std::move(row));
  }
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (!rows[i].valid) continue;
    v1::Job job;
    int code = 0;
    if (!watch(client, ids[i], 0, true, job, err, code)) return code;
    rows[i].summary = summary_of(job);
  }
  return finish_batch(o, {"variant"}, rows, out, err);
}

}  // namespace impactsim::client
