// impactsim-server as a process: every RPC, its errors, cancellation,
// SIGKILL and restart, deadlines, tokens, health and draining. Each test
// starts its own server on an ephemeral loopback port with a fresh store;
// the OnPostgres tests on a real PostgreSQL they start.
#include <google/protobuf/util/message_differencer.h>
#include <google/protobuf/util/time_util.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sqlite3.h>
#include <sys/socket.h>
#include <unistd.h>
#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/v1/service.grpc.pb.h"
#include "support/certificates.hpp"
#include "support/postgres.hpp"
#include "support/process.hpp"
#include "support/server_process.hpp"
#include "support/temp_dir.hpp"

namespace impactsim {
namespace {

using testing::ServerProcess;
using namespace std::chrono_literals;

const std::string kServer = IMPACTSIM_SERVER_PATH;

// Long-running jobs need the limits raised; they are always cancelled.
const std::vector<std::string> kLongJobs = {"--max-duration", "100000", "--max-steps", "1e9"};

v1::Scenario paper(core::Preset preset) { return schema::to_proto(core::paper_scenario(preset)); }

// Runs for minutes unless cancelled: no wall, 20000 s, few samples.
v1::Scenario long_job() {
  core::Scenario s = core::paper_scenario(core::Preset::baseline);
  s.walls.clear();
  s.simulation.duration = 20000;
  s.simulation.sample_every = 10000;
  return schema::to_proto(s);
}

class Fixture : public ::testing::Test {
 protected:
  void start(std::vector<std::string> args = {}, long max_file_bytes = 0) {
    if (dir_.empty()) dir_ = testing::make_temp_dir();
    server_ = std::make_unique<ServerProcess>(kServer, dir_, std::move(args), max_file_bytes);
    ASSERT_TRUE(server_->started()) << server_->log();
    channel_ = grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials());
    stub_ = v1::Simulation::NewStub(channel_);
    health_ = grpc::health::v1::Health::NewStub(channel_);
  }
  void TearDown() override {
    server_.reset();
    if (!dir_.empty()) std::filesystem::remove_all(dir_);
  }

  std::unique_ptr<grpc::ClientContext> ctx(std::chrono::milliseconds deadline = 60s) {
    auto c = std::make_unique<grpc::ClientContext>();
    c->set_deadline(std::chrono::system_clock::now() + deadline);
    if (!token_.empty()) c->AddMetadata("authorization", "Bearer " + token_);
    return c;
  }

  v1::Job submit(const v1::Scenario& s, const std::string& key = "") {
    v1::SubmitScenarioRequest req;
    *req.mutable_scenario() = s;
    req.set_idempotency_key(key);
    v1::Job job;
    const grpc::Status st = stub_->SubmitScenario(ctx().get(), req, &job);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return job;
  }

  v1::Job get(const std::string& id) {
    v1::GetJobRequest req;
    req.set_job_id(id);
    v1::Job job;
    EXPECT_TRUE(stub_->GetJob(ctx().get(), req, &job).ok());
    return job;
  }

  // Polls until the job reaches `state` (bounded: 120 s).
  v1::Job wait_for(const std::string& id, v1::JobState state) {
    v1::Job job;
    for (int i = 0; i < 12000; ++i) {
      job = get(id);
      if (job.state() == state) return job;
      std::this_thread::sleep_for(10ms);
    }
    ADD_FAILURE() << "job " << id << " never reached state " << state << ", is " << job.state();
    return job;
  }

  // Polls until a running job has simulated some time: a job can be RUNNING
  // before its first control period, when there is nothing partial to keep.
  v1::Job wait_until_advanced(const std::string& id) {
    v1::Job job;
    for (int i = 0; i < 12000; ++i) {
      job = get(id);
      if (job.sim_time() > 0.0 || job.state() != v1::JOB_STATE_RUNNING) return job;
      std::this_thread::sleep_for(10ms);
    }
    ADD_FAILURE() << "job " << id << " never advanced past t = 0";
    return job;
  }

  v1::Job watch_to_end(const std::string& id, std::vector<v1::JobUpdate>* updates = nullptr) {
    auto c = ctx(120s);
    v1::WatchJobRequest req;
    req.set_job_id(id);
    auto reader = stub_->WatchJob(c.get(), req);
    v1::JobUpdate u;
    v1::Job last;
    while (reader->Read(&u)) {
      last = u.job();
      if (updates) updates->push_back(u);
    }
    EXPECT_TRUE(reader->Finish().ok());
    return last;
  }

  v1::Result result(const std::string& id, bool samples, int every = 1,
                    std::vector<std::size_t>* chunk_bytes = nullptr, bool wait = false) {
    auto c = ctx(120s);
    v1::GetResultRequest req;
    req.set_job_id(id);
    req.set_include_samples(samples);
    req.set_sample_every(every);
    req.set_wait(wait);
    auto reader = stub_->GetResult(c.get(), req);
    v1::ResultChunk chunk;
    v1::Result r;
    bool first = true;
    while (reader->Read(&chunk)) {
      if (chunk_bytes) chunk_bytes->push_back(chunk.ByteSizeLong());
      if (first) {
        EXPECT_TRUE(chunk.has_summary()) << "the summary comes first";
      }
      first = false;
      if (chunk.has_summary()) *r.mutable_summary() = chunk.summary();
      if (chunk.has_impacts()) *r.mutable_impacts() = chunk.impacts().events();
      if (chunk.has_samples()) schema::append_samples(chunk.samples(), r);
    }
    const grpc::Status st = reader->Finish();
    EXPECT_TRUE(st.ok()) << st.error_message();
    return r;
  }

  grpc::health::v1::HealthCheckResponse::ServingStatus health() {
    grpc::health::v1::HealthCheckRequest req;
    grpc::health::v1::HealthCheckResponse resp;
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + 10s);
    const grpc::Status st = health_->Check(&c, req, &resp);
    return st.ok() ? resp.status() : grpc::health::v1::HealthCheckResponse::UNKNOWN;
  }

