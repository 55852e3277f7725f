// Hostile-load benchmark for impactsim-server (a benchmark, not a test):
// ordinary clients run paper jobs (submit, watch, fetch the result) alone,
// then beside a hostile mix, then alone again, against one spawned server,
// in the same run:
//   - big-wall validations: ValidateScenario with 300,000 empty walls (600 kB);
//   - oversized sweeps: SubmitSweep of 10,000 points against a queue of 1000;
//   - slow readers: GetResult streams on an 11 MB result, each reading one
//     chunk and then nothing;
//   - paced jobs: two jobs at realtime_factor 0.001 (they would take 40 min).
// The hostile requests come at a bounded rate (--hostile-rate per client and
// second): the point is what each costs the server in memory and workers,
// not a CPU flood from the same two cores. Reports the ordinary jobs/s and
// p99 with and without the mix, their ratio, and the server's peak RSS
// (VmHWM); exits 1 if the ratio is under --min-ratio or the peak over
// --rss-budget-mib.
//   build/tests/hostile_bench --clients 8 --jobs 400
#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <thread>

#include "impactsim/core/paper_scenario.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/v1/service.grpc.pb.h"
#include "bench/bench_support.hpp"
#include "support/server_process.hpp"

using namespace impactsim;
using Clock = std::chrono::steady_clock;
using bench::status_kib;

