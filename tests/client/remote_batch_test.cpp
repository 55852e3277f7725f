// compare and sweep on servers: through SubmitSweep, and spread by the client over a list of servers.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <regex>
#include <thread>

#include "impactsim/v1/service.grpc.pb.h"
#include "remote.hpp"
#include "support/certificates.hpp"
#include "support/postgres.hpp"
#include "support/process.hpp"
#include "support/server_fixture.hpp"
#include "support/server_process.hpp"

namespace {

using namespace impactsim::testing::process_tests;


class Remote : public impactsim::testing::ServerFixture {};

// Polled soon while nothing has finished (2 ms, growing to 50 with the
// wait), then at a quarter of what the rate says is left, within 5-100 ms.
TEST(SweepPolls, SoonAtFirstThenByTheRate) {
  using std::chrono::milliseconds;
  EXPECT_EQ(impactsim::client::sweep_poll_interval(milliseconds(0), 0, 1), milliseconds(2));
  EXPECT_EQ(impactsim::client::sweep_poll_interval(milliseconds(40), 0, 1), milliseconds(10));
  EXPECT_EQ(impactsim::client::sweep_poll_interval(milliseconds(5000), 0, 1000), milliseconds(50));
  // 100 of 1000 in 400 ms: 3.6 s left, polled every 100 ms; 999 of 1000: 5 ms.
  EXPECT_EQ(impactsim::client::sweep_poll_interval(milliseconds(400), 100, 1000), milliseconds(100));
  EXPECT_EQ(impactsim::client::sweep_poll_interval(milliseconds(400), 500, 1000), milliseconds(100));
  EXPECT_EQ(impactsim::client::sweep_poll_interval(milliseconds(400), 900, 1000), milliseconds(11));
  EXPECT_EQ(impactsim::client::sweep_poll_interval(milliseconds(400), 999, 1000), milliseconds(5));
}

TEST_F(Remote, CompareAndSweepThroughTheServerMatchLocal) {
  const auto local = run_command(kCtl + " compare --local " + kExamples + "/paper-proposed.yaml");
  const auto remote = ctl("compare " + kExamples + "/paper-proposed.yaml");
  ASSERT_EQ(remote.exit_code, 0) << remote.err;
  EXPECT_EQ(remote.out, local.out);
  const std::string axes = " --axis simulation.dt=0.0005,0.001 --axis controller.kappa=0:10000:3";
  const auto local_sweep = run_command(kCtl + " sweep --local " + kExamples + "/paper-proposed.yaml" + axes);
  const auto remote_sweep = ctl("sweep " + kExamples + "/paper-proposed.yaml" + axes);
  ASSERT_EQ(remote_sweep.exit_code, 0) << remote_sweep.err;
  EXPECT_EQ(remote_sweep.out, local_sweep.out);
}

// The note that the file's explicit preset fields override each preset an
// axis sets: through a server as with --local.
std::string preset_axis() {
  return " sweep " + kExamples + "/paper-proposed.yaml --set controller.kappa_mode=fixed" +
         " --axis controller.preset=proposed,robust";
}
const std::string kPresetNote = "note: the scenario sets controller.kappa_mode explicitly, which overrides what "
                                "each preset decides";

TEST_F(Remote, AGridSweepOverPresetsNotesTheFilesPresetFields) {
  const auto local = run_command(kCtl + preset_axis() + " --local");
  ASSERT_EQ(local.exit_code, 0) << local.err;
  EXPECT_NE(local.err.find(kPresetNote), std::string::npos) << local.err;
  const auto remote = ctl(preset_axis().substr(1));
  ASSERT_EQ(remote.exit_code, 0) << remote.err;
  EXPECT_NE(remote.err.find(kPresetNote), std::string::npos) << remote.err;
  EXPECT_EQ(remote.out, local.out);
}

// A sweep whose finished jobs come back a few per GetSweep (the server's
// smallest page, 1 KiB, about two jobs): the client reads every page, as
// the sweep runs and after, and prints what --local prints.
TEST(RemotePages, ASweepReadInSmallPagesPrintsWhatLocalPrints) {
  const std::string dir = impactsim::testing::make_temp_dir();
  {
    ServerProcess server(kServer, dir, {"--no-dds", "--sweep-page-bytes", "1024"});
    ASSERT_TRUE(server.started()) << server.log();
    const std::string args = " sweep " + kExamples + "/paper-baseline.yaml --set simulation.sample_every=1000" +
                             " --axis controller.kappa=0:10000:200";
    const auto local = run_command(kCtl + args + " --local");
    const auto remote = run_command(kCtl + " --server " + server.address() + args);
    ASSERT_EQ(remote.exit_code, 0) << remote.err;
    EXPECT_EQ(remote.out, local.out);
    EXPECT_EQ(std::count(remote.out.begin(), remote.out.end(), '\n'), 201) << "a header and 200 rows";
  }
  std::filesystem::remove_all(dir);
  // Outside its range the flag is refused by name.
  const std::string bad_dir = impactsim::testing::make_temp_dir();
  const auto bad = run_command(kServer + " --listen 127.0.0.1:0 --store " + bad_dir + "/jobs.db --no-dds --sweep-page-bytes 100");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE((bad.out + bad.err).find("--sweep-page-bytes"), std::string::npos) << bad.out << bad.err;
  std::filesystem::remove_all(bad_dir);
}

// A server whose retention keeps no finished job (--retain-bytes 1) deletes
// a sweep's jobs before the client reads them: the sweep fails with exit 1,
// naming the first row it could not read, its job and the cause, instead of
// "no job" and the exit code of an invalid input.
TEST(RemotePages, ASweepWhoseJobsRetentionDeletedBeforeTheyWereReadSaysSo) {
  const std::string dir = impactsim::testing::make_temp_dir();
  {
    ServerProcess server(kServer, dir, {"--no-dds", "--retain-bytes", "1"});
    ASSERT_TRUE(server.started()) << server.log();
    const auto r = run_command(kCtl + " --server " + server.address() + " sweep " + kExamples +
                               "/paper-baseline.yaml --set simulation.sample_every=1000" +
                               " --axis controller.kappa=0:10000:20");
    EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
    // Most often row 0: a job is deleted as soon as its end is stored.
    EXPECT_TRUE(std::regex_search(r.err, std::regex(R"(sweep \S+, row [0-9]+ \(controller\.kappa=[^)]+\): its job )")))
        << r.err;
    EXPECT_NE(r.err.find("was deleted by the server's retention before it was read"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("--retain-jobs, --retain-bytes or --retain-seconds is tighter than this sweep"),
              std::string::npos)
        << r.err;
  }
  std::filesystem::remove_all(dir);
}

// Monte Carlo trials: the server draws them (SubmitSweep's random) with the
// same code as --local, so the statistics and every trial's row match bit
// for bit (the CSV has every number to 17 digits).
TEST_F(Remote, MonteCarloTrialsOnTheServerAreTheLocalOnes) {
  const std::string dir = impactsim::testing::make_temp_dir();
  const std::string args = " sweep " + kExamples +
                           "/paper-proposed.yaml --set controller.preset=robust --random 24 --seed 11"
                           " --perturb 'initial.theta_deg=±0.01' --perturb 'walls[0].point[0]=±0.005'"
                           " --perturb 'walls[0].restitution=±0.05' --perturb 'arm.links[*].mass=±2%' --csv ";
  const auto local = run_command(kCtl + " " + args.substr(1).insert(5, " --local") + dir + "/local.csv");
  ASSERT_EQ(local.exit_code, 0) << local.err;
  const auto remote = ctl(args.substr(1) + dir + "/remote.csv");
  ASSERT_EQ(remote.exit_code, 0) << remote.err;
  EXPECT_EQ(remote.out, local.out);
  EXPECT_NE(local.out.find("with an impact    24/24"), std::string::npos) << local.out;
  auto read = [](const std::string& path) {
    std::ifstream in(path);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  };
  EXPECT_EQ(read(dir + "/remote.csv"), read(dir + "/local.csv"));
  EXPECT_NE(read(dir + "/local.csv").find("trial,initial.theta_deg,walls[0].point[0],walls[0].restitution,"
                                          "arm.links[0].mass"),
            std::string::npos);
  // A bad perturbation is refused by the server naming it.
  const auto bad = ctl("sweep " + kExamples + "/paper-proposed.yaml --random 5 --perturb 'walls[0].nope=±1'");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("random.perturb[0]: walls[0].nope: unknown field"), std::string::npos) << bad.err;
  const auto both = ctl("sweep " + kExamples + "/paper-proposed.yaml --random 5 --axis controller.kappa=1,2");
  EXPECT_EQ(both.exit_code, 2);
  EXPECT_NE(both.err.find("not both"), std::string::npos) << both.err;
  std::filesystem::remove_all(dir);
}

// A grid with an invalid point: one server refuses it whole (exit 2, the
// point named) and --junit still gets its report, as --local's run does
// (review: no report was written on this path).
TEST_F(Remote, AGridRefusedForAnInvalidPointStillWritesItsJunitReport) {
  const std::string junit = dir_ + "/out/junit.xml";
  const auto r = ctl("sweep " + kExamples + "/paper-proposed.yaml --axis walls[0].restitution=0.9,1.5 "
                     "--expect 'impulse < 100' --junit " + junit);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("walls[0].restitution"), std::string::npos) << r.err;
  std::ifstream in(junit);
  const std::string xml{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  EXPECT_NE(xml.find("type=\"invalid\""), std::string::npos) << xml;
  EXPECT_NE(xml.find("refused by the server"), std::string::npos) << xml;
  const auto local = run_command(kCtl + " sweep --local " + kExamples + "/paper-proposed.yaml "
                                 "--axis walls[0].restitution=0.9,1.5 --expect 'impulse < 100' --junit " + dir_ +
                                 "/out/local.xml");
  EXPECT_EQ(local.exit_code, 2) << local.err;
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/out/local.xml"));
}

class ScaleOut : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = impactsim::testing::make_temp_dir();
    for (int i = 0; i < 3; ++i) {
      const std::string d = dir_ + "/s" + std::to_string(i);
      std::filesystem::create_directories(d);
      servers_.push_back(std::make_unique<ServerProcess>(
          kServer, d, std::vector<std::string>{"--no-dds", "--workers", "1"}));
      ASSERT_TRUE(servers_.back()->started()) << servers_.back()->log();
    }
  }
  void TearDown() override {
    servers_.clear();
    std::filesystem::remove_all(dir_);
  }
  std::string target() const {
    std::string t = "ipv4:";
    for (std::size_t i = 0; i < servers_.size(); ++i) t += (i ? "," : "") + servers_[i]->address();
    return t;
  }
  std::string dir_;
  std::vector<std::unique_ptr<ServerProcess>> servers_;
};

