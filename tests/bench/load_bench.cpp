// Load generator for impactsim-server (a benchmark, not a test): N
// concurrent clients each submit a scenario, wait for it and fetch its
// result (GetResult waiting for the end, as impactctl run does; --flow
// watch: WatchJob to the end, then GetResult); reports jobs/s and
// submit→result latency p50/p99.
//   build/tests/load_bench --clients 8 --jobs 400            (spawns a server)
//   build/tests/load_bench --server 127.0.0.1:50051 --clients 8 --jobs 400
// --samples none stores only every 1000th sample (the summary-only case).
// --store postgresql runs the spawned server on a PostgreSQL of its own
// (Debian's, started on 127.0.0.1 with fsync on) instead of SQLite;
// --replicas N spawns N servers on that one database, client c talking to
// replica c mod N (every replica claims from the shared queue).
//
// The reliability run (scripts/load-test.sh) adds --verify: job i runs one
// of the four presets from a start pose perturbed by i, and every result is
// compared with the same scenario run in-process (summary bit for bit, row
// count, last row); --watch attaches an `impactctl watch --all` subscriber
// over DDS that must see every job end; the spawned server's RSS is read
// from /proc after a warm-up and at the end. Any lost job, mismatch or
// missed end exits 1.
#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>

#include <google/protobuf/util/message_differencer.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/v1/service.grpc.pb.h"
#include "bench/bench_support.hpp"
#include "support/postgres.hpp"
#include "support/server_process.hpp"

using namespace impactsim;
using Clock = std::chrono::steady_clock;

namespace {

// Resident set size of a process, KiB (0 if unknown).
long rss_kib(pid_t pid) { return bench::status_kib(pid, "VmRSS:"); }

const core::Preset kPresets[] = {core::Preset::min_norm, core::Preset::baseline, core::Preset::proposed,
                                 core::Preset::robust};

// Job i of a --verify run: a preset and a start pose of its own.
core::Scenario varied(int i, int sample_every) {
  core::Scenario s = core::paper_scenario(kPresets[i % 4]);
  s.theta0[2] += (i / 4) * 1e-9;  // rad: every job differs, all reach the wall
  s.simulation.sample_every = sample_every;
  s.name = "load-" + std::to_string(i);
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"impactsim-server load generator"};
  std::string server, samples = "full";
  int clients = 8, jobs = 400, workers = 0;
  app.add_option("--server", server, "Address of a running server (default: spawn one on loopback)");
  app.add_option("--clients", clients, "Concurrent clients")->capture_default_str();
  app.add_option("--jobs", jobs, "Jobs in all (bounded: the run stops by itself)")
      ->check(CLI::Range(1, 100000))->capture_default_str();
  app.add_option("--samples", samples, "full: every sample stored and fetched; none: every 1000th")
      ->check(CLI::IsMember({"full", "none"}))->capture_default_str();
  app.add_option("--workers", workers, "Spawned server's --workers (0: its default)")->capture_default_str();
  std::string flow = "wait";
  app.add_option("--flow", flow,
                 "wait: SubmitScenario, then GetResult waiting for the end (what impactctl run does); "
                 "watch: SubmitScenario, WatchJob to the end, then GetResult")
      ->check(CLI::IsMember({"wait", "watch"}))->capture_default_str();
  int warm_jobs = 0;
  app.add_option("--warm-jobs", warm_jobs,
                 "Jobs run one at a time before the timed run, neither timed nor counted (a server in its steady "
                 "state: its memory and store grown)")
      ->check(CLI::Range(0, 100000))->capture_default_str();
  bool verify = false, watch = false;
  int sample_every = 1, domain = 77;
  app.add_flag("--verify", verify, "Vary the scenario per job and compare every result with an in-process run");
  app.add_option("--sample-every", sample_every, "With --verify: store every k-th sample")->capture_default_str();
  app.add_flag("--watch", watch, "Attach an `impactctl watch --all` DDS subscriber that must see every job end");
  app.add_option("--dds-domain", domain, "DDS domain of the spawned server and the subscriber")->capture_default_str();
  std::string store_backend = "sqlite";
  app.add_option("--store", store_backend, "Spawned server's store: sqlite (a file) or postgresql (a local PostgreSQL, fsync on)")
      ->check(CLI::IsMember({"sqlite", "postgresql"}))->capture_default_str();
  int replicas = 1;
  app.add_option("--replicas", replicas, "With --store postgresql: spawned servers on the one database")
      ->check(CLI::Range(1, 8))->capture_default_str();
  std::vector<std::string> server_args;
  app.add_option("--server-arg", server_args, "Extra argument for the spawned server (repeatable)");
  double max_growth = 0;
  app.add_option("--max-rss-growth", max_growth,
                 "Fail if the spawned server's RSS grows by more than this many KiB per job after the "
                 "warm-up (0: report only)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (replicas > 1 && (store_backend != "postgresql" || !server.empty())) {
    std::fprintf(stderr, "load_bench: --replicas needs --store postgresql and the spawned servers (no --server)\n");
    return 2;
  }
  if (watch && warm_jobs > 0) {
    std::fprintf(stderr, "load_bench: --watch counts every job's end: no --warm-jobs with it\n");
    return 2;
  }
  if (watch && !server.empty()) {
    std::fprintf(stderr, "load_bench: --watch needs the spawned server (no --server)\n");
    return 2;
  }

