// impactctl's server commands as processes against a real impactsim-server.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cstdio>

#include <iterator>

#include <atomic>
#include <chrono>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>
#include <vector>

#include "impactsim/v1/service.grpc.pb.h"
#include "support/certificates.hpp"
#include "support/dds_domain.hpp"
#include "support/process.hpp"
#include "support/server_fixture.hpp"
#include "support/server_process.hpp"

namespace {

using namespace impactsim::testing::process_tests;

class Remote : public impactsim::testing::ServerFixture {};

TEST_F(Remote, RunPrintsTheSameSummaryAsSimulate) {
  const auto local = run_command(kCtl + " simulate " + kExamples + "/paper-proposed.yaml");
  const auto remote = ctl("run " + kExamples + "/paper-proposed.yaml");
  ASSERT_EQ(remote.exit_code, 0) << remote.err;
  // The remote summary is the local one with a job line in front.
  EXPECT_NE(remote.out.find(local.out), std::string::npos) << remote.out << "\n---\n" << local.out;
  EXPECT_NE(remote.out.find("job "), std::string::npos);
}

TEST_F(Remote, SubmitStatusWaitResultListCancel) {
  const auto submitted = ctl("submit " + kExamples + "/paper-baseline.yaml");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const std::string id = submitted.out.substr(0, submitted.out.find('\n'));
  ASSERT_FALSE(id.empty());
  const auto waited = ctl("wait " + id + " --quiet");
  EXPECT_EQ(waited.exit_code, 0) << waited.err;
  EXPECT_NE(waited.out.find("succeeded"), std::string::npos);
  EXPECT_NE(ctl("status " + id).out.find("succeeded"), std::string::npos);
  const auto result = ctl("result " + id);
  EXPECT_EQ(result.exit_code, 0);
  EXPECT_NE(result.out.find("135.351"), std::string::npos) << result.out;
  const auto json = ctl("result " + id + " --json --no-samples");
  EXPECT_NE(json.out.find("\"impulse\": 135.35"), std::string::npos) << json.out.substr(0, 400);
  EXPECT_NE(ctl("list").out.find(id), std::string::npos);
  EXPECT_NE(ctl("list --state succeeded").out.find(id), std::string::npos);
  EXPECT_EQ(ctl("list --state failed").out.find(id), std::string::npos);
  EXPECT_EQ(ctl("list --state bogus").exit_code, 2);

  // A long job, cancelled while it runs: wait exits 1.
  const auto long_job = ctl("submit - --set simulation.duration=20000 --set simulation.sample_every=10000",
                            "trajectory: {bang_bang: {acceleration: [3, -2]}}\ncontroller: {preset: baseline}\n");
  ASSERT_EQ(long_job.exit_code, 0) << long_job.err;
  const std::string long_id = long_job.out.substr(0, long_job.out.find('\n'));
  EXPECT_EQ(ctl("cancel " + long_id).exit_code, 0);
  const auto cancelled = ctl("wait " + long_id + " --quiet");
  EXPECT_EQ(cancelled.exit_code, 1);
  EXPECT_NE(cancelled.out.find("cancelled"), std::string::npos);
}

TEST_F(Remote, WaitTimesOutWithExitThree) {
  const auto long_job = ctl("submit - --set simulation.duration=20000 --set simulation.sample_every=10000",
                            "trajectory: {bang_bang: {acceleration: [3, -2]}}\ncontroller: {preset: baseline}\n");
  const std::string id = long_job.out.substr(0, long_job.out.find('\n'));
  const auto r = ctl("wait " + id + " --quiet --timeout 0.3");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("did not finish within"), std::string::npos) << r.err;
  ctl("cancel " + id);
}

TEST_F(Remote, RunGivesUpWaitingAtItsTimeoutAndLeavesTheJobRunning) {
  // Without a progress bar, run waits in GetResult itself (GetResultRequest.wait):
  // --timeout bounds that wait as it bounds a watch.
  const auto r = ctl("run - --quiet --timeout 0.3 --set simulation.duration=20000 --set simulation.sample_every=10000",
                     "trajectory: {bang_bang: {acceleration: [3, -2]}}\ncontroller: {preset: baseline}\n");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("did not finish within 0.3 s"), std::string::npos) << r.err;
  const auto running = ctl("list --state running");
  const std::string id = running.out.substr(0, running.out.find(' '));
  ASSERT_FALSE(id.empty()) << running.out;
  EXPECT_EQ(ctl("cancel " + id).exit_code, 0);
}