int csv_rows(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  int n = -1;  // the header
  while (std::getline(in, line)) ++n;
  return n;
}

TEST_F(ScaleOut, SixtyJobSweepSpreadsOverThreeServers) {
  const std::string csv = dir_ + "/sweep.csv";
  const auto r = run_command(kCtl + " --server " + target() + " sweep " + kExamples +
                             "/paper-baseline.yaml --axis controller.kappa=0:10000:60 --csv " + csv);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(csv_rows(csv), 60);
  EXPECT_EQ(r.out.find("invalid"), std::string::npos);
  for (const auto& s : servers_)
    EXPECT_NE(r.err.find(s->address() + "=20"), std::string::npos) << r.err;
}

TEST_F(ScaleOut, AGridSweepOverPresetsNotesTheFilesPresetFields) {
  const auto r = run_command(kCtl + " --server " + target() + preset_axis());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find(kPresetNote), std::string::npos) << r.err;
}

TEST_F(ScaleOut, MonteCarloTrialsSpreadOverThreeServersAreTheLocalOnes) {
  const std::string args = " sweep " + kExamples +
                           "/paper-baseline.yaml --random 30 --seed 4 --perturb 'walls[0].restitution=±0.05'"
                           " --perturb 'arm.links[*].mass=±2%' --csv ";
  const auto local = run_command(kCtl + " sweep --local" + args.substr(6) + dir_ + "/local.csv");
  ASSERT_EQ(local.exit_code, 0) << local.err;
  const auto r = run_command(kCtl + " --server " + target() + args + dir_ + "/spread.csv");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, local.out);
  auto read = [](const std::string& path) {
    std::ifstream in(path);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  };
  EXPECT_EQ(read(dir_ + "/spread.csv"), read(dir_ + "/local.csv"));
  for (const auto& s : servers_) EXPECT_NE(r.err.find(s->address() + "=10"), std::string::npos) << r.err;
}