  std::unique_ptr<testing::ServerProcess> spawned;
  std::string dir;
  std::unique_ptr<testing::PostgresServer> pg;
  if (server.empty() && store_backend == "postgresql") {
    std::string error;
    pg = testing::PostgresServer::start(error, /*durable=*/true);
    if (!pg) {
      std::fprintf(stderr, "load_bench: PostgreSQL did not start: %s\n", error.c_str());
      return 1;
    }
    server_args.insert(server_args.end(), {"--store", pg->fresh_database()});
  }
  if (server.empty()) {
    dir = testing::make_temp_dir("impactsim-load-");
    spawned = std::make_unique<testing::ServerProcess>(
        IMPACTSIM_SERVER_PATH, dir,
        [&] {
          std::vector<std::string> a{"--workers", std::to_string(workers), "--queue-capacity", "100000",
                                     "--log-level", "warn", "--dds-domain", std::to_string(domain)};
          a.insert(a.end(), server_args.begin(), server_args.end());
          return a;
        }());
    if (!spawned->started()) {
      std::fprintf(stderr, "load_bench: the server did not start:\n%s", spawned->log().c_str());
      return 1;
    }
    server = spawned->address();
  }
  std::vector<std::string> addresses{server};
  std::vector<std::unique_ptr<testing::ServerProcess>> more;
  std::vector<std::string> more_dirs;
  for (int r = 1; r < replicas; ++r) {
    more_dirs.push_back(testing::make_temp_dir("impactsim-load-"));
    std::vector<std::string> a{"--workers", std::to_string(workers), "--log-level", "warn", "--no-dds"};
    a.insert(a.end(), server_args.begin(), server_args.end());
    more.push_back(std::make_unique<testing::ServerProcess>(IMPACTSIM_SERVER_PATH, more_dirs.back(), a));
    if (!more.back()->started()) {
      std::fprintf(stderr, "load_bench: replica %d did not start:\n%s", r + 1, more.back()->log().c_str());
      return 1;
    }
    addresses.push_back(more.back()->address());
  }
  core::Scenario scenario = core::paper_scenario(core::Preset::proposed);
  const bool full = samples == "full";
  if (!full) scenario.simulation.sample_every = 1000;
  const v1::Scenario proto = schema::to_proto(scenario);