TEST_F(Remote, InvalidScenarioIsRejectedLocallyAndByTheServer) {
  auto r = ctl("submit -", "controller: {kappa: -1}\n");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("controller.kappa: must be >= 0"), std::string::npos) << r.err;
  // Over a server limit that the file itself does not break.
  std::filesystem::create_directories(dir_ + "/strict");
  ServerProcess strict2(kServer, dir_ + "/strict", {"--max-duration", "1"});
  ASSERT_TRUE(strict2.started()) << strict2.log();
  r = run_command(kCtl + " --server " + strict2.address() + " submit " + kExamples + "/paper-baseline.yaml");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("exceeds this server's limit of 1 s"), std::string::npos) << r.err;
}

TEST_F(Remote, PlotsAJobAndAScenarioRunOnTheServerAndTheResultCarriesItsScenario) {
  const auto submitted = ctl("submit " + kExamples + "/paper-baseline.yaml");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const std::string id = submitted.out.substr(0, submitted.out.find('\n'));
  ASSERT_EQ(ctl("wait " + id + " --quiet").exit_code, 0);
  const auto plotted = ctl("plot " + id + " -o " + dir_ + "/figs --json");
  ASSERT_EQ(plotted.exit_code, 0) << plotted.err;
  for (const char* f : {"-arm.svg", "-torque.svg", "-h.svg"}) {
    EXPECT_TRUE(std::filesystem::exists(dir_ + "/figs/" + id + f)) << f;
    EXPECT_NE(plotted.out.find(id + f), std::string::npos) << plotted.out;
  }
  // The job's result brings its scenario: `result --json` is plottable on its own.
  const auto json = ctl("result " + id + " --json --no-samples");
  EXPECT_NE(json.out.find("\"scenario\": {"), std::string::npos) << json.out.substr(0, 300);
  // A scenario FILE runs on the server; an unknown job is the server's NOT_FOUND.
  const auto run = ctl("plot " + kExamples + "/paper-proposed.yaml -o " + dir_ + " --set controller.preset=robust");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/paper-proposed-arm.svg"));
  const auto missing = ctl("plot j-does-not-exist -o " + dir_);
  EXPECT_EQ(missing.exit_code, 2) << missing.err;
  EXPECT_NE(missing.err.find("j-does-not-exist"), std::string::npos) << missing.err;
}

bool one_json_document(const std::string& text) {
  return run_command("python3 -c 'import json,sys; json.load(sys.stdin)'", text).exit_code == 0;
}

std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }

// Issue 15, bug 4: before, `list --json` printed objects one after another.
TEST_F(Remote, EveryJsonOutputOfTheServerCommandsIsOneJsonDocument) {
  const std::string file = kExamples + "/paper-baseline.yaml";
  const auto submitted = ctl("submit " + file + " --json");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  EXPECT_TRUE(one_json_document(submitted.out)) << submitted.out;
  const std::string id = first_line(ctl("submit " + file).out);
  for (const std::string& args : std::vector<std::string>{"wait " + id + " --quiet --json", "status " + id + " --json", "result " + id + " --json",
        "result " + id + " --json --no-samples", "list --json", "list --json --limit 1",
        "run " + file + " --quiet --json --no-samples", "health --json",
        "compare " + file + " --json --variants baseline,proposed", "sweep " + file + " --json --axis controller.kappa=0,100",
        "ci " + kExamples + "/ci-suite.yaml --json", "plot " + id + " -o " + dir_ + "/figs --json"}) {
    const auto r = ctl(args);
    EXPECT_EQ(r.exit_code, 0) << args << r.err;
    EXPECT_TRUE(one_json_document(r.out)) << args << ":\n" << r.out.substr(0, 400);
  }
  const auto listed = ctl("list --json");
  EXPECT_EQ(listed.out.rfind("{\"jobs\": [", 0), 0u) << listed.out.substr(0, 200);
}