TEST_F(ScaleOut, ASweepSurvivesAServerDyingMidway) {
  const std::string csv = dir_ + "/sweep.csv";
  // Paced jobs (0.25 s each) so that the sweep is still running when one
  // server is killed.
  const std::string cmd = kCtl + " --server " + target() + " sweep " + kExamples +
                          "/paper-baseline.yaml --set stream.realtime_factor=5 --axis controller.kappa=0:10000:30 --csv " +
                          csv;
  std::thread killer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
    servers_[1]->stop(SIGKILL);
  });
  const auto r = run_command(cmd);
  killer.join();
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(csv_rows(csv), 30) << "every point has a result";
  EXPECT_NE(r.err.find("(stopped answering)"), std::string::npos) << r.err;
  EXPECT_EQ(r.out.find("invalid"), std::string::npos) << r.out;
}

TEST_F(ScaleOut, OtherCommandsStayOnOneServerOfAList) {
  // run = submit + watch + result: all on the same server, whatever the list.
  const auto r = run_command(kCtl + " --server " + target() + " run " + kExamples + "/paper-baseline.yaml --quiet");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("135.351"), std::string::npos);
}

// impactctl against a replica set on one PostgreSQL: each command may reach
// either replica (as through a Service), and every command sees the same
// jobs; a sweep and a compare through the replica list print what --local
// prints.
class OnReplicas : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string error;
    pg_ = impactsim::testing::PostgresServer::start(error);
    ASSERT_NE(pg_, nullptr) << error;
    const std::string uri = pg_->fresh_database();
    ASSERT_FALSE(uri.empty());
    dir_ = impactsim::testing::make_temp_dir();
    for (int i = 0; i < 2; ++i) {
      const std::string d = dir_ + "/r" + std::to_string(i);
      std::filesystem::create_directories(d);
      replicas_.push_back(std::make_unique<ServerProcess>(
          kServer, d,
          std::vector<std::string>{"--no-dds", "--workers", "1", "--max-duration", "100000", "--max-steps", "1e9",
                                   "--sweep-page-bytes", "1024", "--store", uri}));
      ASSERT_TRUE(replicas_.back()->started()) << replicas_.back()->log();
    }
  }
  void TearDown() override {
    replicas_.clear();  // the servers first, then their database
    pg_.reset();
    std::filesystem::remove_all(dir_);
  }
  impactsim::testing::ProcessResult at(int replica, const std::string& args) {
    return run_command(kCtl + " --server " + replicas_[static_cast<std::size_t>(replica)]->address() + " " + args);
  }
  std::unique_ptr<impactsim::testing::PostgresServer> pg_;
  std::string dir_;
  std::vector<std::unique_ptr<ServerProcess>> replicas_;
};

