// Load generator for impactsim-server (a benchmark, not a test): N
// concurrent clients each submit the paper scenario, wait for it (WatchJob)
// and fetch its result; reports jobs/s and submit→result latency p50/p99.
//   build/tests/load_bench --clients 8 --jobs 400            (spawns a server)
//   build/tests/load_bench --server 127.0.0.1:50051 --clients 8 --jobs 400
// --samples none stores only every 1000th sample (the summary-only case).
#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <thread>

#include "impactsim/schema/convert.hpp"
#include "impactsim/v1/service.grpc.pb.h"
#include "support/server_process.hpp"

using namespace impactsim;
using Clock = std::chrono::steady_clock;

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
  CLI11_PARSE(app, argc, argv);

  std::unique_ptr<testing::ServerProcess> spawned;
  std::string dir;
  if (server.empty()) {
    dir = testing::make_temp_dir("impactsim-load-");
    spawned = std::make_unique<testing::ServerProcess>(
        IMPACTSIM_SERVER_PATH, dir,
        std::vector<std::string>{"--workers", std::to_string(workers), "--queue-capacity", "100000",
                                 "--log-level", "warn"});
    if (!spawned->started()) {
      std::fprintf(stderr, "load_bench: the server did not start:\n%s", spawned->log().c_str());
      return 1;
    }
    server = spawned->address();
  }
  core::Scenario scenario = core::paper_scenario(core::Preset::proposed);
  const bool full = samples == "full";
  if (!full) scenario.simulation.sample_every = 1000;
  const v1::Scenario proto = schema::to_proto(scenario);

  auto channel = grpc::CreateChannel(server, grpc::InsecureChannelCredentials());
  std::atomic<int> next{0}, failures{0};
  std::vector<std::vector<double>> latencies(static_cast<std::size_t>(clients));
  const auto start = Clock::now();
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      auto stub = v1::Simulation::NewStub(channel);
      for (int i = next++; i < jobs; i = next++) {
        const auto t0 = Clock::now();
        grpc::ClientContext sc;
        sc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
        v1::SubmitScenarioRequest req;
        *req.mutable_scenario() = proto;
        v1::Job job;
        if (!stub->SubmitScenario(&sc, req, &job).ok()) {
          ++failures;
          continue;
        }
        grpc::ClientContext wc;
        wc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
        v1::WatchJobRequest wr;
        wr.set_job_id(job.job_id());
        auto watch = stub->WatchJob(&wc, wr);
        v1::JobUpdate u;
        while (watch->Read(&u)) {
        }
        if (!watch->Finish().ok() || u.job().state() != v1::JOB_STATE_SUCCEEDED) {
          ++failures;
          continue;
        }
        grpc::ClientContext rc;
        rc.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
        v1::GetResultRequest rr;
        rr.set_job_id(job.job_id());
        rr.set_include_samples(true);
        auto reader = stub->GetResult(&rc, rr);
        v1::ResultChunk chunk;
        int got = 0;
        while (reader->Read(&chunk))
          if (chunk.has_samples()) got += schema::rows(chunk.samples());
        if (!reader->Finish().ok() || got == 0) {
          ++failures;
          continue;
        }
        latencies[static_cast<std::size_t>(c)].push_back(
            std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      }
    });
  }
  for (auto& t : threads) t.join();
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  std::vector<double> all;
  for (auto& l : latencies) all.insert(all.end(), l.begin(), l.end());
  std::sort(all.begin(), all.end());
  auto pct = [&](double p) {
    return all.empty() ? 0.0 : all[std::min(all.size() - 1, static_cast<std::size_t>(p * all.size()))];
  };
  std::printf("load_bench: %d clients, %zu/%d jobs ok, %d failed, samples %s, %.2f s: "
              "%.1f jobs/s, submit->result p50 %.2f ms, p99 %.2f ms\n",
              clients, all.size(), jobs, failures.load(), samples.c_str(), seconds,
              static_cast<double>(all.size()) / seconds, pct(0.50), pct(0.99));
  spawned.reset();
  if (!dir.empty()) std::filesystem::remove_all(dir);
  return failures.load() == 0 ? 0 : 1;
}