// Issue 15, bug 7: before, --limit gave the oldest jobs and a line had no time.
TEST_F(Remote, ListShowsTheNewestJobsNewestFirstWithTheirSubmittedTime) {
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    ids.push_back(first_line(ctl("submit " + kExamples + "/paper-baseline.yaml").out));
    ASSERT_EQ(ctl("wait " + ids.back() + " --quiet").exit_code, 0);
  }
  const auto r = ctl("list --limit 2");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.find(ids[0]), std::string::npos) << r.out;
  const auto newest = r.out.find(ids[2]), middle = r.out.find(ids[1]);
  ASSERT_NE(newest, std::string::npos) << r.out;
  ASSERT_NE(middle, std::string::npos) << r.out;
  EXPECT_LT(newest, middle) << "newest first:\n" << r.out;
  EXPECT_NE(r.out.find("paper-baseline"), std::string::npos);
  EXPECT_NE(r.out.find("Z "), std::string::npos) << "the submitted time, UTC:\n" << r.out;
}

// Issue 15, bug 7: before, cancel printed the job as still running.
TEST_F(Remote, CancelPrintsTheStateTheServerReportsAfterTheRequest) {
  const auto long_job = ctl("submit - --set simulation.duration=20000 --set simulation.sample_every=10000",
                            "trajectory: {bang_bang: {acceleration: [3, -2]}}\ncontroller: {preset: baseline}\n");
  const std::string id = first_line(long_job.out);
  const auto r = ctl("cancel " + id);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("cancelled"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("running"), std::string::npos) << r.out;
  const std::string other = first_line(
      ctl("submit - --set simulation.duration=20000 --set simulation.sample_every=10000",
          "trajectory: {bang_bang: {acceleration: [3, -2]}}\ncontroller: {preset: baseline}\n").out);
  const auto json = ctl("cancel " + other + " --json");
  EXPECT_EQ(json.exit_code, 0) << json.err;
  EXPECT_TRUE(one_json_document(json.out)) << json.out;
  EXPECT_NE(json.out.find("\"state\": \"cancelled\""), std::string::npos) << json.out;
}

// Issue 15, bug 5: before, an unknown id made watch wait forever.
TEST_F(Remote, WatchOnAnUnknownJobEndsAtOnce) {
  const auto r = ctl("watch j-no-such-job --quiet");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("no job j-no-such-job"), std::string::npos) << r.err;
}

// Issue 15, bug 5: before, `watch --all --jobs 1` counted a job that had
// ended before it started (its last status is kept for late joiners) and
// exited 0 at once. A DDS domain of this test's own keeps other processes' jobs out.
TEST(RemoteWatch, FinishedJobsOfBeforeTheWatchAreNotCounted) {
  const std::string dir = impactsim::testing::make_temp_dir();
  const int domain = impactsim::testing::reserve_dds_domain();
  {
    ServerProcess server(kServer, dir, {"--dds-domain", std::to_string(domain)});
    ASSERT_TRUE(server.started()) << server.log();
    const std::string s = kCtl + " --server " + server.address() + " ";
    const std::string id = first_line(run_command(s + "submit " + kExamples + "/paper-baseline.yaml").out);
    ASSERT_EQ(run_command(s + "wait " + id + " --quiet").exit_code, 0);
    const auto r = run_command(s + "watch --all --jobs 1 --timeout 3 --quiet --dds-domain " + std::to_string(domain));
    EXPECT_EQ(r.exit_code, 3) << "no job ended while watching:\n" << r.out << r.err;
    EXPECT_EQ(r.out.find(id), std::string::npos) << r.out;
    // --finished asks for them.
    const auto done = run_command(s + "watch --all --finished --jobs 1 --timeout 30 --quiet --dds-domain " +
                                  std::to_string(domain));
    EXPECT_EQ(done.exit_code, 0) << done.out << done.err;
    EXPECT_NE(done.out.find(id + " succeeded"), std::string::npos) << done.out;
    // `watch JOB` of that finished job still reports it: it is the job asked for.
    const auto one = run_command(s + "watch " + id + " --timeout 30 --quiet --dds-domain " + std::to_string(domain));
    EXPECT_EQ(one.exit_code, 0) << one.out << one.err;
    EXPECT_NE(one.out.find(id + " succeeded"), std::string::npos) << one.out;
  }
  std::filesystem::remove_all(dir);
}