namespace {

std::chrono::system_clock::time_point in(int seconds) {
  return std::chrono::system_clock::now() + std::chrono::seconds(seconds);
}

struct Phase {
  double jobs_per_second = 0, p50_ms = 0, p99_ms = 0;
  int failures = 0;
};

// `clients` threads share `jobs` ordinary jobs: submit, watch to the end, fetch the result.
Phase ordinary(const std::shared_ptr<grpc::Channel>& channel, int clients, int jobs, const v1::Scenario& scenario) {
  std::atomic<int> next{0}, failures{0};
  std::vector<std::vector<double>> latencies(static_cast<std::size_t>(clients));
  const auto start = Clock::now();
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c)
    threads.emplace_back([&, c] {
      auto stub = v1::Simulation::NewStub(channel);
      for (int i = next++; i < jobs; i = next++) {
        const auto t0 = Clock::now();
        grpc::ClientContext sc;
        sc.set_deadline(in(300));
        v1::SubmitScenarioRequest req;
        *req.mutable_scenario() = scenario;
        v1::Job job;
        if (!stub->SubmitScenario(&sc, req, &job).ok()) {
          ++failures;
          continue;
        }
        grpc::ClientContext wc;
        wc.set_deadline(in(300));
        v1::WatchJobRequest wr;
        wr.set_job_id(job.job_id());
        auto watch = stub->WatchJob(&wc, wr);
        v1::JobUpdate u;
        while (watch->Read(&u)) {
        }
        grpc::ClientContext rc;
        rc.set_deadline(in(300));
        v1::GetResultRequest rr;
        rr.set_job_id(job.job_id());
        rr.set_include_samples(true);
        auto reader = stub->GetResult(&rc, rr);
        v1::ResultChunk chunk;
        while (reader->Read(&chunk)) {
        }
        if (!watch->Finish().ok() || u.job().state() != v1::JOB_STATE_SUCCEEDED || !reader->Finish().ok()) {
          ++failures;
          continue;
        }
        latencies[static_cast<std::size_t>(c)].push_back(
            std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      }
    });
  for (auto& t : threads) t.join();
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  const bench::Latencies sorted(latencies);
  const std::vector<double>& all = sorted.all;
  auto pct = [&](double p) { return sorted.percentile(p); };
  return {static_cast<double>(all.size()) / seconds, pct(0.5), pct(0.99), failures.load()};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"impactsim-server hostile-load benchmark"};
  int clients = 8, jobs = 400, workers = 4, slow_readers = 8;
  double rate = 5, min_ratio = 0.8, budget_mib = 512, cache_mib = 64;
  app.add_option("--clients", clients, "Ordinary clients")->capture_default_str();
  app.add_option("--jobs", jobs, "Ordinary jobs per phase")->capture_default_str();
  app.add_option("--workers", workers, "Server workers (paced jobs may hold one: --max-paced-workers 1)")
      ->capture_default_str();
  app.add_option("--slow-readers", slow_readers, "GetResult streams that stall after one chunk")->capture_default_str();
  app.add_option("--hostile-rate", rate, "Requests per second of each big-wall and sweep client")->capture_default_str();
  app.add_option("--result-cache-mib", cache_mib, "Server --result-cache-bytes, MiB")->capture_default_str();
  app.add_option("--rss-budget-mib", budget_mib, "Fail if the server's peak RSS is over this")->capture_default_str();
  app.add_option("--min-ratio", min_ratio, "Fail if hostile/alone throughput is under this")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  const std::string dir = testing::make_temp_dir("impactsim-hostile-");
  testing::ServerProcess server(
      IMPACTSIM_SERVER_PATH, dir,
      {"--workers", std::to_string(workers), "--max-paced-workers", "1", "--queue-capacity", "1000",
       "--result-cache-bytes", std::to_string(static_cast<long long>(cache_mib * 1048576)), "--max-duration",
       "100000", "--max-steps", "1e9", "--max-paced-seconds", "100000", "--log-level", "warn", "--dds-domain",
       "43"});
  if (!server.started()) {
    std::fprintf(stderr, "hostile_bench: the server did not start:\n%s", server.log().c_str());
    return 1;
  }
  auto channel = grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials());
  auto stub = v1::Simulation::NewStub(channel);
  core::Scenario paper = core::paper_scenario(core::Preset::proposed);
  const v1::Scenario ordinary_job = schema::to_proto(paper);

  // Warm-up, then the ordinary load alone.
  ordinary(channel, clients, std::max(1, jobs / 10), ordinary_job);
  const Phase alone = ordinary(channel, clients, jobs, ordinary_job);
  const long rss_alone = status_kib(server.pid(), "VmHWM:");

  // What the hostile mix needs: an 11 MB result (60 s at 1 kHz, no wall).
  v1::Scenario big = ordinary_job;
  big.clear_walls();
  big.mutable_controller()->set_impact_term(v1::TERM_MODE_OFF);
  big.mutable_simulation()->set_duration(60.0);
  v1::Job big_job;
  {
    grpc::ClientContext c;
    v1::SubmitScenarioRequest req;
    *req.mutable_scenario() = big;
    if (!stub->SubmitScenario(&c, req, &big_job).ok()) {
      std::fprintf(stderr, "hostile_bench: cannot submit the big job\n");
      return 1;
    }
    grpc::ClientContext w;
    v1::WatchJobRequest wr;
    wr.set_job_id(big_job.job_id());
    auto watch = stub->WatchJob(&w, wr);
    v1::JobUpdate u;
    while (watch->Read(&u)) {
    }
    watch->Finish();
  }
  v1::Scenario walls = ordinary_job;
  for (int i = 0; i < 300000; ++i) walls.add_walls();
  v1::SubmitSweepRequest sweep;
  *sweep.mutable_scenario() = ordinary_job;
  v1::SweepAxis* axis = sweep.add_axes();
  axis->set_path("controller.kappa");
  axis->set_start(1.0);
  axis->set_stop(1e4);
  axis->set_count(10000);

  std::atomic<bool> stop{false};
  std::atomic<int> hostile_refused{0}, hostile_unexpected{0};
  std::vector<std::thread> hostile;
  const auto period = std::chrono::duration<double>(1.0 / rate);
  hostile.emplace_back([&] {  // big-wall validations
    auto s = v1::Simulation::NewStub(channel);
    while (!stop) {
      grpc::ClientContext c;
      c.set_deadline(in(60));
      v1::ValidationReport report;
      const bool refused = s->ValidateScenario(&c, walls, &report).ok() && !report.valid();
      ++(refused ? hostile_refused : hostile_unexpected);
      std::this_thread::sleep_for(period);
    }
  });
  hostile.emplace_back([&] {  // oversized sweeps
    auto s = v1::Simulation::NewStub(channel);
    while (!stop) {
      grpc::ClientContext c;
      c.set_deadline(in(60));
      v1::Sweep out;
      const bool refused = s->SubmitSweep(&c, sweep, &out).error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED;
      ++(refused ? hostile_refused : hostile_unexpected);
      std::this_thread::sleep_for(period);
    }
  });
  std::vector<std::unique_ptr<grpc::ClientContext>> reader_contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::ResultChunk>>> readers;
  for (int i = 0; i < slow_readers; ++i) {  // slow readers: one chunk, then nothing
    reader_contexts.push_back(std::make_unique<grpc::ClientContext>());
    v1::GetResultRequest rr;
    rr.set_job_id(big_job.job_id());
    rr.set_include_samples(true);
    readers.push_back(stub->GetResult(reader_contexts.back().get(), rr));
    v1::ResultChunk chunk;
    readers.back()->Read(&chunk);
  }
  std::vector<std::string> paced;
  for (int i = 0; i < 2; ++i) {  // paced jobs that would hold a worker for 40 minutes
    v1::Scenario slow = ordinary_job;
    slow.mutable_stream()->set_realtime_factor(0.001);
    grpc::ClientContext c;
    v1::SubmitScenarioRequest req;
    *req.mutable_scenario() = slow;
    v1::Job job;
    if (stub->SubmitScenario(&c, req, &job).ok()) paced.push_back(job.job_id());
  }

  const Phase with_mix = ordinary(channel, clients, jobs, ordinary_job);
  const long rss_peak = status_kib(server.pid(), "VmHWM:");
  int paced_running = 0;
  for (const auto& id : paced) {
    grpc::ClientContext c;
    v1::GetJobRequest g;
    g.set_job_id(id);
    v1::Job job;
    if (stub->GetJob(&c, g, &job).ok() && job.state() == v1::JOB_STATE_RUNNING) ++paced_running;
    grpc::ClientContext cc;
    v1::CancelJobRequest cr;
    cr.set_job_id(id);
    stub->CancelJob(&cc, cr, &job);
  }
  stop = true;
  for (auto& t : hostile) t.join();
  for (auto& c : reader_contexts) c->TryCancel();
  for (auto& r : readers) r->Finish();
  // Alone again (A-B-A): the ratio is against the mean of both, so that
  // whatever drifts over the run (caches, the allocator, the machine's other
  // load) does not favour either side.
  const Phase alone_again = ordinary(channel, clients, jobs, ordinary_job);
  const double alone_mean = (alone.jobs_per_second + alone_again.jobs_per_second) / 2;
  const double ratio = alone_mean > 0 ? with_mix.jobs_per_second / alone_mean : 0;
  std::printf("hostile_bench: %d clients x %d paper jobs, %d workers (1 for paced jobs), result cache %.0f MiB\n",
              clients, jobs, workers, cache_mib);
  std::printf("hostile_bench: alone    %.1f jobs/s, p50 %.2f ms, p99 %.2f ms, %d failed\n", alone.jobs_per_second,
              alone.p50_ms, alone.p99_ms, alone.failures);
  std::printf("hostile_bench: alone    %.1f jobs/s, p50 %.2f ms, p99 %.2f ms, %d failed (again, after the mix)\n",
              alone_again.jobs_per_second, alone_again.p50_ms, alone_again.p99_ms, alone_again.failures);
  std::printf("hostile_bench: with mix %.1f jobs/s, p50 %.2f ms, p99 %.2f ms, %d failed "
              "(%d hostile requests refused as they should be, %d not; %d slow readers; %zu paced jobs, %d running)\n",
              with_mix.jobs_per_second, with_mix.p50_ms, with_mix.p99_ms, with_mix.failures, hostile_refused.load(),
              hostile_unexpected.load(), slow_readers, paced.size(), paced_running);
  std::printf("hostile_bench: throughput ratio %.2f (min %.2f); server peak RSS %.1f MiB alone, %.1f MiB in all "
              "(budget %.0f MiB)\n",
              ratio, min_ratio, rss_alone / 1024.0, rss_peak / 1024.0, budget_mib);
  server.stop(SIGTERM, std::chrono::seconds(30));
  std::filesystem::remove_all(dir);
  const bool ok = alone.failures == 0 && alone_again.failures == 0 && with_mix.failures == 0 && hostile_unexpected == 0 && ratio >= min_ratio &&
                  rss_peak / 1024.0 <= budget_mib;
  return ok ? 0 : 1;
}