  // The DDS subscriber: one line per finished job on its stdout.
  pid_t watcher = -1;
  const std::string watch_out = dir + "/watch.out", watch_err = dir + "/watch.err";
  if (watch) {
    watcher = fork();
    if (watcher == 0) {
      const std::string cmd = std::string("exec ") + IMPACTCTL_PATH + " watch --all --dds-domain " +
                              std::to_string(domain) + " --jobs " + std::to_string(jobs) +
                              " --timeout 1800 > " + watch_out + " 2> " + watch_err;
      execl("/bin/sh", "sh", "-c", cmd.c_str(), nullptr);
      _exit(127);
    }
    // Until its subscription has matched the server's writers (bounded).
    for (int i = 0; i < 3000; ++i) {
      std::ifstream in(watch_err);
      std::stringstream ss;
      ss << in.rdbuf();
      if (ss.str().find("publisher(s) matched") != std::string::npos) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
  }
  const pid_t server_pid = spawned ? spawned->pid() : -1;
  const int warmup = std::min(jobs, std::max(1, jobs / 10));
  std::atomic<int> done{0}, mismatches{0};
  std::atomic<long> rss_warm{0};
  std::mutex report_mu;

  std::vector<std::shared_ptr<grpc::Channel>> channels;
  for (const std::string& a : addresses) channels.push_back(grpc::CreateChannel(a, grpc::InsecureChannelCredentials()));
  std::atomic<int> next{0}, failures{0};
  std::vector<std::string> failed_ids;  // report_mu
  std::vector<std::vector<double>> latencies(static_cast<std::size_t>(clients));
  // Where a job's time goes, ms: the submit call; queued and running (the
  // server's own timestamps); from its end to its report (made durable,
  // then reported: the watcher's last update, or the waiting GetResult's
  // summary); the rest of the result's fetch. Wall clocks of one machine.
  enum Phase { kSubmit, kQueued, kRun, kReported, kFetch, kPhases };
  struct Ended {
    std::string id;
    v1::Job job;  // the watch's last update; read after the run when waiting
    double w0, submitted, reported, fetched;
  };
  std::vector<std::vector<Ended>> ended(static_cast<std::size_t>(clients));
  std::vector<std::vector<std::vector<double>>> phases(kPhases, std::vector<std::vector<double>>(static_cast<std::size_t>(clients)));
  auto wall_ms = [] {
    return std::chrono::duration<double, std::milli>(std::chrono::system_clock::now().time_since_epoch()).count();
  };
  auto stamp_ms = [](const google::protobuf::Timestamp& t) {
    return static_cast<double>(t.seconds()) * 1e3 + static_cast<double>(t.nanos()) * 1e-6;
  };
  // The warm-up: the same calls, one job at a time, results read and dropped.
  if (warm_jobs > 0) {
    auto stub = v1::Simulation::NewStub(channels.front());
    for (int i = 0; i < warm_jobs; ++i) {
      grpc::ClientContext sc;
      sc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
      v1::SubmitScenarioRequest req;
      *req.mutable_scenario() = proto;
      v1::Job job;
      grpc::Status st = stub->SubmitScenario(&sc, req, &job);
      if (st.ok()) {
        grpc::ClientContext rc;
        rc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
        v1::GetResultRequest rr;
        rr.set_job_id(job.job_id());
        rr.set_include_samples(true);
        rr.set_wait(true);
        auto reader = stub->GetResult(&rc, rr);
        v1::ResultChunk chunk;
        while (reader->Read(&chunk)) {
        }
        st = reader->Finish();
      }
      if (!st.ok()) {
        std::fprintf(stderr, "load_bench: warm-up job %d failed: %s\n", i, st.error_message().c_str());
        return 1;
      }
    }
  }
  const auto start = Clock::now();
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      auto stub = v1::Simulation::NewStub(channels[static_cast<std::size_t>(c) % channels.size()]);
      for (int i = next++; i < jobs; i = next++) {
        const auto t0 = Clock::now();
        const double w0 = wall_ms();
        grpc::ClientContext sc;
        sc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
        v1::SubmitScenarioRequest req;
        core::Scenario mine;
        if (verify) {
          mine = varied(i, sample_every);
          *req.mutable_scenario() = schema::to_proto(mine);
        } else {
          *req.mutable_scenario() = proto;
        }
        v1::Job job;
        if (const grpc::Status st = stub->SubmitScenario(&sc, req, &job); !st.ok()) {
          ++failures;
          std::lock_guard<std::mutex> lock(report_mu);
          std::fprintf(stderr, "load_bench: submit failed: %s\n", st.error_message().c_str());
          continue;
        }
        const double w_submitted = wall_ms();
        v1::JobUpdate u;
        if (flow == "watch") {
          grpc::ClientContext wc;
          wc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
          v1::WatchJobRequest wr;
          wr.set_job_id(job.job_id());
          auto watch = stub->WatchJob(&wc, wr);
          v1::JobUpdate read;
          while (watch->Read(&read)) u = read;  // the last update (a failed Read may clear its message)
          if (const grpc::Status st = watch->Finish(); !st.ok() || u.job().state() != v1::JOB_STATE_SUCCEEDED) {
            ++failures;
            std::lock_guard<std::mutex> lock(report_mu);
            failed_ids.push_back(job.job_id());
            std::fprintf(stderr, "load_bench: job %s: watch ended %s, state %d: %s\n", job.job_id().c_str(),
                         st.ok() ? "ok" : st.error_message().c_str(), u.job().state(), u.job().error().c_str());
            continue;
          }
        }
        double w_reported = wall_ms();  // the watch's end, or (waiting) the summary's arrival
        grpc::ClientContext rc;
        rc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
        v1::GetResultRequest rr;
        rr.set_job_id(job.job_id());
        rr.set_include_samples(true);
        rr.set_wait(flow == "wait");
        auto reader = stub->GetResult(&rc, rr);
        v1::ResultChunk chunk;
        int got = 0;
        v1::Result remote;
        v1::EndReason end_reason = v1::END_REASON_UNSPECIFIED;
        while (reader->Read(&chunk)) {
          if (chunk.has_summary()) {
            if (flow == "wait") w_reported = wall_ms();
            end_reason = chunk.summary().end_reason();
          }
          if (chunk.has_samples()) got += schema::rows(chunk.samples());
          if (verify && chunk.has_summary()) *remote.mutable_summary() = chunk.summary();
          if (verify && chunk.has_samples()) schema::append_samples(chunk.samples(), remote);
        }
        if (const grpc::Status st = reader->Finish();
            !st.ok() || got == 0 || end_reason == v1::END_REASON_FAILED || end_reason == v1::END_REASON_CANCELLED) {
          ++failures;
          std::lock_guard<std::mutex> lock(report_mu);
          failed_ids.push_back(job.job_id());
          std::fprintf(stderr, "load_bench: job %s: result %s, %d rows, end reason %d\n", job.job_id().c_str(),
                       st.ok() ? "ok" : st.error_message().c_str(), got, end_reason);
          continue;
        }
        if (verify) {
          // The same scenario in-process: the summary bit for bit, every row there, the last row equal.
          const core::Result local = core::simulate(mine);
          v1::Result expected;
          schema::to_proto(local, mine.name, expected, true);
          std::string why;
          google::protobuf::util::MessageDifferencer diff;
          diff.ReportDifferencesToString(&why);
          const bool same = diff.Compare(expected.summary(), remote.summary()) &&
                            expected.samples_size() == remote.samples_size() && remote.samples_size() > 0 &&
                            google::protobuf::util::MessageDifferencer::Equals(
                                expected.samples(expected.samples_size() - 1),
                                remote.samples(remote.samples_size() - 1));
          if (!same) {
            ++mismatches;
            std::lock_guard<std::mutex> lock(report_mu);
            std::fprintf(stderr, "load_bench: job %s (%d) differs from its in-process run: %s rows %d vs %d\n",
                         job.job_id().c_str(), i, why.c_str(), remote.samples_size(), expected.samples_size());
          }
        }
        if (++done == warmup && server_pid > 0) rss_warm = rss_kib(server_pid);
        latencies[static_cast<std::size_t>(c)].push_back(
            std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        ended[static_cast<std::size_t>(c)].push_back({job.job_id(), u.job(), w0, w_submitted, w_reported, wall_ms()});
      }
    });
  }
  for (auto& t : threads) t.join();
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  // The phases from the server's timestamps: a waiting flow's jobs are
  // read (GetJob) after the timed run, so that the reads cost it nothing.
  std::size_t late_failures = 0;  // timed as done, then not SUCCEEDED by GetJob
  {
    auto stub = v1::Simulation::NewStub(channels.front());
    for (std::size_t ci = 0; ci < ended.size(); ++ci) {
      for (Ended& e : ended[ci]) {
        if (e.job.job_id().empty()) {
          grpc::ClientContext gc;
          gc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
          v1::GetJobRequest gr;
          gr.set_job_id(e.id);
          if (const grpc::Status st = stub->GetJob(&gc, gr, &e.job); !st.ok() || e.job.state() != v1::JOB_STATE_SUCCEEDED) {
            ++failures;
            ++late_failures;
            failed_ids.push_back(e.id);
            std::fprintf(stderr, "load_bench: job %s: GetJob %s, state %d\n", e.id.c_str(),
                         st.ok() ? "ok" : st.error_message().c_str(), e.job.state());
            continue;
          }
        }
        const v1::Job& end = e.job;
        phases[kSubmit][ci].push_back(e.submitted - e.w0);
        phases[kQueued][ci].push_back(stamp_ms(end.started_at()) - stamp_ms(end.submitted_at()));
        phases[kRun][ci].push_back(stamp_ms(end.finished_at()) - stamp_ms(end.started_at()));
        phases[kReported][ci].push_back(e.reported - stamp_ms(end.finished_at()));
        phases[kFetch][ci].push_back(e.fetched - e.reported);
      }
    }
  }
  const bench::Latencies sorted(latencies);
  const std::vector<double>& all = sorted.all;
  auto pct = [&](double p) { return sorted.percentile(p); };
  const std::string store_label =
      !spawned ? "(not spawned)" : store_backend + (replicas > 1 ? " x" + std::to_string(replicas) + " replicas" : "");
  std::printf("load_bench: %d clients, %zu/%d jobs ok, %d failed, samples %s, store %s, %.2f s: "
              "%.1f jobs/s, submit->result p50 %.2f ms, p99 %.2f ms, flow %s%s\n",
              clients, all.size() - late_failures, jobs, failures.load(), verify ? "varied" : samples.c_str(),
              store_label.c_str(), seconds,
              static_cast<double>(all.size() - late_failures) / seconds, pct(0.50), pct(0.99), flow.c_str(),
              warm_jobs > 0 ? (", after " + std::to_string(warm_jobs) + " warm-up jobs").c_str() : "");
  {
    const char* names[kPhases] = {"submit", "queued", "run", "end->reported", "fetch"};
    std::printf("load_bench: p50 per phase, ms:");
    for (int ph = 0; ph < kPhases; ++ph) std::printf(" %s %.2f", names[ph], bench::Latencies(phases[ph]).percentile(0.5));
    std::printf("\n");
  }
  bool ok = failures.load() == 0 && mismatches.load() == 0;
  if (verify)
    std::printf("load_bench: %d of %d results equal to their in-process runs (%d differ)\n",
                static_cast<int>(all.size()) - mismatches.load(), jobs, mismatches.load());
  if (server_pid > 0) {
    const long end = rss_kib(server_pid);
    std::printf("load_bench: server RSS %.1f MiB after %d jobs (warm-up), %.1f MiB after %d: "
                "%+.2f KiB per job after the warm-up\n",
                rss_warm / 1024.0, warmup, end / 1024.0, jobs,
                jobs > warmup ? static_cast<double>(end - rss_warm) / (jobs - warmup) : 0.0);
    const double growth = jobs > warmup ? static_cast<double>(end - rss_warm) / (jobs - warmup) : 0.0;
    if (max_growth > 0 && growth > max_growth) {
      std::printf("load_bench: RSS growth %.2f KiB per job is over --max-rss-growth %.2f\n", growth, max_growth);
      ok = false;
    }
  }
  if (watcher > 0) {
    // The subscriber exits by itself once it has seen --jobs ends (bounded wait).
    int status = 0;
    bool exited = false;
    for (int i = 0; i < 6000 && !exited; ++i) {
      exited = waitpid(watcher, &status, WNOHANG) == watcher;
      if (!exited) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (!exited) {
      kill(watcher, SIGKILL);
      waitpid(watcher, &status, 0);
    }
    std::ifstream in(watch_out);
    std::string line;
    int ends = 0, succeeded = 0;
    while (std::getline(in, line)) {
      ++ends;
      if (line.find(" succeeded") != std::string::npos) ++succeeded;
    }
    std::printf("load_bench: DDS subscriber saw %d job ends (%d succeeded) of %d, exit %d\n", ends, succeeded,
                jobs, exited && WIFEXITED(status) ? WEXITSTATUS(status) : -1);
    ok = ok && succeeded == jobs;
  }
  if (failures.load() > 0) {
    // What the spawned servers said, for the failed jobs.
    std::vector<const testing::ServerProcess*> all_servers;
    if (spawned) all_servers.push_back(spawned.get());
    for (const auto& m : more) all_servers.push_back(m.get());
    for (std::size_t r = 0; r < all_servers.size(); ++r) {
      std::istringstream log(all_servers[r]->log());
      for (std::string line; std::getline(log, line);)
        if (line.find("error") != std::string::npos || line.find("warning") != std::string::npos ||
            std::any_of(failed_ids.begin(), failed_ids.end(),
                        [&](const std::string& id) { return line.find(id) != std::string::npos; }))
          std::fprintf(stderr, "load_bench: server %zu: %s\n", r + 1, line.c_str());
    }
  }
  more.clear();
  spawned.reset();
  for (const std::string& d : more_dirs) std::filesystem::remove_all(d);
  if (!dir.empty()) std::filesystem::remove_all(dir);
  return ok ? 0 : 1;
}