// Review: a watch interrupted before its job ended exited 0, so that
// `watch $id && next` went on after a Ctrl-C. It says so and exits 128 + the
// signal; a bad TLS set is a usage error for watch too, as for every other
// command that reaches a server.
TEST(RemoteWatch, AWatchInterruptedBeforeItsJobEndsIsNotASuccess) {
  const std::string dir = impactsim::testing::make_temp_dir();
  const int domain = impactsim::testing::reserve_dds_domain();
  {
    ServerProcess server(kServer, dir, {"--dds-domain", std::to_string(domain)});
    ASSERT_TRUE(server.started()) << server.log();
    const std::string s = kCtl + " --server " + server.address() + " ";
    // Paced: ~12 s of wall time for the paper's 1.18 s.
    const std::string id = first_line(
        run_command(s + "submit " + kExamples + "/paper-baseline.yaml --set stream.realtime_factor=0.1").out);
    ASSERT_FALSE(id.empty());
    const auto r = run_command("timeout --preserve-status -s INT 2 " + s + "watch " + id +
                               " --quiet --timeout 60 --dds-domain " + std::to_string(domain));
    EXPECT_EQ(r.exit_code, 128 + 2) << r.out << r.err;
    EXPECT_NE(r.err.find("interrupted (signal 2) before job " + id + " ended"), std::string::npos) << r.err;
    const auto tls = run_command(kCtl + " --server " + server.address() + " --tls-cert " + dir +
                                 "/none.pem watch " + id + " --timeout 3");
    EXPECT_EQ(tls.exit_code, 2) << tls.err;
    EXPECT_NE(tls.err.find("--tls-cert"), std::string::npos) << tls.err;
    run_command(s + "cancel " + id);
  }
  std::filesystem::remove_all(dir);
}

// Review: a remote compare's variant the server refused said only
// "rejected by the server" in its JUnit report; it says why, as --local's.
TEST_F(Remote, ARefusedVariantsJunitErrorSaysWhy) {
  const std::string junit = ::testing::TempDir() + "/remote-refused-variant.xml";
  const auto r = ctl("compare " + kExamples + "/paper-baseline.yaml --variants 'baseline,baseline+controller.kappa=-1' "
                     "--junit " + junit);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  std::ifstream in(junit);
  const std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(xml.find("rejected by the server: invalid scenario:\ncontroller.kappa: must be &gt;= 0, got -1"),
            std::string::npos)
      << xml;
  std::remove(junit.c_str());
}

// Issue 15, bug 1 through the server.
TEST_F(Remote, AFailedJobWithExpectationsExitsOne) {
  const auto r = ctl("run " + kExamples + "/paper-baseline.yaml --quiet --set 'initial.theta_deg=[0,0,0]' "
                     "--set 'walls[0].point=[3.5,0.6]' --expect 'impulse < 5'");
  EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
  const auto cmp = ctl("compare " + kExamples + "/paper-baseline.yaml --variants baseline "
                       "--set 'initial.theta_deg=[0,0,0]' --set 'walls[0].point=[3.5,0.6]' --expect 'impulse < 5'");
  EXPECT_EQ(cmp.exit_code, 1) << cmp.out << cmp.err;
}