  std::string dir_;
  std::string token_;
  std::unique_ptr<ServerProcess> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Simulation::Stub> stub_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

v1::Result in_process(const v1::Scenario& proto) {
  core::Scenario s;
  EXPECT_TRUE(schema::to_core(proto, s).empty());
  v1::Result r;
  schema::to_proto(core::simulate(s), s.name, r);
  return r;
}

// A watcher that is behind a rebounding job's 500 impacts gets each once,
// in order, a bounded number a poll, and then the job's end (review: one
// update per impact was queued for it at once).
TEST_F(Fixture, WatchJobDeliversEveryImpactOfAManyImpactJobAndEnds) {
  start({"--no-dds"});
  v1::Scenario s = paper(core::Preset::baseline);
  s.mutable_simulation()->set_on_impact(v1::ON_IMPACT_REBOUND);
  s.mutable_walls(0)->set_restitution(1.0);
  s.mutable_simulation()->set_contact_speed(1e-12);
  s.mutable_simulation()->set_duration(3.0);
  s.mutable_simulation()->set_max_impacts(500);
  const v1::Job job = submit(s);
  ASSERT_EQ(wait_for(job.job_id(), v1::JOB_STATE_SUCCEEDED).state(), v1::JOB_STATE_SUCCEEDED);
  std::vector<v1::JobUpdate> updates;
  EXPECT_EQ(watch_to_end(job.job_id(), &updates).state(), v1::JOB_STATE_SUCCEEDED);
  std::vector<double> times;
  for (const v1::JobUpdate& u : updates)
    if (u.has_impact()) times.push_back(u.impact().time());
  ASSERT_EQ(times.size(), 500u);
  for (std::size_t i = 1; i < times.size(); ++i) EXPECT_LT(times[i - 1], times[i]) << i;
  EXPECT_EQ(result(job.job_id(), false).impacts_size(), 500);
}

TEST_F(Fixture, EveryRpcHappyPathAndResultsBitIdenticalToInProcess) {
  start();
  EXPECT_EQ(health(), grpc::health::v1::HealthCheckResponse::SERVING);

  // ValidateScenario
  v1::ValidationReport report;
  ASSERT_TRUE(stub_->ValidateScenario(ctx().get(), paper(core::Preset::proposed), &report).ok());
  EXPECT_TRUE(report.valid());
  EXPECT_FALSE(report.scenario_hash().empty());

  // SubmitScenario, WatchJob, GetJob, GetResult
  const v1::Scenario scenario = paper(core::Preset::proposed);
  const v1::Job submitted = submit(scenario);
  EXPECT_EQ(submitted.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(submitted.scenario_hash(), report.scenario_hash());
  std::vector<v1::JobUpdate> updates;
  const v1::Job done = watch_to_end(submitted.job_id(), &updates);
  EXPECT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED);
  ASSERT_FALSE(updates.empty());
  bool saw_impact = false;
  for (const auto& u : updates) saw_impact = saw_impact || u.has_impact();
  EXPECT_TRUE(saw_impact) << "the impact event is streamed";
  const v1::Job fetched = get(submitted.job_id());
  EXPECT_EQ(fetched.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_TRUE(fetched.has_submitted_at() && fetched.has_started_at() && fetched.has_finished_at());
  EXPECT_DOUBLE_EQ(fetched.progress(), 1.0);

  const v1::Result remote = result(submitted.job_id(), true);
  const v1::Result local = in_process(scenario);
  EXPECT_EQ(remote.summary().SerializeAsString(), local.summary().SerializeAsString());
  ASSERT_EQ(remote.samples_size(), local.samples_size());
  for (int i = 0; i < local.samples_size(); ++i)
    ASSERT_EQ(remote.samples(i).SerializeAsString(), local.samples(i).SerializeAsString()) << i;
  EXPECT_EQ(remote.impacts_size(), 1);
  // Thinned: every 100th and the last.
  const v1::Result thin = result(submitted.job_id(), true, 100);
  EXPECT_EQ(thin.samples_size(), (local.samples_size() - 1) / 100 + 1 + ((local.samples_size() - 1) % 100 != 0));
  for (int j = 0; j < thin.samples_size(); ++j) {
    const int row = j == thin.samples_size() - 1 ? local.samples_size() - 1 : 100 * j;
    ASSERT_EQ(thin.samples(j).SerializeAsString(), local.samples(row).SerializeAsString()) << j;
  }
  EXPECT_EQ(result(submitted.job_id(), false).samples_size(), 0);

  // ListJobs
  submit(paper(core::Preset::baseline));
  v1::ListJobsRequest list;
  list.set_page_size(1);
  v1::ListJobsResponse page;
  ASSERT_TRUE(stub_->ListJobs(ctx().get(), list, &page).ok());
  ASSERT_EQ(page.jobs_size(), 1);
  EXPECT_EQ(page.jobs(0).job_id(), submitted.job_id());
  EXPECT_FALSE(page.next_page_token().empty());
  list.set_page_token(page.next_page_token());
  ASSERT_TRUE(stub_->ListJobs(ctx().get(), list, &page).ok());
  ASSERT_EQ(page.jobs_size(), 1);
  EXPECT_NE(page.jobs(0).job_id(), submitted.job_id());

  // CancelJob of a finished job leaves it as it is.
  v1::CancelJobRequest cancel;
  cancel.set_job_id(submitted.job_id());
  v1::Job after;
  ASSERT_TRUE(stub_->CancelJob(ctx().get(), cancel, &after).ok());
  EXPECT_EQ(after.state(), v1::JOB_STATE_SUCCEEDED);

  // EvaluateState
  v1::EvaluateStateRequest eval;
  *eval.mutable_scenario() = scenario;
  v1::StateQuery* q = eval.add_states();
  for (double d : {178.0, -89.0, -1.0}) q->add_theta_deg(d);
  q->add_xddot_desired(3);
  q->add_xddot_desired(-2);
  v1::EvaluateStateResponse evals;
  ASSERT_TRUE(stub_->EvaluateState(ctx().get(), eval, &evals).ok());
  ASSERT_EQ(evals.evaluations_size(), 1);
  EXPECT_NEAR(evals.evaluations(0).kappa_max(), 10431.1, 0.1);

  // SubmitSweep, GetSweep
  v1::SubmitSweepRequest sweep_req;
  *sweep_req.mutable_scenario() = scenario;
  v1::SweepAxis* axis = sweep_req.add_axes();
  axis->set_path("controller.preset");
  axis->add_values("baseline");
  axis->add_values("min_norm");
  v1::SweepAxis* kappa = sweep_req.add_axes();
  kappa->set_path("simulation.dt");
  kappa->set_start(0.0005);
  kappa->set_stop(0.001);
  kappa->set_count(2);
  v1::Sweep sweep;
  ASSERT_TRUE(stub_->SubmitSweep(ctx().get(), sweep_req, &sweep).ok());
  EXPECT_EQ(sweep.total(), 4);
  for (int i = 0; i < 1000 && sweep.finished() < sweep.total(); ++i) {
    std::this_thread::sleep_for(20ms);
    v1::GetSweepRequest g;
    g.set_sweep_id(sweep.sweep_id());
    ASSERT_TRUE(stub_->GetSweep(ctx().get(), g, &sweep).ok());
  }
  ASSERT_EQ(sweep.finished(), 4);
  EXPECT_EQ(sweep.rows(0).values(0), "baseline");
  EXPECT_EQ(sweep.rows(1).values(1), "0.001");
  EXPECT_NEAR(sweep.rows(1).impulse(), 135.351, 0.001);  // baseline at 1 ms
}

// Issue 12: what a request costs is bounded before the work is done.
// --retain-jobs through a real server: of six finished jobs the three that
// ended last are kept, the first three are NOT_FOUND and ListJobs lists
// only the kept ones (the bound on finished jobs' memory, end to end).
TEST_F(Fixture, TheRetentionCountKeepsTheNewestFinishedJobs) {
  start({"--retain-jobs", "3", "--workers", "1"});
  std::vector<std::string> ids;
  for (int i = 0; i < 6; ++i) {
    const v1::Job job = submit(paper(core::Preset::baseline));
    wait_for(job.job_id(), v1::JOB_STATE_SUCCEEDED);
    ids.push_back(job.job_id());
  }
  auto gone = [&](const std::string& id) {
    v1::GetJobRequest req;
    req.set_job_id(id);
    v1::Job job;
    return stub_->GetJob(ctx().get(), req, &job).error_code() == grpc::StatusCode::NOT_FOUND;
  };
  for (int i = 0; i < 6000 && !gone(ids[2]); ++i) std::this_thread::sleep_for(10ms);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(gone(ids[i]), i < 3) << ids[i];
  v1::ListJobsRequest list;
  v1::ListJobsResponse page;
  ASSERT_TRUE(stub_->ListJobs(ctx().get(), list, &page).ok());
  std::set<std::string> listed;
  for (const v1::Job& j : page.jobs()) listed.insert(j.job_id());
  EXPECT_EQ(listed, (std::set<std::string>{ids[3], ids[4], ids[5]}));
}

TEST_F(Fixture, HugeRequestsAreRefusedByTheirSizeWithASmallAnswer) {
  start({});
  // 300 k empty walls: 600 kB of request. Refused by the count: one issue.
  v1::Scenario walls = paper(core::Preset::proposed);
  for (int i = 0; i < 300000; ++i) walls.add_walls();
  v1::ValidationReport report;
  ASSERT_TRUE(stub_->ValidateScenario(ctx().get(), walls, &report).ok());
  EXPECT_FALSE(report.valid());
  ASSERT_EQ(report.issues_size(), 2) << "the byte size and the wall count";
  EXPECT_LT(report.ByteSizeLong(), 1024u);
  v1::SubmitScenarioRequest req;
  *req.mutable_scenario() = walls;
  v1::Job job;
  const grpc::Status st = stub_->SubmitScenario(ctx().get(), req, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_LT(st.error_message().size(), 1024u);
  EXPECT_NE(st.error_message().find("walls: 300001 walls"), std::string::npos) << st.error_message().substr(0, 300);
  // A 512 KiB job id (under --max-request-bytes) is quoted truncated, never echoed whole.
  v1::GetJobRequest get;
  get.set_job_id(std::string(1 << 19, 'j'));
  const grpc::Status missing = stub_->GetJob(ctx().get(), get, &job);
  EXPECT_EQ(missing.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_LT(missing.error_message().size(), 200u);
  EXPECT_NE(missing.error_message().find("(524288 bytes)"), std::string::npos);
}

TEST_F(Fixture, ShutdownEndsWithinItsDeadlineWhileAClientStopsReading) {
  start({"--shutdown-deadline", "1", "--grace-period", "0.5", "--no-dds"});
  // A result of ~11 MB (60 s at 1 kHz), of which the client reads one chunk.
  v1::Scenario big = paper(core::Preset::baseline);
  big.clear_walls();
  big.mutable_simulation()->set_duration(60.0);
  const v1::Job job = submit(big);
  ASSERT_EQ(wait_for(job.job_id(), v1::JOB_STATE_SUCCEEDED).state(), v1::JOB_STATE_SUCCEEDED);
  grpc::ClientContext c;
  c.set_deadline(std::chrono::system_clock::now() + 600s);
  v1::GetResultRequest req;
  req.set_job_id(job.job_id());
  req.set_include_samples(true);
  auto reader = stub_->GetResult(&c, req);
  v1::ResultChunk chunk;
  ASSERT_TRUE(reader->Read(&chunk));  // and no more: the stream stalls
  std::this_thread::sleep_for(200ms);
  // gRPC's Shutdown waits for such a reader (20-29 s were seen; about 5 s
  // here); the hard deadline of 1 s ends it first, after the drain has
  // persisted everything, and says so. 15 s is a generous bound on it.
  EXPECT_EQ(server_->stop(SIGTERM, 15s), 0) << server_->log();
  EXPECT_NE(server_->log().find("shutdown took longer than --shutdown-deadline"), std::string::npos)
      << server_->log();
  c.TryCancel();
}

// Resident memory of a process, bytes (VmRSS in /proc/PID/status).
std::size_t rss_bytes(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string key;
  while (in >> key) {
    if (key == "VmRSS:") {
      std::size_t kib = 0;
      in >> kib;
      return kib * 1024;
    }
    std::getline(in, key);
  }
  return 0;
}

TEST_F(Fixture, SlowReadersShareOneCopyOfAResult) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "RSS under a sanitizer is its shadow memory and quarantine, not the server's";
#endif
  start({"--no-dds"});
  // A result of ~29 MB (160 s at 1 kHz, 184 bytes a sample).
  v1::Scenario big = paper(core::Preset::baseline);
  big.clear_walls();
  big.mutable_simulation()->set_duration(160.0);
  const v1::Job job = submit(big);
  ASSERT_EQ(wait_for(job.job_id(), v1::JOB_STATE_SUCCEEDED).state(), v1::JOB_STATE_SUCCEEDED);
  // Every sample, and every other one (which each reader thinned into a
  // copy of its own before: 8 × 14.5 MB).
  for (int every : {1, 2}) {
    v1::GetResultRequest req;
    req.set_job_id(job.job_id());
    req.set_include_samples(true);
    req.set_sample_every(every);
    // One reader to the end first, so that what one reader costs is in the baseline.
    result(job.job_id(), true, every);
    const std::size_t before = rss_bytes(server_->pid());
    ASSERT_GT(before, 0u);
    // Eight readers that each take one chunk and stall.
    std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
    std::vector<std::unique_ptr<grpc::ClientReader<v1::ResultChunk>>> readers;
    for (int i = 0; i < 8; ++i) {
      contexts.push_back(ctx());
      readers.push_back(stub_->GetResult(contexts.back().get(), req));
      v1::ResultChunk chunk;
      ASSERT_TRUE(readers.back()->Read(&chunk));
    }
    std::this_thread::sleep_for(300ms);
    const std::size_t during = rss_bytes(server_->pid());
    // Before, each reader copied the whole result (8 × 29 MB); now they share
    // it and hold a chunk each. Three copies' worth is a generous bound.
    const std::size_t result_bytes = 160000u * 184u;
    EXPECT_LT(during, before + 3 * result_bytes)
        << "every " << every << ": RSS " << before / 1048576 << " -> " << during / 1048576 << " MiB";
    for (auto& c : contexts) c->TryCancel();
    for (auto& r : readers) r->Finish();
  }
}

TEST_F(Fixture, HugeValidationsAndOversizedSweepsInParallelStayUnderTheMemoryBudget) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "RSS under a sanitizer is its shadow memory and quarantine, not the server's";
#endif
  start({"--no-dds", "--queue-capacity", "1000", "--max-request-bytes", "700000"});
  // Before the fix, one 1.3 M-wall validation (2.6 MB) peaked at 1.1 GB and
  // a 10,000-point sweep against a queue of 1000 left 600 MB. gRPC parses a
  // request whole before the server sees it (an empty wall is 2 bytes on
  // the wire and ~90 in memory), so what bounds a request's cost is
  // --max-request-bytes: four 600 kB validations (300 k walls, refused by
  // size and count) and four 10,000-point sweeps at once, three rounds.
  v1::Scenario walls = paper(core::Preset::proposed);
  for (int i = 0; i < 300000; ++i) walls.add_walls();
  const std::size_t request_bytes = walls.ByteSizeLong();
  v1::SubmitSweepRequest sweep;
  *sweep.mutable_scenario() = paper(core::Preset::proposed);
  v1::SweepAxis* axis = sweep.add_axes();
  axis->set_path("controller.kappa");
  axis->set_start(1.0);
  axis->set_stop(1e4);
  axis->set_count(10000);
  const std::size_t before = rss_bytes(server_->pid());
  ASSERT_GT(before, 0u);
  std::atomic<int> refused{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < 8; ++c)
    clients.emplace_back([&, c] {
      for (int round = 0; round < 3; ++round) {
        if (c % 2 == 0) {
          v1::ValidationReport report;
          if (stub_->ValidateScenario(ctx().get(), walls, &report).ok() && !report.valid() &&
              report.ByteSizeLong() < 1024)
            ++refused;
        } else {
          v1::Sweep out;
          if (stub_->SubmitSweep(ctx().get(), sweep, &out).error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED)
            ++refused;
        }
      }
    });
  for (auto& t : clients) t.join();
  EXPECT_EQ(refused.load(), 24);
  const std::size_t after = rss_bytes(server_->pid());
  // The stated bound: up to 64 times the request's bytes per request in
  // flight (4 here), plus 32 MiB for the sweeps and allocator slack.
  const std::size_t margin = 4 * 64 * request_bytes + (std::size_t{32} << 20);
  EXPECT_LT(after, before + margin) << "RSS " << before / 1048576 << " -> " << after / 1048576 << " MiB, bound +"
                                    << margin / 1048576 << " MiB";
  v1::ListJobsRequest list;
  v1::ListJobsResponse jobs;
  ASSERT_TRUE(stub_->ListJobs(ctx().get(), list, &jobs).ok());
  EXPECT_EQ(jobs.jobs_size(), 0) << "a refused sweep queues nothing";
  // A larger request is refused before it is parsed.
  for (int i = 0; i < 100000; ++i) walls.add_walls();
  v1::ValidationReport report;
  EXPECT_EQ(stub_->ValidateScenario(ctx().get(), walls, &report).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST_F(Fixture, StreamsPastTheLimitAreRefusedWithResourceExhausted) {
  start({"--max-streams", "2", "--no-dds"});
  v1::Scenario paced = paper(core::Preset::baseline);
  paced.clear_walls();
  paced.mutable_simulation()->set_duration(50.0);
  paced.mutable_stream()->set_realtime_factor(0.1);  // 500 s of wall time: still running
  const v1::Job job = submit(paced);
  v1::WatchJobRequest req;
  req.set_job_id(job.job_id());
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::JobUpdate>>> readers;
  for (int i = 0; i < 2; ++i) {
    contexts.push_back(ctx());
    readers.push_back(stub_->WatchJob(contexts.back().get(), req));
    v1::JobUpdate u;
    ASSERT_TRUE(readers.back()->Read(&u)) << "stream " << i << " is open";
  }
  auto third = ctx();
  auto reader = stub_->WatchJob(third.get(), req);
  v1::JobUpdate u;
  EXPECT_FALSE(reader->Read(&u));
  const grpc::Status st = reader->Finish();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("--max-streams"), std::string::npos) << st.error_message();
  // One ends: a new one opens.
  contexts[0]->TryCancel();
  readers[0]->Finish();
  bool opened = false;
  for (int attempt = 0; attempt < 100 && !opened; ++attempt) {
    auto c = ctx();
    auto r = stub_->WatchJob(c.get(), req);
    opened = r->Read(&u);
    c->TryCancel();
    r->Finish();
    if (!opened) std::this_thread::sleep_for(20ms);
  }
  EXPECT_TRUE(opened);
  contexts[1]->TryCancel();
  readers[1]->Finish();
  v1::CancelJobRequest cancel;
  cancel.set_job_id(job.job_id());
  v1::Job after;
  stub_->CancelJob(ctx().get(), cancel, &after);
}

// Threads of a process (/proc/PID/task).
std::size_t thread_count(pid_t pid) {
  std::size_t n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/task")) ++n;
  return n;
}

TEST_F(Fixture, OpenStreamsHoldNoServerThreadEach) {
  // 300 WatchJob streams and 20 stalled GetResult readers at once: with
  // the sync API each held a server thread (320 more threads); with the
  // callback API they are served by the streams' pump.
  start({"--max-streams", "400", "--no-dds", "--workers", "2"});
  v1::Scenario paced = paper(core::Preset::baseline);
  paced.clear_walls();
  paced.mutable_simulation()->set_duration(50.0);
  paced.mutable_stream()->set_realtime_factor(0.1);  // 500 s of wall time: still running
  const v1::Job job = submit(paced);
  v1::Scenario big = paper(core::Preset::baseline);
  big.clear_walls();
  big.mutable_simulation()->set_duration(30.0);  // ~5 MB of samples: more than one chunk
  const v1::Job finished = submit(big);
  ASSERT_EQ(wait_for(finished.job_id(), v1::JOB_STATE_SUCCEEDED).state(), v1::JOB_STATE_SUCCEEDED);
  v1::WatchJobRequest watch;
  watch.set_job_id(job.job_id());
  v1::GetResultRequest fetch;
  fetch.set_job_id(finished.job_id());
  fetch.set_include_samples(true);
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::JobUpdate>>> watchers;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::ResultChunk>>> fetchers;
  auto open_watcher = [&] {
    contexts.push_back(ctx(120s));
    watchers.push_back(stub_->WatchJob(contexts.back().get(), watch));
    v1::JobUpdate u;
    return watchers.back()->Read(&u);
  };
  // One of each first, so that the threads gRPC starts once are counted before.
  ASSERT_TRUE(open_watcher());
  contexts.push_back(ctx(120s));
  fetchers.push_back(stub_->GetResult(contexts.back().get(), fetch));
  v1::ResultChunk chunk;
  ASSERT_TRUE(fetchers.back()->Read(&chunk));
  const std::size_t before = thread_count(server_->pid());
  for (int i = 1; i < 300; ++i) ASSERT_TRUE(open_watcher()) << "stream " << i;
  for (int i = 1; i < 20; ++i) {
    contexts.push_back(ctx(120s));
    fetchers.push_back(stub_->GetResult(contexts.back().get(), fetch));
    ASSERT_TRUE(fetchers.back()->Read(&chunk)) << "reader " << i;  // and then stalls
  }
  const std::size_t during = thread_count(server_->pid());
  EXPECT_LT(during, before + 20) << before << " threads -> " << during << " with 319 more streams open";
  // Unary calls are answered meanwhile, and every stream still works: the
  // job's end reaches all 300 watchers, and each stalled reader reads on to
  // the end.
  EXPECT_EQ(get(job.job_id()).state(), v1::JOB_STATE_RUNNING);
  v1::CancelJobRequest cancel;
  cancel.set_job_id(job.job_id());
  v1::Job after;
  ASSERT_TRUE(stub_->CancelJob(ctx().get(), cancel, &after).ok());
  int ended = 0;
  for (auto& w : watchers) {
    v1::JobUpdate u, last;
    while (w->Read(&u)) last = u;
    EXPECT_TRUE(w->Finish().ok());
    ended += last.job().state() == v1::JOB_STATE_CANCELLED;
  }
  EXPECT_EQ(ended, 300);
  const v1::Result whole = result(finished.job_id(), true);
  for (auto& f : fetchers) {
    int rows = 0;  // each read its summary first, then stalled
    while (f->Read(&chunk)) rows += schema::rows(chunk.samples());
    EXPECT_TRUE(f->Finish().ok());
    EXPECT_EQ(rows, whole.samples_size());
  }
}

TEST_F(Fixture, EveryEndedStreamGivesItsPlaceBackAndRefusedOnesTakeNone) {
  // One place (--max-streams 1) and a job that does not change (queued
  // behind a paced one on the only worker): a stream cancelled at any moment
  // (while its first update is being written, after it was read) must free
  // its place, or every later open is refused for good.
  start({"--max-streams", "1", "--no-dds", "--workers", "1"});
  v1::Scenario paced = paper(core::Preset::baseline);
  paced.clear_walls();
  paced.mutable_simulation()->set_duration(50.0);
  paced.mutable_stream()->set_realtime_factor(0.1);
  const v1::Job running = submit(paced);
  wait_for(running.job_id(), v1::JOB_STATE_RUNNING);
  const v1::Job queued = submit(paper(core::Preset::baseline));
  v1::WatchJobRequest req;
  req.set_job_id(queued.job_id());
  int opened = 0;
  for (int i = 0; i < 100; ++i) {
    bool open = false;
    // Bounded: the place of the stream before is freed once the server has
    // seen its cancel.
    for (int attempt = 0; attempt < 500 && !open; ++attempt) {
      auto c = ctx();
      auto r = stub_->WatchJob(c.get(), req);
      if (i % 2 == 0) {
        v1::JobUpdate u;
        open = r->Read(&u);
        c->TryCancel();
      } else {
        c->TryCancel();  // perhaps while the first update is being written
        v1::JobUpdate u;
        while (r->Read(&u)) {
        }
      }
      const grpc::Status st = r->Finish();
      if (i % 2 == 1) open = st.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED;
      if (!open) std::this_thread::sleep_for(10ms);
    }
    opened += open;
    if (!open) break;
  }
  EXPECT_EQ(opened, 100);
  // A refused call takes no place: with the one place held, a request
  // without a job id is INVALID_ARGUMENT, not RESOURCE_EXHAUSTED.
  std::unique_ptr<grpc::ClientContext> holder;
  std::unique_ptr<grpc::ClientReader<v1::JobUpdate>> held;
  v1::JobUpdate u;
  bool holding = false;
  for (int attempt = 0; attempt < 500 && !holding; ++attempt) {  // the last one's place, once freed
    holder = ctx();
    held = stub_->WatchJob(holder.get(), req);
    holding = held->Read(&u);
    if (!holding) {
      held->Finish();
      std::this_thread::sleep_for(10ms);
    }
  }
  ASSERT_TRUE(holding);
  v1::WatchJobRequest empty;
  auto c = ctx();
  auto r = stub_->WatchJob(c.get(), empty);
  while (r->Read(&u)) {
  }
  EXPECT_EQ(r->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  holder->TryCancel();
  held->Finish();
  for (const auto& id : {queued.job_id(), running.job_id()}) {
    v1::CancelJobRequest cancel;
    cancel.set_job_id(id);
    v1::Job after;
    stub_->CancelJob(ctx().get(), cancel, &after);
  }
}

// Review: 100 listed problems made an 8.3 kB status message, over a C++
// client's default 8 KiB of metadata, so the client saw RESOURCE_EXHAUSTED
// ("received initial metadata size exceeds limit") instead of the problems;
// whatever lists them, the message is kept within the budget.
TEST_F(Fixture, AnyRefusalReachesADefaultClientWithItsFirstProblems) {
  start({"--no-dds"});
  v1::Scenario bad = paper(core::Preset::baseline);
  bad.mutable_arm()->clear_links();
  for (int i = 0; i < 32; ++i) {
    v1::Link* l = bad.mutable_arm()->add_links();
    for (auto set : {&v1::Link::set_length, &v1::Link::set_mass, &v1::Link::set_com, &v1::Link::set_inertia,
                     &v1::Link::set_impulse_limit})
      (l->*set)(std::numeric_limits<double>::quiet_NaN());
    l->set_impact_speed_limit(std::numeric_limits<double>::infinity());
    l->add_angle_limit_deg(std::numeric_limits<double>::quiet_NaN());
    l->add_angle_limit_deg(std::numeric_limits<double>::quiet_NaN());
  }
  v1::SubmitScenarioRequest req;
  *req.mutable_scenario() = bad;
  v1::Job job;
  const grpc::Status st = stub_->SubmitScenario(ctx().get(), req, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message().substr(0, 200);
  EXPECT_NE(st.error_message().find("invalid scenario:\narm.links[0].impact_speed_limit: must be a finite number > 0"), std::string::npos)
      << st.error_message().substr(0, 300);
  EXPECT_NE(st.error_message().find("more problems are not listed"), std::string::npos);
  EXPECT_LE(st.error_message().size(), 6200u);
}

TEST_F(Fixture, ErrorCodesNameTheProblem) {
  start({"--max-duration", "10"});
  v1::SubmitScenarioRequest req;
  v1::Job job;
  // INVALID_ARGUMENT, naming every field.
  v1::Scenario bad = paper(core::Preset::proposed);
  bad.mutable_simulation()->set_dt(-1);
  bad.mutable_arm()->mutable_links(1)->set_length(0);
  *req.mutable_scenario() = bad;
  grpc::Status st = stub_->SubmitScenario(ctx().get(), req, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("simulation.dt: must be > 0"), std::string::npos) << st.error_message();
  EXPECT_NE(st.error_message().find("arm.links[1].length"), std::string::npos);
  // ... a server limit, with the limit.
  v1::Scenario too_long = paper(core::Preset::baseline);
  too_long.mutable_simulation()->set_duration(20);
  *req.mutable_scenario() = too_long;
  st = stub_->SubmitScenario(ctx().get(), req, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("simulation.duration: 20 s exceeds this server's limit of 10 s"),
            std::string::npos) << st.error_message();
  // ... a missing scenario, NaN.
  req.clear_scenario();
  EXPECT_EQ(stub_->SubmitScenario(ctx().get(), req, &job).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  v1::Scenario nan = paper(core::Preset::baseline);
  nan.mutable_initial()->set_theta(0, std::numeric_limits<double>::quiet_NaN());
  *req.mutable_scenario() = nan;
  st = stub_->SubmitScenario(ctx().get(), req, &job);
  EXPECT_NE(st.error_message().find("initial.theta[0]: must be a finite number"), std::string::npos);
  // ValidateScenario reports the same problems as data.
  v1::ValidationReport report;
  ASSERT_TRUE(stub_->ValidateScenario(ctx().get(), bad, &report).ok());
  EXPECT_FALSE(report.valid());
  EXPECT_GE(report.issues_size(), 2);
  // NOT_FOUND
  v1::GetJobRequest g;
  g.set_job_id("nope");
  EXPECT_EQ(stub_->GetJob(ctx().get(), g, &job).error_code(), grpc::StatusCode::NOT_FOUND);
  v1::GetSweepRequest gs;
  gs.set_sweep_id("nope");
  v1::Sweep sweep;
  EXPECT_EQ(stub_->GetSweep(ctx().get(), gs, &sweep).error_code(), grpc::StatusCode::NOT_FOUND);
  // FAILED_PRECONDITION: an idempotency key reused with another scenario.
  const v1::Job first = submit(paper(core::Preset::baseline), "key-1");
  EXPECT_EQ(submit(paper(core::Preset::baseline), "key-1").job_id(), first.job_id());
  req.set_idempotency_key("key-1");
  *req.mutable_scenario() = paper(core::Preset::min_norm);
  EXPECT_EQ(stub_->SubmitScenario(ctx().get(), req, &job).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  // Bad list requests.
  v1::ListJobsRequest list;
  list.set_page_size(-1);
  v1::ListJobsResponse page;
  EXPECT_EQ(stub_->ListJobs(ctx().get(), list, &page).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  // Too large a page is capped, and the reply says so.
  list.set_page_size(5000);
  ASSERT_TRUE(stub_->ListJobs(ctx().get(), list, &page).ok());
  EXPECT_EQ(page.page_size(), 1000);
}

TEST_F(Fixture, CancelMidRunAndResultOfARunningJob) {
  start(kLongJobs);
  const v1::Job job = submit(long_job());
  wait_for(job.job_id(), v1::JOB_STATE_RUNNING);
  // FAILED_PRECONDITION while running.
  auto c = ctx();
  v1::GetResultRequest rr;
  rr.set_job_id(job.job_id());
  auto reader = stub_->GetResult(c.get(), rr);
  v1::ResultChunk chunk;
  while (reader->Read(&chunk)) {
  }
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  ASSERT_EQ(wait_until_advanced(job.job_id()).state(), v1::JOB_STATE_RUNNING);
  v1::CancelJobRequest cancel;
  cancel.set_job_id(job.job_id());
  v1::Job resp;
  ASSERT_TRUE(stub_->CancelJob(ctx().get(), cancel, &resp).ok());
  const v1::Job end = watch_to_end(job.job_id());
  EXPECT_EQ(end.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(end.summary().end_reason(), v1::END_REASON_CANCELLED);
  EXPECT_LT(end.sim_time(), 20000);
  EXPECT_GT(result(job.job_id(), true).samples_size(), 0) << "the partial result is kept";
}

TEST_F(Fixture, AWaitingGetResultFollowsItsJobToTheEndWithinItsDeadline) {
  // One worker: a paced job runs (~0.5 s of wall time), a second one waits
  // behind it; one stream place (--max-streams 1).
  start({"--no-dds", "--workers", "1", "--max-streams", "1"});
  v1::Scenario paced = paper(core::Preset::proposed);
  paced.mutable_stream()->set_realtime_factor(3);
  const v1::Job running = submit(paced);
  wait_for(running.job_id(), v1::JOB_STATE_RUNNING);
  const v1::Job queued = submit(paper(core::Preset::baseline));
  // Asked while running (and while queued): the result once it has ended,
  // the same as a fetch afterwards, where without wait it is
  // FAILED_PRECONDITION (CancelMidRunAndResultOfARunningJob).
  const v1::Result waited = result(running.job_id(), true, 1, nullptr, /*wait=*/true);
  EXPECT_EQ(get(running.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Result after = result(running.job_id(), true);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(waited, after));
  EXPECT_GT(waited.samples_size(), 0);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(
      result(queued.job_id(), false, 1, nullptr, true).summary(), in_process(paper(core::Preset::baseline)).summary()));
  // A finished job's waiting fetch answers at once; an unknown job is NOT_FOUND.
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(
      result(queued.job_id(), false, 1, nullptr, true).summary(), result(queued.job_id(), false).summary()));
  {
    auto c = ctx();
    v1::GetResultRequest req;
    req.set_job_id("no-such-job");
    req.set_wait(true);
    auto reader = stub_->GetResult(c.get(), req);
    v1::ResultChunk chunk;
    EXPECT_FALSE(reader->Read(&chunk));
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
  }
  // The call's deadline bounds the wait, and the ended stream gives its
  // place back: the next waiting call (the only place) follows a cancelled
  // job to its end, partial result and all.
  v1::Scenario endless = paper(core::Preset::baseline);
  endless.clear_walls();
  endless.mutable_simulation()->set_duration(50.0);
  endless.mutable_stream()->set_realtime_factor(0.1);  // 500 s of wall time
  const v1::Job slow = submit(endless);
  wait_for(slow.job_id(), v1::JOB_STATE_RUNNING);
  {
    auto c = ctx(300ms);
    v1::GetResultRequest req;
    req.set_job_id(slow.job_id());
    req.set_wait(true);
    auto reader = stub_->GetResult(c.get(), req);
    v1::ResultChunk chunk;
    EXPECT_FALSE(reader->Read(&chunk));
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  }
  EXPECT_EQ(get(slow.job_id()).state(), v1::JOB_STATE_RUNNING) << "a waiting reader going away leaves the job alone";
  std::unique_ptr<grpc::ClientContext> c;
  std::unique_ptr<grpc::ClientReader<v1::ResultChunk>> reader;
  v1::ResultChunk chunk;
  v1::GetResultRequest req;
  req.set_job_id(slow.job_id());
  req.set_include_samples(true);
  req.set_wait(true);
  bool refused = true;
  // Bounded: the place is free once the server has seen the deadline (a
  // stream refused before that is opened again, its job ended by then).
  for (int attempt = 0; attempt < 500 && refused; ++attempt) {
    c = ctx();
    reader = stub_->GetResult(c.get(), req);
    if (attempt == 0) {
      v1::CancelJobRequest cancel;
      cancel.set_job_id(slow.job_id());
      v1::Job ignored;
      ASSERT_TRUE(stub_->CancelJob(ctx().get(), cancel, &ignored).ok());
    }
    refused = !reader->Read(&chunk);
    if (refused) {
      EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
      std::this_thread::sleep_for(10ms);
    }
  }
  ASSERT_FALSE(refused);
  ASSERT_TRUE(chunk.has_summary());
  EXPECT_EQ(chunk.summary().end_reason(), v1::END_REASON_CANCELLED);
  int rows = 0;
  while (reader->Read(&chunk)) rows += schema::rows(chunk.samples());
  EXPECT_TRUE(reader->Finish().ok());
  EXPECT_GT(rows, 0) << "the partial result is kept";
}

TEST_F(Fixture, QueueFullIsResourceExhausted) {
  start({"--workers", "1", "--queue-capacity", "2", "--max-duration", "100000", "--max-steps", "1e9"});
  const v1::Job running = submit(long_job());
  wait_for(running.job_id(), v1::JOB_STATE_RUNNING);
  const v1::Job q1 = submit(long_job()), q2 = submit(long_job());
  v1::SubmitScenarioRequest req;
  *req.mutable_scenario() = long_job();
  v1::Job job;
  const grpc::Status st = stub_->SubmitScenario(ctx().get(), req, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("queue is full (2 queued"), std::string::npos) << st.error_message();
  for (const auto& id : {q1.job_id(), q2.job_id(), running.job_id()}) {
    v1::CancelJobRequest cancel;
    cancel.set_job_id(id);
    v1::Job resp;
    ASSERT_TRUE(stub_->CancelJob(ctx().get(), cancel, &resp).ok());
  }
  EXPECT_EQ(get(q1.job_id()).state(), v1::JOB_STATE_CANCELLED);
  wait_for(running.job_id(), v1::JOB_STATE_CANCELLED);
}

TEST_F(Fixture, DeadlinesAreHonoured) {
  start(kLongJobs);
  const v1::Job job = submit(long_job());
  auto c = ctx(300ms);
  v1::WatchJobRequest req;
  req.set_job_id(job.job_id());
  auto reader = stub_->WatchJob(c.get(), req);
  v1::JobUpdate u;
  while (reader->Read(&u)) {
  }
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  // The server is unaffected and the job goes on until cancelled.
  EXPECT_EQ(health(), grpc::health::v1::HealthCheckResponse::SERVING);
  EXPECT_NE(get(job.job_id()).state(), v1::JOB_STATE_CANCELLED);
  v1::CancelJobRequest cancel;
  cancel.set_job_id(job.job_id());
  v1::Job resp;
  EXPECT_TRUE(stub_->CancelJob(ctx().get(), cancel, &resp).ok());
  wait_for(job.job_id(), v1::JOB_STATE_CANCELLED);
}

TEST_F(Fixture, TokenRequiredWhenConfigured) {
  start({"--token", "s3cret"});
  v1::GetJobRequest g;
  g.set_job_id("x");
  v1::Job job;
  grpc::Status st = stub_->GetJob(ctx().get(), g, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_NE(st.error_message().find("needs a token"), std::string::npos);
  token_ = "wrong";
  EXPECT_EQ(stub_->GetJob(ctx().get(), g, &job).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  token_ = "s3cret";
  EXPECT_EQ(stub_->GetJob(ctx().get(), g, &job).error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(submit(paper(core::Preset::baseline)).state(), v1::JOB_STATE_QUEUED);
  // Health checks need none.
  EXPECT_EQ(health(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST_F(Fixture, NoTokenConfiguredMeansNoneNeeded) {
  start();
  token_ = "anything";
  EXPECT_EQ(submit(paper(core::Preset::baseline)).state(), v1::JOB_STATE_QUEUED);
}

TEST_F(Fixture, SigkillThenRestartKeepsResultsAndRequeuesInterruptedJobs) {
  start(kLongJobs);
  const v1::Job finished = submit(paper(core::Preset::proposed));
  watch_to_end(finished.job_id());
  const std::string before = result(finished.job_id(), true).SerializeAsString();
  const v1::Job interrupted = submit(long_job());
  wait_for(interrupted.job_id(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(server_->stop(SIGKILL), 128 + SIGKILL);

  start(kLongJobs);  // same directory, same store
  EXPECT_EQ(result(finished.job_id(), true).SerializeAsString(), before);
  EXPECT_EQ(get(finished.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  // Re-queued (default --on-restart requeue): it runs again.
  wait_for(interrupted.job_id(), v1::JOB_STATE_RUNNING);
  v1::CancelJobRequest cancel;
  cancel.set_job_id(interrupted.job_id());
  v1::Job resp;
  ASSERT_TRUE(stub_->CancelJob(ctx().get(), cancel, &resp).ok());
  wait_for(interrupted.job_id(), v1::JOB_STATE_CANCELLED);
  // New ids do not collide with the old ones.
  EXPECT_NE(submit(paper(core::Preset::baseline)).job_id(), finished.job_id());
}

// 1,000 jobs queued at once, the server SIGKILLed while results are being
// written; on restart the store is intact, every acknowledged job is there,
// every job a client saw finished is still finished (not run again),
// and every result (those written before the kill and those of the
// re-queued jobs) equals its in-process run.
TEST_F(Fixture, SigkillMidStoreWritesLosesNothingAcknowledged) {
  start();
  constexpr int kJobs = 1000;
  std::vector<v1::Scenario> scenarios;
  std::vector<std::string> ids;
  for (int i = 0; i < kJobs; ++i) {
    core::Scenario s = core::paper_scenario(core::Preset::baseline);
    s.theta0[2] += i * 1e-9;  // each job its own result
    s.simulation.sample_every = 10;
    scenarios.push_back(schema::to_proto(s));
    const v1::Job job = submit(scenarios.back());
    ASSERT_FALSE(job.job_id().empty());
    ids.push_back(job.job_id());  // acknowledged: persisted before the reply
  }
  // Kill while the writer is busy: some results stored, most jobs not yet run.
  for (int i = 0; i < 12000 && get(ids[kJobs / 10]).state() != v1::JOB_STATE_SUCCEEDED; ++i)
    std::this_thread::sleep_for(5ms);
  // What clients saw finished just before the kill: a job is reported
  // finished only once its end and its result are durable.
  std::map<std::string, std::string> seen_finished;  // job id -> finished_at
  {
    v1::ListJobsRequest req;
    req.set_state(v1::JOB_STATE_SUCCEEDED);
    req.set_page_size(1000);
    v1::ListJobsResponse resp;
    ASSERT_TRUE(stub_->ListJobs(ctx().get(), req, &resp).ok());
    for (const v1::Job& j : resp.jobs()) seen_finished[j.job_id()] = j.finished_at().SerializeAsString();
  }
  ASSERT_EQ(server_->stop(SIGKILL), 128 + SIGKILL);
  ASSERT_FALSE(seen_finished.empty());

  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open_v2((dir_ + "/jobs.db").c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
    sqlite3_stmt* st = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &st, nullptr), SQLITE_OK);
    ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
    EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "ok");
    sqlite3_finalize(st);
    sqlite3_close(db);
  }

  start();  // same store; interrupted and queued jobs are re-queued
  int succeeded_before = 0;
  for (const std::string& id : ids) {
    const v1::Job j = get(id);
    ASSERT_EQ(j.job_id(), id) << "acknowledged job lost";
    if (j.state() == v1::JOB_STATE_SUCCEEDED) ++succeeded_before;
  }
  EXPECT_GE(succeeded_before, kJobs / 10);
  for (const auto& [id, finished_at] : seen_finished) {
    const v1::Job j = get(id);
    EXPECT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << id << " was seen SUCCEEDED, then lost";
    EXPECT_EQ(j.finished_at().SerializeAsString(), finished_at) << id << " was seen finished, then ran again";
  }
  for (int i = 0; i < kJobs; ++i) {
    const v1::Job end = wait_for(ids[i], v1::JOB_STATE_SUCCEEDED);
    ASSERT_EQ(end.state(), v1::JOB_STATE_SUCCEEDED) << ids[i];
    const v1::Result expected = in_process(scenarios[i]);
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(result(ids[i], false).summary(),
                                                                   expected.summary()))
        << ids[i];
  }
}

// A full disk (the server's files capped at 24 MiB: the WAL alone may hold
// 16 before it starts again, and a job with a long name writes ~1 MiB of
// 64 KiB frames; SIGXFSZ as a server finds it by default, which it ignores
// itself): submissions the store cannot take are refused with the store's
// reason, nothing acknowledged is lost, and after a restart with room every
// acknowledged job completes.
TEST_F(Fixture, AFullStoreRefusesNewWorkAndLosesNothingAcknowledged) {
  start({"--log-level", "warn", "--max-name-bytes", "30000"}, 24 << 20);
  std::vector<std::pair<std::string, v1::Scenario>> acknowledged;
  std::string refusal;
  // Each submission brings ~20 kB (a long name), so the cap is reached by the
  // submissions themselves, however few results the workers have written yet.
  for (int i = 0; i < 1000 && refusal.empty(); ++i) {
    core::Scenario s = core::paper_scenario(core::Preset::baseline);
    s.theta0[2] += i * 1e-9;
    s.name = "full-" + std::to_string(i) + "-" + std::string(20000, 'x');
    v1::SubmitScenarioRequest req;
    *req.mutable_scenario() = schema::to_proto(s);
    v1::Job job;
    const grpc::Status st = stub_->SubmitScenario(ctx().get(), req, &job);
    if (st.ok()) {
      acknowledged.emplace_back(job.job_id(), req.scenario());
    } else {
      EXPECT_EQ(st.error_code(), grpc::StatusCode::INTERNAL) << st.error_message();
      refusal = st.error_message();
    }
  }
  ASSERT_FALSE(refusal.empty()) << "the store never filled up";
  EXPECT_NE(refusal.find("the job store could not be written"), std::string::npos) << refusal;
  // The capped file fails with EFBIG (SQLite: disk I/O error); a full disk
  // says "database or disk is full" (ENOSPC). Either way the OS reason is named.
  EXPECT_TRUE(refusal.find("File too large") != std::string::npos ||
              refusal.find("full") != std::string::npos)
      << refusal;
  ASSERT_GT(acknowledged.size(), 10u);
  // While it runs, every acknowledged job finishes and serves its result
  // (from memory when the store could not take it).
  for (const auto& [id, scenario] : acknowledged) {
    ASSERT_EQ(wait_for(id, v1::JOB_STATE_SUCCEEDED).state(), v1::JOB_STATE_SUCCEEDED) << id;
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(result(id, false).summary(),
                                                                   in_process(scenario).summary()));
  }
  // Restarted with room: every acknowledged job is there and ends with its result.
  server_->stop(SIGTERM);
  start();
  for (const auto& [id, scenario] : acknowledged) {
    ASSERT_EQ(wait_for(id, v1::JOB_STATE_SUCCEEDED).state(), v1::JOB_STATE_SUCCEEDED) << id;
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(result(id, false).summary(),
                                                                   in_process(scenario).summary()));
  }
}

TEST_F(Fixture, SigkillThenRestartWithOnRestartFailMarksInterrupted) {
  std::vector<std::string> args = kLongJobs;
  start(args);
  const v1::Job interrupted = submit(long_job());
  wait_for(interrupted.job_id(), v1::JOB_STATE_RUNNING);
  server_->stop(SIGKILL);
  args.insert(args.end(), {"--on-restart", "fail"});
  start(args);
  const v1::Job j = get(interrupted.job_id());
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().rfind("interrupted", 0), 0u) << j.error();
}

// A job found RUNNING at a restart was lost with its server: it runs again,
// counted, and at --max-interrupted-runs it ends FAILED instead (a job that
// takes its server down must not do so at every restart). A job that was
// only queued, and a drain, count nothing.
TEST_F(Fixture, AJobLostWithItsServerTooOftenEndsFailed) {
  std::vector<std::string> args = kLongJobs;
  args.insert(args.end(), {"--max-interrupted-runs", "2", "--workers", "1"});
  start(args);
  const v1::Job lost = submit(long_job());
  wait_for(lost.job_id(), v1::JOB_STATE_RUNNING);
  const v1::Job queued = submit(long_job());  // behind it, on the one worker
  EXPECT_EQ(server_->stop(SIGKILL), 128 + SIGKILL);
  start(args);
  wait_for(lost.job_id(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(get(lost.job_id()).interrupted_runs(), 1u);
  EXPECT_EQ(get(queued.job_id()).interrupted_runs(), 0u) << "it never ran";
  EXPECT_EQ(server_->stop(SIGKILL), 128 + SIGKILL);
  start(args);
  const v1::Job j = get(lost.job_id());
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.interrupted_runs(), 2u);
  EXPECT_EQ(j.error().rfind("interrupted: its server (or replica) stopped while it ran, 2 time(s)", 0), 0u)
      << j.error();
  // The one behind it takes the worker now; it was never lost.
  wait_for(queued.job_id(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(get(queued.job_id()).interrupted_runs(), 0u);
}

// Review: clients that send their request's head to the live view a byte at
// a time held every view thread, and SIGTERM waited for them (50 s and
// more) before draining the jobs. The shutdown no longer waits for them
// beyond --shutdown-deadline. (Bounded: the clients trickle for 120 s, the
// test gives the server 60 to exit.)
TEST_F(Fixture, SlowLiveViewClientsDoNotHoldTheShutdown) {
  const std::string port_file = testing::make_temp_dir() + "/http-port";
  start({"--no-dds", "--http", "127.0.0.1:0", "--http-port-file", port_file, "--http-max-streams", "2",
         "--grace-period", "0", "--shutdown-deadline", "1"});
  int http_port = 0;
  for (int i = 0; i < 500 && http_port == 0; ++i) {
    std::ifstream(port_file) >> http_port;
    if (http_port == 0) std::this_thread::sleep_for(10ms);
  }
  ASSERT_GT(http_port, 0) << server_->log();
  std::atomic<bool> stop{false};
  std::vector<int> sockets;
  for (int i = 0; i < 6; ++i) {  // the view's 2 + 4 threads
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<std::uint16_t>(http_port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
    const std::string head = "GET / HTTP/1.1\r\nHost: x\r\n";
    ASSERT_EQ(::send(fd, head.data(), head.size(), MSG_NOSIGNAL), static_cast<ssize_t>(head.size()));
    sockets.push_back(fd);
  }
  std::thread trickle([&] {
    for (int t = 0; t < 1200 && !stop; ++t) {
      if (t % 10 == 0)
        for (int fd : sockets) ::send(fd, "X", 1, MSG_NOSIGNAL);  // a header that never ends, a byte a second
      std::this_thread::sleep_for(100ms);
    }
  });
  std::this_thread::sleep_for(500ms);
  const int code = server_->stop(SIGTERM, 60s);
  stop = true;
  trickle.join();
  for (int fd : sockets) ::close(fd);
  EXPECT_EQ(code, 0) << "the server did not exit within 60 s of SIGTERM:\n" << server_->log();
}

TEST_F(Fixture, SigtermDrainsHealthTurnsNotServingAndSubmissionsAreRefused) {
  std::vector<std::string> args = kLongJobs;
  args.insert(args.end(), {"--grace-period", "60"});
  start(args);
  const v1::Job job = submit(long_job());
  wait_for(job.job_id(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(health(), grpc::health::v1::HealthCheckResponse::SERVING);
  ::kill(server_->pid(), SIGTERM);
  auto status = health();
  for (int i = 0; i < 1000 && status == grpc::health::v1::HealthCheckResponse::SERVING; ++i) {
    std::this_thread::sleep_for(10ms);
    status = health();
  }
  EXPECT_EQ(status, grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  v1::SubmitScenarioRequest req;
  *req.mutable_scenario() = paper(core::Preset::baseline);
  v1::Job refused;
  EXPECT_EQ(stub_->SubmitScenario(ctx().get(), req, &refused).error_code(), grpc::StatusCode::UNAVAILABLE);
  // The running job is within its grace period; cancelling it lets the drain end.
  v1::CancelJobRequest cancel;
  cancel.set_job_id(job.job_id());
  v1::Job resp;
  ASSERT_TRUE(stub_->CancelJob(ctx().get(), cancel, &resp).ok());
  EXPECT_EQ(server_->stop(SIGTERM), 0) << server_->log();
  // Persisted as cancelled.
  start(kLongJobs);
  EXPECT_EQ(get(job.job_id()).state(), v1::JOB_STATE_CANCELLED);
}

// The trailing metadata a draining server's refusals carry; clients act on
// it, not on the message (server/src/service.hpp, kDrainingTrailer).
bool has_draining_trailer(const grpc::ClientContext& c) {
  const auto& trailers = c.GetServerTrailingMetadata();
  const auto it = trailers.find("impactsim-draining");
  return it != trailers.end() && it->second == "1";
}

TEST_F(Fixture, DrainingRefusalsCarryTheDrainingTrailer) {
  std::vector<std::string> args = kLongJobs;
  args.insert(args.end(), {"--grace-period", "60"});
  start(args);
  const v1::Job job = submit(long_job());
  wait_for(job.job_id(), v1::JOB_STATE_RUNNING);
  {
    // Not draining yet: an error has no such trailer.
    auto c = ctx();
    v1::GetJobRequest missing;
    missing.set_job_id("j-missing");
    v1::Job none;
    EXPECT_EQ(stub_->GetJob(c.get(), missing, &none).error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_FALSE(has_draining_trailer(*c));
  }
  ::kill(server_->pid(), SIGTERM);
  for (int i = 0; i < 1000 && health() == grpc::health::v1::HealthCheckResponse::SERVING; ++i)
    std::this_thread::sleep_for(10ms);
  {
    auto c = ctx();
    v1::SubmitScenarioRequest req;
    *req.mutable_scenario() = paper(core::Preset::baseline);
    v1::Job refused;
    const grpc::Status st = stub_->SubmitScenario(c.get(), req, &refused);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAVAILABLE);
    EXPECT_TRUE(has_draining_trailer(*c));
    EXPECT_FALSE(st.error_message().empty()) << "the human message stays";
  }
  {
    auto c = ctx();
    v1::SubmitSweepRequest req;
    *req.mutable_scenario() = paper(core::Preset::baseline);
    v1::SweepAxis* axis = req.add_axes();
    axis->set_path("controller.preset");
    axis->add_values("baseline");
    v1::Sweep refused;
    EXPECT_EQ(stub_->SubmitSweep(c.get(), req, &refused).error_code(), grpc::StatusCode::UNAVAILABLE);
    EXPECT_TRUE(has_draining_trailer(*c));
  }
  {
    // Queries still answer while draining, without the trailer.
    auto c = ctx();
    v1::GetJobRequest req;
    req.set_job_id(job.job_id());
    v1::Job got;
    EXPECT_TRUE(stub_->GetJob(c.get(), req, &got).ok());
    EXPECT_FALSE(has_draining_trailer(*c));
  }
  v1::CancelJobRequest cancel;
  cancel.set_job_id(job.job_id());
  v1::Job resp;
  ASSERT_TRUE(stub_->CancelJob(ctx().get(), cancel, &resp).ok());
  EXPECT_EQ(server_->stop(SIGTERM), 0) << server_->log();
}

TEST_F(Fixture, LongResultsAreChunkedUnderTheMessageLimit) {
  start();
  v1::Scenario s = paper(core::Preset::baseline);
  s.clear_walls();
  s.mutable_simulation()->set_duration(40);  // 40001 samples
  const v1::Job job = submit(s);
  EXPECT_EQ(watch_to_end(job.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  std::vector<std::size_t> sizes;
  const v1::Result r = result(job.job_id(), true, 1, &sizes);
  EXPECT_EQ(r.samples_size(), 40001);
  EXPECT_GT(sizes.size(), 3u);
  for (std::size_t b : sizes) EXPECT_LT(b, 2u << 20);
}

TEST_F(Fixture, ClientGoingAwayMidStreamLeavesTheServerAndJobAlone) {
  start(kLongJobs);
  const v1::Job job = submit(long_job());
  {
    auto c = ctx();
    v1::WatchJobRequest req;
    req.set_job_id(job.job_id());
    auto reader = stub_->WatchJob(c.get(), req);
    v1::JobUpdate u;
    ASSERT_TRUE(reader->Read(&u));
    c->TryCancel();
    while (reader->Read(&u)) {
    }
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  EXPECT_EQ(health(), grpc::health::v1::HealthCheckResponse::SERVING);
  const v1::Job still = get(job.job_id());
  EXPECT_TRUE(still.state() == v1::JOB_STATE_RUNNING || still.state() == v1::JOB_STATE_QUEUED);
  v1::CancelJobRequest cancel;
  cancel.set_job_id(job.job_id());
  v1::Job resp;
  EXPECT_TRUE(stub_->CancelJob(ctx().get(), cancel, &resp).ok());
}

TEST_F(Fixture, RefusesToStartOnAnUnusableStore) {
  dir_ = testing::make_temp_dir();
  ServerProcess bad(kServer, dir_, {"--store", "/proc/impactsim/jobs.db"});
  EXPECT_FALSE(bad.started());
  EXPECT_EQ(bad.stop(), 1);
  EXPECT_NE(bad.log().find("store"), std::string::npos) << bad.log();
}

TEST_F(Fixture, ASecondServerOnTheSamePortRefusesToStartNamingTheAddress) {
  start({"--no-dds"});
  // Separate stores, the same fixed port: with SO_REUSEPORT (gRPC's
  // default) both would listen and the kernel would split the clients.
  const std::string address = server_->address();
  const testing::ProcessResult second = testing::run_command(
      "timeout 60 " + kServer + " --no-dds --store :memory: --listen " + address);
  EXPECT_EQ(second.exit_code, 1) << second.err;
  EXPECT_NE(second.err.find("cannot listen on " + address), std::string::npos) << second.err;
  // The first still answers every call.
  v1::ListJobsResponse jobs;
  for (int i = 0; i < 20; ++i) {
    auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());  // a new connection each time
    ASSERT_TRUE(v1::Simulation::NewStub(channel)->ListJobs(ctx().get(), v1::ListJobsRequest(), &jobs).ok());
  }
}

TEST_F(Fixture, ASecondServerOnTheSameStoreRefusesToStartNamingTheHolder) {
  start({"--no-dds"});
  const testing::ProcessResult second = testing::run_command(
      "timeout 60 " + kServer + " --no-dds --listen 127.0.0.1:0 --store " + dir_ + "/jobs.db");
  EXPECT_EQ(second.exit_code, 1) << second.err;
  EXPECT_NE(second.err.find("is in use by another impactsim-server (pid " + std::to_string(server_->pid()) + ")"),
            std::string::npos)
      << second.err;
  // The first keeps its store to itself and works on.
  EXPECT_EQ(wait_for(submit(paper(core::Preset::baseline)).job_id(), v1::JOB_STATE_SUCCEEDED).state(),
            v1::JOB_STATE_SUCCEEDED);
}

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST_F(Fixture, TlsAndMutualTls) {
  dir_ = testing::make_temp_dir();
  ASSERT_TRUE(testing::make_certificates(dir_));
  start({"--tls-cert", dir_ + "/srv.pem", "--tls-key", dir_ + "/srv.key", "--tls-client-ca",
         dir_ + "/ca.pem"});
  auto call = [&](std::shared_ptr<grpc::ChannelCredentials> creds) {
    auto stub = v1::Simulation::NewStub(grpc::CreateChannel(server_->address(), creds));
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + 10s);
    v1::GetJobRequest req;
    req.set_job_id("x");
    v1::Job job;
    return stub->GetJob(&c, req, &job).error_code();
  };
  grpc::SslCredentialsOptions with_cert;
  with_cert.pem_root_certs = slurp(dir_ + "/ca.pem");
  with_cert.pem_cert_chain = slurp(dir_ + "/cli.pem");
  with_cert.pem_private_key = slurp(dir_ + "/cli.key");
  EXPECT_EQ(call(grpc::SslCredentials(with_cert)), grpc::StatusCode::NOT_FOUND);  // through
  grpc::SslCredentialsOptions no_cert;
  no_cert.pem_root_certs = with_cert.pem_root_certs;
  EXPECT_EQ(call(grpc::SslCredentials(no_cert)), grpc::StatusCode::UNAVAILABLE);  // mTLS refuses
  EXPECT_EQ(call(grpc::InsecureChannelCredentials()), grpc::StatusCode::UNAVAILABLE);
  grpc::SslCredentialsOptions wrong_ca;  // trusts the system CAs, not ours
  wrong_ca.pem_cert_chain = with_cert.pem_cert_chain;
  wrong_ca.pem_private_key = with_cert.pem_private_key;
  EXPECT_EQ(call(grpc::SslCredentials(wrong_ca)), grpc::StatusCode::UNAVAILABLE);
}


void write_file(const std::string& path, const std::string& content) { std::ofstream(path) << content; }

// Starts impactsim-server with `args` and returns at once if it refuses to
// start (a usage error); bounded by `timeout`, in case it serves instead.
testing::ProcessResult start_expecting_refusal(const std::string& args) {
  return testing::run_command("timeout 60 " + kServer + " --no-dds --listen 127.0.0.1:0 --store :memory: " + args);
}

// Review: --retain-seconds 1e12 ("for ever") was accepted, and PostgreSQL's
// cutoff, out of range, stopped every retention round (--retain-bytes's
// too); a libpq key=value --store became a SQLite file of that name.
TEST(ServerFlags, AStoreOrRetentionThePostgreSqlStoreCannotTakeIsRefused) {
  for (const char* v : {"1e12", "nan", "-1"}) {
    const auto r = start_expecting_refusal(std::string("--retain-seconds ") + v);
    EXPECT_EQ(r.exit_code, 2) << v << "\n" << r.err;
    EXPECT_NE(r.err.find("--retain-seconds: must be a number of seconds in 0..1e10"), std::string::npos) << r.err;
  }
  const auto r = testing::run_command("timeout 60 " + kServer +
                                      " --no-dds --listen 127.0.0.1:0 --store 'host=127.0.0.1 dbname=jobs'");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("looks like a libpq key=value connection string"), std::string::npos) << r.err;
}

// An unsigned flag given a negative value: CLI11 read "-1" as 2^64 - 1 (a
// queue without a bound, no retention count), and saturated a value past
// it; both refused, naming the flag.
TEST(ServerFlags, ANegativeCountOrSizeIsRefusedByName) {
  for (const char* flag : {"--queue-capacity", "--result-cache-bytes", "--retain-bytes", "--retain-jobs",
                           "--max-walls", "--max-name-bytes"}) {
    for (const std::string v : {"-1", "18446744073709551616"}) {  // wrapped, saturated
      const auto r = start_expecting_refusal(std::string(flag) + " " + v);
      EXPECT_EQ(r.exit_code, 2) << flag << " " << v << "\n" << r.err;
      EXPECT_NE(r.err.find(std::string(flag) + ": must be a whole number in 0..18446744073709551615, got '" + v + "'"),
                std::string::npos)
          << r.err;
    }
  }
}

TEST(ServerFlags, TheInterruptedRunsBoundIsAtLeastOne) {
  for (const char* v : {"0", "-1", "1001", "x"}) {
    const auto r = start_expecting_refusal(std::string("--max-interrupted-runs ") + v);
    EXPECT_EQ(r.exit_code, 2) << v << "\n" << r.err;
    EXPECT_NE(r.err.find("--max-interrupted-runs"), std::string::npos) << r.err;
  }
}

TEST(ServerTls, IncompleteOrUnusableTlsFlagsAreUsageErrorsNamingTheFlagAndFile) {
  testing::TempDir tmp;
  ASSERT_TRUE(tmp.ok());
  const std::string d = tmp.path();
  ASSERT_TRUE(testing::make_certificates(d));
  write_file(d + "/empty.pem", "");
  write_file(d + "/junk.pem", "not a certificate\n");
  std::filesystem::create_directories(d + "/a-directory.pem");
  const std::string cert = " --tls-cert " + d + "/srv.pem", key = " --tls-key " + d + "/srv.key";
  struct Case {
    std::string args;
    std::vector<std::string> named;  // what stderr must name
  };
  const std::vector<Case> cases = {
      // Incomplete sets.
      {cert, {"--tls-cert", "--tls-key"}},
      {key, {"--tls-key", "--tls-cert"}},
      {" --tls-client-ca " + d + "/ca.pem", {"--tls-client-ca", "--tls-cert", "--tls-key"}},
      {key + " --tls-client-ca " + d + "/ca.pem", {"--tls-cert", "--tls-key"}},
      // Unreadable, empty, or not a PEM block of the right kind.
      {" --tls-cert " + d + "/missing.pem" + key, {"--tls-cert", d + "/missing.pem"}},
      {cert + " --tls-key " + d + "/missing.key", {"--tls-key", d + "/missing.key"}},
      {cert + key + " --tls-client-ca " + d + "/missing.pem", {"--tls-client-ca", d + "/missing.pem"}},
      {" --tls-cert " + d + "/a-directory.pem" + key, {"--tls-cert", d + "/a-directory.pem"}},
      {" --tls-cert " + d + "/empty.pem" + key, {"--tls-cert", d + "/empty.pem"}},
      {cert + " --tls-key " + d + "/empty.pem", {"--tls-key", d + "/empty.pem"}},
      {" --tls-cert " + d + "/srv.key" + key, {"--tls-cert", d + "/srv.key", "CERTIFICATE"}},
      {cert + " --tls-key " + d + "/srv.pem", {"--tls-key", d + "/srv.pem", "PRIVATE KEY"}},
      {cert + key + " --tls-client-ca " + d + "/junk.pem", {"--tls-client-ca", d + "/junk.pem"}},
      {cert + key + " --tls-client-ca " + d + "/ca.key", {"--tls-client-ca", d + "/ca.key"}},
  };
  for (const Case& c : cases) {
    const auto r = start_expecting_refusal(c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.err;
    for (const std::string& name : c.named) EXPECT_NE(r.err.find(name), std::string::npos) << c.args << "\n" << r.err;
  }
  // The environment variables are the same flags.
  const auto env = testing::run_command("IMPACTSIM_TLS_CLIENT_CA=" + d + "/ca.pem timeout 60 " + kServer +
                                        " --no-dds --listen 127.0.0.1:0 --store :memory:");
  EXPECT_EQ(env.exit_code, 2) << env.err;
  EXPECT_NE(env.err.find("--tls-client-ca"), std::string::npos) << env.err;
}

// Every --log-level shows its own messages and those of the more severe
// levels: a run that has one message of each kind (a usage error; the
// warning that a drain cancelled a running job; the startup lines; the
// jobs' states) shows four different sets.
TEST(ServerLog, EachLogLevelShowsItsMessagesAndTheMoreSevereOnes) {
  const std::vector<std::string> levels = {"error", "warn", "info", "debug"};
  for (std::size_t l = 0; l < levels.size(); ++l) {
    SCOPED_TRACE("--log-level " + levels[l]);
    const auto refused = start_expecting_refusal("--log-level " + levels[l] + " --tls-key /nonexistent.key");
    EXPECT_EQ(refused.exit_code, 2);
    EXPECT_NE(refused.err.find("impactsim-server: error: --tls-cert and --tls-key go together"), std::string::npos)
        << refused.err;

    testing::TempDir tmp;
    ASSERT_TRUE(tmp.ok());
    std::vector<std::string> args = kLongJobs;
    args.insert(args.end(), {"--no-dds", "--grace-period", "0", "--log-level", levels[l]});
    ServerProcess server(kServer, tmp.path(), args);
    ASSERT_TRUE(server.started()) << server.log();
    auto stub = v1::Simulation::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
    v1::SubmitScenarioRequest req;
    *req.mutable_scenario() = long_job();
    v1::Job job;
    {
      grpc::ClientContext c;
      ASSERT_TRUE(stub->SubmitScenario(&c, req, &job).ok());
    }
    for (int i = 0; i < 12000 && job.state() != v1::JOB_STATE_RUNNING; ++i) {
      grpc::ClientContext c;
      v1::GetJobRequest get;
      get.set_job_id(job.job_id());
      ASSERT_TRUE(stub->GetJob(&c, get, &job).ok());
      std::this_thread::sleep_for(10ms);
    }
    ASSERT_EQ(job.state(), v1::JOB_STATE_RUNNING);
    EXPECT_EQ(server.stop(SIGTERM), 0);
    const std::string log = server.log();
    const bool warn = l >= 1, info = l >= 2, debug = l >= 3;
    EXPECT_EQ(log.find("impactsim-server: warning: 1 running job(s) did not finish within the grace period") !=
                  std::string::npos, warn) << log;
    EXPECT_EQ(log.find("impactsim-server: listening on 127.0.0.1:") != std::string::npos, info) << log;
    EXPECT_EQ(log.find("impactsim-server: stopped") != std::string::npos, info) << log;
    EXPECT_EQ(log.find("impactsim-server: debug: job " + job.job_id() + " running") != std::string::npos, debug) << log;
    EXPECT_EQ(log.find("impactsim-server: debug: limits: ") != std::string::npos, debug) << log;
    if (!warn) {
      EXPECT_EQ(log, "") << "nothing at error level but errors";
    }
  }
}

// ---------------------------------------------------------------- memory

// The kernel's transparent huge page mode: "always", "madvise" or "never"
// (the bracketed word of /sys/kernel/mm/transparent_hugepage/enabled).
std::string thp_mode() {
  std::ifstream in("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto open = all.find('['), close = all.find(']');
  return open == std::string::npos || close == std::string::npos ? "" : all.substr(open + 1, close - open - 1);
}

// Mappings of a process that asked for transparent huge pages
// (MADV_HUGEPAGE: "hg" among their VmFlags in /proc/PID/smaps); -1 if unread.
int huge_page_mappings(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/smaps");
  if (!in) return -1;
  int count = 0;
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmFlags:", 0) == 0 && (line + " ").find(" hg ") != std::string::npos) ++count;
  return count;
}

// With jemalloc the server's heap asks for transparent huge pages (main.cpp:
// a result new in the cache faults in 2 MiB at a time, not 4 KiB), and
// MALLOC_CONF in the environment still has the last word. What is checked
// is the asking (madvise), which the kernel may or may not grant at once.
TEST(ServerMemory, TheHeapAsksForTransparentHugePagesUnlessMallocConfSaysOtherwise) {
#ifndef IMPACTSIM_WITH_JEMALLOC
  GTEST_SKIP() << "built without jemalloc (-DIMPACTSIM_JEMALLOC=OFF or a sanitizer build)";
#endif
  const std::string mode = thp_mode();
  if (mode != "always" && mode != "madvise") GTEST_SKIP() << "the kernel gives no transparent huge pages: " << mode;
  // Under "always" jemalloc has nothing to ask for (thp:always leaves the
  // system's setting alone there).
  if (mode == "always") GTEST_SKIP() << "the kernel gives huge pages to every mapping, asked for or not";
  for (const std::string conf : {"", "thp:default"}) {
    SCOPED_TRACE("MALLOC_CONF=" + conf);
    testing::TempDir tmp;
    ASSERT_TRUE(tmp.ok());
    ServerProcess server(kServer, tmp.path(), {"--no-dds"}, 0, {{"MALLOC_CONF", conf}});
    ASSERT_TRUE(server.started()) << server.log();
    const int asked = huge_page_mappings(server.pid());
    ASSERT_GE(asked, 0) << "no /proc/" << server.pid() << "/smaps";
    if (conf.empty()) {
      EXPECT_GT(asked, 0) << "no mapping of the heap asks for huge pages";
    } else {
      EXPECT_EQ(asked, 0) << "mappings that ask for huge pages with MALLOC_CONF=" << conf;
    }
    EXPECT_EQ(server.stop(SIGTERM), 0) << server.log();
  }
}

// ---------------------------------------------------------------- PostgreSQL

// The server on a PostgreSQL store: a PostgreSQL of the test's own, a fresh
// database per test.
class OnPostgres : public Fixture {
 protected:
  void SetUp() override {
    std::string error;
    pg_ = testing::PostgresServer::start(error);
    ASSERT_NE(pg_, nullptr) << error;
    uri_ = pg_->fresh_database();
    ASSERT_FALSE(uri_.empty());
  }
  void start_on_pg(std::vector<std::string> args = {}) {
    args.insert(args.end(), {"--no-dds", "--store", uri_});
    start(args);
  }
  void TearDown() override {
    Fixture::TearDown();  // the server first, then its database
    pg_.reset();
  }
  std::unique_ptr<testing::PostgresServer> pg_;
  std::string uri_;
};

TEST_F(OnPostgres, JobsAndResultsSurviveASigkillOfTheServer) {
  std::vector<std::string> args = kLongJobs;
  args.insert(args.end(), {"--lease-seconds", "2"});
  start_on_pg(args);
  EXPECT_NE(server_->log().find("store PostgreSQL "), std::string::npos) << server_->log();
  const v1::Scenario proposed = paper(core::Preset::proposed);
  const v1::Job finished = submit(proposed);
  EXPECT_EQ(watch_to_end(finished.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Result got = result(finished.job_id(), true);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(got.summary(), in_process(proposed).summary()));
  const std::string before = got.SerializeAsString();
  const v1::Job interrupted = submit(long_job());
  const std::string first_start = wait_for(interrupted.job_id(), v1::JOB_STATE_RUNNING).started_at().SerializeAsString();
  EXPECT_EQ(server_->stop(SIGKILL), 128 + SIGKILL);

  start_on_pg(args);  // the same database
  EXPECT_EQ(result(finished.job_id(), true).SerializeAsString(), before);
  // Its lease (2 s) expires and it runs again, claimed by the new server.
  v1::Job again;
  for (int i = 0; i < 3000; ++i) {
    again = get(interrupted.job_id());
    if (again.state() == v1::JOB_STATE_RUNNING && again.started_at().SerializeAsString() != first_start) break;
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_EQ(again.state(), v1::JOB_STATE_RUNNING);
  ASSERT_NE(again.started_at().SerializeAsString(), first_start) << "never claimed again";
  // Logged by the lease round that re-queued it, maybe just after a worker claimed it.
  for (int i = 0; i < 1000 && server_->log().find("went back to the queue") == std::string::npos; ++i)
    std::this_thread::sleep_for(10ms);
  EXPECT_NE(server_->log().find("went back to the queue"), std::string::npos) << server_->log();
  v1::CancelJobRequest cancel;
  cancel.set_job_id(interrupted.job_id());
  v1::Job resp;
  ASSERT_TRUE(stub_->CancelJob(ctx().get(), cancel, &resp).ok());
  wait_for(interrupted.job_id(), v1::JOB_STATE_CANCELLED);
  EXPECT_NE(submit(paper(core::Preset::baseline)).job_id(), finished.job_id());
}

// PostgreSQL restarted (a fast shutdown: every connection cut) while jobs
// run and finish: the server reconnects, its writes wait for the database,
// and every job ends SUCCEEDED with its in-process result, durably (they
// are all there after a SIGKILL of the server).
TEST_F(OnPostgres, APostgresRestartMidRunLosesNothing) {
  start_on_pg({"--max-paced-workers", "1"});
  // Paced (1.18 s simulated each at 10x real time, one at a time): the jobs
  // run for about 2.4 s, so that the restart falls among them.
  constexpr int kJobs = 20;
  std::vector<v1::Scenario> scenarios;
  std::vector<std::string> ids;
  for (int i = 0; i < kJobs; ++i) {
    core::Scenario s = core::paper_scenario(core::Preset::baseline);
    s.theta0[2] += i * 1e-9;
    s.simulation.sample_every = 10;
    scenarios.push_back(schema::to_proto(s));
    scenarios.back().mutable_stream()->set_realtime_factor(10);
    ids.push_back(submit(scenarios.back()).job_id());
    ASSERT_FALSE(ids.back().empty());
  }
  for (int i = 0; i < 12000 && get(ids[3]).state() != v1::JOB_STATE_SUCCEEDED; ++i) std::this_thread::sleep_for(5ms);
  std::string error;
  ASSERT_TRUE(pg_->restart(error)) << error;
  // To the nanosecond (TimeUtil::GetCurrentTime() has whole seconds here).
  const auto restarted = google::protobuf::util::TimeUtil::NanosecondsToTimestamp(
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count());
  int after_restart = 0;
  for (int i = 0; i < kJobs; ++i) {
    const v1::Job end = wait_for(ids[i], v1::JOB_STATE_SUCCEEDED);
    ASSERT_EQ(end.state(), v1::JOB_STATE_SUCCEEDED) << ids[i] << ": " << end.error();
    if (end.finished_at() > restarted) ++after_restart;
  }
  EXPECT_GT(after_restart, 0) << "no job finished after the restart: the test did not test it";
  EXPECT_EQ(server_->stop(SIGKILL), 128 + SIGKILL);
  start_on_pg();
  for (int i = 0; i < kJobs; ++i) {
    ASSERT_EQ(get(ids[i]).state(), v1::JOB_STATE_SUCCEEDED) << ids[i] << " was not durable";
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(result(ids[i], false).summary(),
                                                                   in_process(scenarios[i]).summary()))
        << ids[i];
  }
}

// A database that holds a submit up (another session's lock on the jobs
// table) answers UNAVAILABLE at --store-statement-timeout, naming the
// timeout (review: the submit waited as long as the lock, and INTERNAL was
// the answer when the database failed mid-submit); the retry with the same
// key, once the lock is gone, makes the one job. The lock holds 60 s at
// most: without the timeout the first submit would succeed then.
TEST_F(OnPostgres, ASubmitHeldUpByTheDatabaseIsUnavailableAtTheStatementTimeout) {
  start_on_pg({"--store-statement-timeout", "0.5"});
  v1::SubmitScenarioRequest req;
  *req.mutable_scenario() = paper(core::Preset::baseline);
  req.set_idempotency_key("held-up");
  {
    testing::HeldLock lock(uri_, "LOCK TABLE jobs IN EXCLUSIVE MODE", std::chrono::seconds(60));
    ASSERT_TRUE(lock.held());
    v1::Job job;
    const grpc::Status st = stub_->SubmitScenario(ctx().get(), req, &job);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAVAILABLE) << st.error_message();
    EXPECT_NE(st.error_message().find("statement timeout"), std::string::npos) << st.error_message();
  }
  v1::Job job;
  const grpc::Status st = stub_->SubmitScenario(ctx().get(), req, &job);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(watch_to_end(job.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  v1::ListJobsRequest list;
  v1::ListJobsResponse page;
  ASSERT_TRUE(stub_->ListJobs(ctx().get(), list, &page).ok());
  EXPECT_EQ(page.jobs_size(), 1) << "one job for the key";
}

TEST_F(OnPostgres, AnUnreachableDatabaseOrAPasswordInTheUriRefusesToStart) {
  const testing::ProcessResult down = testing::run_command(
      "timeout 60 " + kServer + " --no-dds --listen 127.0.0.1:0 --store postgresql://postgres@127.0.0.1:1/x");
  EXPECT_EQ(down.exit_code, 1) << down.err;
  EXPECT_NE(down.err.find("cannot open the store PostgreSQL 127.0.0.1:1/x"), std::string::npos) << down.err;
  const testing::ProcessResult password = testing::run_command(
      "timeout 60 " + kServer + " --no-dds --listen 127.0.0.1:0 --store postgresql://postgres:pw@127.0.0.1:" +
      std::to_string(pg_->port()) + "/postgres");
  EXPECT_EQ(password.exit_code, 1) << password.err;
  EXPECT_NE(password.err.find("carries a password"), std::string::npos) << password.err;
}

// ---------------------------------------------------------------- replicas

// Two or three servers on one PostgreSQL database: any replica answers for
// any job, and the queue is the database's.
class Replicas : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string error;
    pg_ = testing::PostgresServer::start(error);
    ASSERT_NE(pg_, nullptr) << error;
    uri_ = pg_->fresh_database();
    ASSERT_FALSE(uri_.empty());
  }
  void TearDown() override {
    servers_.clear();
    for (const std::string& d : dirs_) std::filesystem::remove_all(d);
    pg_.reset();
  }
  // Starts replica i (again, if it was stopped).
  void start(std::size_t i, std::vector<std::string> args = {}) {
    if (dirs_.size() <= i) dirs_.resize(i + 1), servers_.resize(i + 1), stubs_.resize(i + 1);
    if (dirs_[i].empty()) dirs_[i] = testing::make_temp_dir();
    args.insert(args.end(), {"--no-dds", "--store", uri_, "--log-level", "debug"});
    servers_[i] = std::make_unique<ServerProcess>(kServer, dirs_[i], args);
    ASSERT_TRUE(servers_[i]->started()) << servers_[i]->log();
    stubs_[i] = v1::Simulation::NewStub(
        grpc::CreateChannel(servers_[i]->address(), grpc::InsecureChannelCredentials()));
  }
  v1::Simulation::Stub& at(std::size_t i) { return *stubs_[i]; }
  static std::unique_ptr<grpc::ClientContext> ctx() {
    auto c = std::make_unique<grpc::ClientContext>();
    c->set_deadline(std::chrono::system_clock::now() + 120s);
    return c;
  }
  v1::Job get(std::size_t i, const std::string& id) {
    v1::GetJobRequest req;
    req.set_job_id(id);
    v1::Job job;
    const grpc::Status st = at(i).GetJob(ctx().get(), req, &job);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return job;
  }
  v1::Job wait_for(std::size_t i, const std::string& id, v1::JobState state) {
    v1::Job job;
    for (int k = 0; k < 12000; ++k) {
      job = get(i, id);
      if (job.state() == state) return job;
      std::this_thread::sleep_for(10ms);
    }
    ADD_FAILURE() << "job " << id << " never reached state " << state << " at replica " << i;
    return job;
  }
  // The result and the scenario it was run with, from replica i.
  v1::Result result(std::size_t i, const std::string& id, v1::Scenario* scenario = nullptr) {
    v1::GetResultRequest req;
    req.set_job_id(id);
    req.set_include_scenario(scenario != nullptr);
    auto c = ctx();
    auto reader = at(i).GetResult(c.get(), req);
    v1::ResultChunk chunk;
    v1::Result r;
    while (reader->Read(&chunk)) {
      if (chunk.has_summary()) *r.mutable_summary() = chunk.summary();
      if (chunk.has_scenario() && scenario) *scenario = chunk.scenario();
    }
    const grpc::Status st = reader->Finish();
    EXPECT_TRUE(st.ok()) << st.error_message();
    return r;
  }
  // How many jobs replica i's log says it claimed.
  int claims(std::size_t i) const {
    const std::string log = servers_[i]->log();
    int n = 0;
    for (std::size_t p = log.find(" claimed, running"); p != std::string::npos; p = log.find(" claimed, running", p + 1))
      ++n;
    return n;
  }

  std::unique_ptr<testing::PostgresServer> pg_;
  std::string uri_;
  std::vector<std::string> dirs_;
  std::vector<std::unique_ptr<ServerProcess>> servers_;
  std::vector<std::unique_ptr<v1::Simulation::Stub>> stubs_;
};

TEST_F(Replicas, AJobSubmittedAtAIsReadWatchedCancelledAndFetchedAtB) {
  start(0, kLongJobs);
  start(1, kLongJobs);
  const v1::Scenario proposed = paper(core::Preset::proposed);
  v1::SubmitScenarioRequest req;
  *req.mutable_scenario() = proposed;
  req.set_idempotency_key("once");
  v1::Job job;
  ASSERT_TRUE(at(0).SubmitScenario(ctx().get(), req, &job).ok());
  // The same key at the other replica is the same job.
  v1::Job again;
  ASSERT_TRUE(at(1).SubmitScenario(ctx().get(), req, &again).ok());
  EXPECT_EQ(again.job_id(), job.job_id());
  // Watched at B to its end.
  {
    v1::WatchJobRequest w;
    w.set_job_id(job.job_id());
    auto c = ctx();
    auto reader = at(1).WatchJob(c.get(), w);
    v1::JobUpdate u;
    v1::Job last;
    while (reader->Read(&u)) last = u.job();
    ASSERT_TRUE(reader->Finish().ok());
    EXPECT_EQ(last.state(), v1::JOB_STATE_SUCCEEDED);
  }
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(result(1, job.job_id()).summary(),
                                                                 in_process(proposed).summary()));
  // A long job submitted at A, cancelled at B, wherever it runs.
  *req.mutable_scenario() = long_job();
  req.clear_idempotency_key();
  v1::Job long_one;
  ASSERT_TRUE(at(0).SubmitScenario(ctx().get(), req, &long_one).ok());
  wait_for(1, long_one.job_id(), v1::JOB_STATE_RUNNING);
  // A waiting fetch at A follows it, wherever it runs, to its end.
  auto waiting_ctx = ctx();
  v1::GetResultRequest waiting_req;
  waiting_req.set_job_id(long_one.job_id());
  waiting_req.set_wait(true);
  auto waiting = at(0).GetResult(waiting_ctx.get(), waiting_req);
  v1::CancelJobRequest cancel;
  cancel.set_job_id(long_one.job_id());
  v1::Job resp;
  ASSERT_TRUE(at(1).CancelJob(ctx().get(), cancel, &resp).ok());
  const v1::Job cancelled = wait_for(0, long_one.job_id(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(cancelled.error(), "cancelled by request");
  {
    v1::ResultChunk chunk;
    ASSERT_TRUE(waiting->Read(&chunk));
    EXPECT_EQ(chunk.summary().end_reason(), v1::END_REASON_CANCELLED);
    while (waiting->Read(&chunk)) {
    }
    EXPECT_TRUE(waiting->Finish().ok());
  }
  // Both replicas list both jobs.
  for (std::size_t i : {0u, 1u}) {
    v1::ListJobsResponse list;
    ASSERT_TRUE(at(i).ListJobs(ctx().get(), v1::ListJobsRequest(), &list).ok());
    ASSERT_EQ(list.jobs_size(), 2) << i;
    EXPECT_EQ(list.jobs(0).job_id(), job.job_id());
    EXPECT_EQ(list.jobs(1).job_id(), long_one.job_id());
  }
}

// A 60-point sweep of paced points (one at a time per replica, 0.12 s each)
// submitted at A is run by all three replicas; B is SIGKILLed mid-sweep and
// its claimed points go back to the queue when their leases (2 s) expire:
// every point ends SUCCEEDED with the result of its in-process run.
TEST_F(Replicas, ASweepSubmittedAtOneIsRunByEveryReplicaAndSurvivesAKilledOne) {
  const std::vector<std::string> args = {"--lease-seconds", "2", "--max-paced-workers", "1", "--sweep-page-bytes",
                                         "1024"};
  for (std::size_t i = 0; i < 3; ++i) start(i, args);
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = paper(core::Preset::proposed);
  req.mutable_scenario()->mutable_stream()->set_realtime_factor(10);
  v1::SweepAxis* axis = req.add_axes();
  axis->set_path("controller.kappa");
  axis->set_start(1);
  axis->set_stop(60);
  axis->set_count(60);
  v1::Sweep sweep;
  ASSERT_TRUE(at(0).SubmitSweep(ctx().get(), req, &sweep).ok());
  ASSERT_EQ(sweep.rows_size(), 60);
  v1::GetSweepRequest get_sweep;
  get_sweep.set_sweep_id(sweep.sweep_id());
  for (int k = 0; k < 12000; ++k) {
    ASSERT_TRUE(at(2).GetSweep(ctx().get(), get_sweep, &sweep).ok());
    if (sweep.finished() >= 12) break;
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_GE(sweep.finished(), 12);
  // Killed while it holds a running point: the last one its log says it
  // claimed, still RUNNING.
  bool holding = false;
  for (int k = 0; k < 12000 && !holding; ++k) {
    const std::string log = servers_[1]->log();
    const std::size_t end = log.rfind(" claimed, running");
    const std::size_t start = end == std::string::npos ? end : log.rfind("debug: job ", end);
    if (start != std::string::npos) {
      const std::string id = log.substr(start + 11, end - start - 11);
      holding = get(0, id).state() == v1::JOB_STATE_RUNNING;
    }
    if (!holding) std::this_thread::sleep_for(5ms);
  }
  ASSERT_TRUE(holding) << "replica B never held a running point";
  ASSERT_EQ(servers_[1]->stop(SIGKILL), 128 + SIGKILL);
  for (int k = 0; k < 12000; ++k) {
    ASSERT_TRUE(at(2).GetSweep(ctx().get(), get_sweep, &sweep).ok());
    if (sweep.finished() == 60) break;
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_EQ(sweep.finished(), 60);
  // Pages with their rows alone, read from the database (1 KiB of jobs,
  // about two, per page here): rows 10 to 60, each once, with its job.
  int pages = 0;
  for (int from = 10; from < 60; ++pages) {
    v1::GetSweepRequest page_of = get_sweep;
    page_of.set_include_jobs(true);
    page_of.set_jobs_from(from);
    page_of.set_page_rows_only(true);
    v1::Sweep page;
    ASSERT_TRUE(at(2).GetSweep(ctx().get(), page_of, &page).ok());
    EXPECT_EQ(page.rows_from(), from);
    EXPECT_EQ(page.finished(), 60);
    ASSERT_GT(page.jobs_end(), from);
    ASSERT_LE(page.jobs_end(), 60);
    ASSERT_EQ(page.rows_size(), page.jobs_end() - from);
    for (int i = 0; i < page.rows_size(); ++i) {
      EXPECT_EQ(page.rows(i).job_id(), sweep.rows(from + i).job_id());
      EXPECT_TRUE(page.rows(i).has_job()) << "row " << from + i;
    }
    from = page.jobs_end();
  }
  EXPECT_GT(pages, 2) << "50 jobs in pages of 1 KiB";
  for (const v1::SweepRow& row : sweep.rows()) {
    ASSERT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED) << row.job_id();
    v1::Scenario ran;
    const v1::Result r = result(0, row.job_id(), &ran);
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(r.summary(), in_process(ran).summary()))
        << row.job_id();
  }
  for (std::size_t i = 0; i < 3; ++i) EXPECT_GT(claims(i), 0) << "replica " << i << " ran none of the sweep";
  EXPECT_TRUE(servers_[0]->log().find("went back to the queue") != std::string::npos ||
              servers_[2]->log().find("went back to the queue") != std::string::npos)
      << "B's claims were never re-queued (was it idle when killed?)";
}

// PostgreSQL restarted while two replicas run a sweep: both reconnect (the
// listener too) and every point ends SUCCEEDED with its in-process result.
TEST_F(Replicas, APostgresRestartMidSweepIsSurvivedByEveryReplica) {
  const std::vector<std::string> args = {"--lease-seconds", "5", "--max-paced-workers", "1"};
  for (std::size_t i = 0; i < 2; ++i) start(i, args);
  v1::SubmitSweepRequest req;
  *req.mutable_scenario() = paper(core::Preset::proposed);
  req.mutable_scenario()->mutable_stream()->set_realtime_factor(10);
  v1::SweepAxis* axis = req.add_axes();
  axis->set_path("controller.kappa");
  axis->set_start(1);
  axis->set_stop(24);
  axis->set_count(24);
  v1::Sweep sweep;
  ASSERT_TRUE(at(0).SubmitSweep(ctx().get(), req, &sweep).ok());
  v1::GetSweepRequest get_sweep;
  get_sweep.set_sweep_id(sweep.sweep_id());
  for (int k = 0; k < 12000; ++k) {
    ASSERT_TRUE(at(1).GetSweep(ctx().get(), get_sweep, &sweep).ok());
    if (sweep.finished() >= 4) break;
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_GE(sweep.finished(), 4);
  ASSERT_LT(sweep.finished(), 24) << "the sweep ended before the restart";
  std::string error;
  ASSERT_TRUE(pg_->restart(error)) << error;
  for (int k = 0; k < 12000; ++k) {
    const grpc::Status st = at(1).GetSweep(ctx().get(), get_sweep, &sweep);
    if (st.ok() && sweep.finished() == 24) break;
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_EQ(sweep.finished(), 24);
  for (const v1::SweepRow& row : sweep.rows()) {
    ASSERT_EQ(row.state(), v1::JOB_STATE_SUCCEEDED) << row.job_id();
    v1::Scenario ran;
    const v1::Result r = result(1, row.job_id(), &ran);
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(r.summary(), in_process(ran).summary()))
        << row.job_id();
  }
  for (std::size_t i = 0; i < 2; ++i) EXPECT_GT(claims(i), 0) << "replica " << i << " ran none of the sweep";
  // Review: the listener's connection printed PostgreSQL's FATAL line on
  // the server's stderr, without the server's prefix.
  for (std::size_t i = 0; i < 2; ++i) {
    std::istringstream lines(servers_[i]->log());
    for (std::string line; std::getline(lines, line);)
      EXPECT_NE(line.rfind("FATAL:", 0), 0u) << "replica " << i << ": " << line;
  }
}

}  // namespace
}  // namespace impactsim