TEST_F(OnReplicas, EveryCommandAtEitherReplicaSeesTheSameJobs) {
  const auto submitted = at(0, "submit " + kExamples + "/paper-baseline.yaml");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const std::string id = submitted.out.substr(0, submitted.out.find('\n'));
  ASSERT_FALSE(id.empty());
  const auto waited = at(1, "wait " + id + " --quiet");
  EXPECT_EQ(waited.exit_code, 0) << waited.err;
  EXPECT_NE(waited.out.find("succeeded"), std::string::npos) << waited.out;
  const auto result = at(1, "result " + id);
  EXPECT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("135.351"), std::string::npos) << result.out;
  EXPECT_EQ(at(0, "result " + id).out, result.out) << "either replica, the same result";
  EXPECT_NE(at(1, "list").out.find(id), std::string::npos);
  // A cancel at one replica of a job the other may be running.
  const auto long_job = run_command(kCtl + " --server " + replicas_[1]->address() +
                                        " submit - --set simulation.duration=20000 --set simulation.sample_every=10000",
                                    "trajectory: {bang_bang: {acceleration: [3, -2]}}\ncontroller: {preset: baseline}\n");
  ASSERT_EQ(long_job.exit_code, 0) << long_job.err;
  const std::string long_id = long_job.out.substr(0, long_job.out.find('\n'));
  EXPECT_EQ(at(0, "cancel " + long_id).exit_code, 0);
  const auto cancelled = at(0, "wait " + long_id + " --quiet");
  EXPECT_EQ(cancelled.exit_code, 1);
  EXPECT_NE(cancelled.out.find("cancelled"), std::string::npos) << cancelled.out;
  // A sweep submitted at one replica (SubmitSweep: its points run at both)
  // and read back in pages of about two jobs from the database: what
  // --local prints.
  const std::string points = " --axis controller.kappa=0:10000:12";
  const auto local_points = run_command(kCtl + " sweep --local " + kExamples + "/paper-baseline.yaml" + points);
  const auto at_one = at(0, "sweep " + kExamples + "/paper-baseline.yaml" + points);
  ASSERT_EQ(at_one.exit_code, 0) << at_one.err;
  EXPECT_EQ(at_one.out, local_points.out);
  // A sweep and a compare through the list of replicas: what --local prints.
  const std::string target = "ipv4:" + replicas_[0]->address() + "," + replicas_[1]->address();
  const std::string axes = " --axis simulation.dt=0.0005,0.001 --axis controller.kappa=0:10000:3";
  const auto local_sweep = run_command(kCtl + " sweep --local " + kExamples + "/paper-proposed.yaml" + axes);
  const auto sweep = run_command(kCtl + " --server " + target + " sweep " + kExamples + "/paper-proposed.yaml" + axes);
  ASSERT_EQ(sweep.exit_code, 0) << sweep.err;
  EXPECT_EQ(sweep.out, local_sweep.out);
  const auto local_compare = run_command(kCtl + " compare --local " + kExamples + "/paper-proposed.yaml");
  const auto compare = run_command(kCtl + " --server " + target + " compare " + kExamples + "/paper-proposed.yaml");
  ASSERT_EQ(compare.exit_code, 0) << compare.err;
  EXPECT_EQ(compare.out, local_compare.out);
}

}  // namespace