// A case over --case-timeout on the server: its job is cancelled, the case is a JUnit timeout error.
TEST_F(Remote, CiCancelsACaseOverItsTimeout) {
  const std::string scenario = dir_ + "/long.yaml";
  std::ofstream(scenario) << "trajectory: {bang_bang: {acceleration: [3, -2]}}\ncontroller: {preset: baseline}\n"
                             "simulation: {duration: 20000, sample_every: 10000}\n";
  const std::string suite = dir_ + "/suite.yaml";
  std::ofstream(suite) << "cases:\n  - {name: long, scenario: long.yaml}\n";
  const auto r = ctl("ci " + suite + " --case-timeout 0.5 --junit " + dir_ + "/out/junit.xml");
  EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
  std::ifstream in(dir_ + "/out/junit.xml");
  const std::string xml{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  EXPECT_NE(xml.find("type=\"timeout\""), std::string::npos) << xml;
  const auto listed = ctl("list --state cancelled");
  EXPECT_NE(listed.out.find("cancelled"), std::string::npos) << "the job was cancelled:\n" << listed.out;
}

// A job cancelled while ci, sweep, compare or result waits for it (by a
// client, here, or by a server's shutdown) is a partial run: exit 1 and a
// JUnit error, never a pass of the expectations on the part it ran.
TEST_F(Remote, ACancelledJobIsNeverAPass) {
  std::ofstream(dir_ + "/long.yaml") << "trajectory: {bang_bang: {acceleration: [3, -2]}}\n"
                                        "controller: {preset: baseline}\n"
                                        "simulation: {duration: 20000, sample_every: 10000}\n";
  std::ofstream(dir_ + "/suite.yaml") << "cases:\n  - {name: long, scenario: long.yaml, expect: ['impact_count >= 0']}\n";
  // Runs `args`, cancelling every job that runs meanwhile, until it ends.
  std::vector<std::string> cancelled;
  auto run_cancelling = [&](const std::string& args) {
    std::atomic<bool> done{false};
    impactsim::testing::ProcessResult r;
    std::thread command([&] {
      r = ctl(args);
      done = true;
    });
    while (!done) {
      std::istringstream running(ctl("list --state running").out);
      for (std::string line; std::getline(running, line);) {
        const std::string id = line.substr(0, line.find(' '));
        if (!id.empty() && ctl("cancel " + id).exit_code == 0) cancelled.push_back(id);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    command.join();
    return r;
  };
  const auto ci = run_cancelling("ci " + dir_ + "/suite.yaml --junit " + dir_ + "/junit.xml");
  EXPECT_EQ(ci.exit_code, 1) << ci.out << ci.err;
  EXPECT_NE(ci.out.find("cancelled at t = "), std::string::npos) << ci.out;
  std::ifstream in(dir_ + "/junit.xml");
  const std::string xml{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  EXPECT_NE(xml.find("type=\"cancelled\""), std::string::npos) << xml;
  const auto sweep = run_cancelling("sweep " + dir_ + "/long.yaml --axis simulation.dt=0.001,0.0005 --expect 'impact_count >= 0'");
  EXPECT_EQ(sweep.exit_code, 1) << sweep.out << sweep.err;
  const auto compare = run_cancelling("compare " + dir_ + "/long.yaml --variants baseline,min_norm");
  EXPECT_EQ(compare.exit_code, 1) << compare.out << compare.err;
  ASSERT_GE(std::set<std::string>(cancelled.begin(), cancelled.end()).size(), 3u);  // a job of each command at least
  const auto result = ctl("result " + cancelled.front());
  EXPECT_EQ(result.exit_code, 1) << result.out << result.err;
  EXPECT_NE(result.out.find("cancelled at t = "), std::string::npos) << result.out;
}

// --strict on the server commands: a warning is exit 1 naming it (a torque
// limit of 1 N·m is exceeded by any run).
TEST_F(Remote, StrictTurnsAWarningIntoExitOne) {
  const std::string file = kExamples + "/paper-baseline.yaml --set 'controller.torque_limit=[1,1,1]'";
  const auto plain = ctl("run " + file + " --quiet");
  EXPECT_EQ(plain.exit_code, 0) << plain.err;
  EXPECT_NE(plain.out.find("torque_limit: "), std::string::npos) << plain.out;
  const auto strict = ctl("run " + file + " --quiet --strict");
  EXPECT_EQ(strict.exit_code, 1);
  EXPECT_NE(strict.err.find("--strict: warning torque_limit"), std::string::npos) << strict.err;
  const std::string id = first_line(plain.out).substr(16, first_line(plain.out).find(' ', 16) - 16);
  EXPECT_EQ(ctl("result " + id + " --strict").exit_code, 1) << id;
}

TEST_F(Remote, HealthSaysServing) {
  const auto r = ctl("health");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("SERVING"), std::string::npos);
  const auto json = ctl("health --json");
  EXPECT_EQ(json.exit_code, 0) << json.err;
  EXPECT_EQ(json.out, "{\"server\": \"" + server_->address() + "\", \"status\": \"SERVING\"}\n");
}

TEST_F(Remote, CiSuiteAndExpectationsThroughTheServer) {
  const std::string junit = dir_ + "/report.xml";
  const auto r = ctl("ci " + kExamples + "/ci-suite.yaml --junit " + junit);
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("4 passed, 0 failed"), std::string::npos) << r.out;
  EXPECT_TRUE(std::filesystem::exists(junit));
  const auto failing = ctl("run " + kExamples + "/paper-baseline.yaml --quiet --expect 'impulse < 70'");
  EXPECT_EQ(failing.exit_code, 4);
  EXPECT_NE(failing.err.find("impulse = 135.351"), std::string::npos) << failing.err;
}

}  // namespace
