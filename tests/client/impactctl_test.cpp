// impactctl as a process: argument parsing, exit codes, stdin.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <iterator>

#include "support/process.hpp"

namespace {

using impactsim::testing::run_command;

const std::string kCtl = IMPACTCTL_PATH;
const std::string kExamples = IMPACTSIM_EXAMPLES_DIR;

TEST(Impactctl, HelpDocumentsEverySubcommandAndOption) {
  auto r = run_command(kCtl + " --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* word : {"simulate", "eval", "scenario", "Exit codes"})
    EXPECT_NE(r.out.find(word), std::string::npos) << word;
  r = run_command(kCtl + " simulate --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* word : {"--json", "--csv", "--no-samples", "FILE"})
    EXPECT_NE(r.out.find(word), std::string::npos) << word;
  r = run_command(kCtl + " eval --help");
  EXPECT_NE(r.out.find("--states"), std::string::npos);
}

TEST(Impactctl, EveryCommandHasJsonOutput) {
  for (const char* cmd : {"simulate", "eval", "compare", "sweep", "plot", "submit", "status", "wait", "result",
                          "cancel", "list", "run", "health", "ci", "watch", "scenario"}) {
    const auto r = run_command(kCtl + " " + cmd + " --help");
    EXPECT_EQ(r.exit_code, 0) << cmd;
    EXPECT_NE(r.out.find("--json"), std::string::npos) << cmd << " has no --json:\n" << r.out;
  }
}

TEST(Impactctl, BadArgumentsExitTwo) {
  EXPECT_EQ(run_command(kCtl).exit_code, 2);
  EXPECT_EQ(run_command(kCtl + " simulate").exit_code, 2);
  EXPECT_EQ(run_command(kCtl + " frobnicate").exit_code, 2);
  EXPECT_EQ(run_command(kCtl + " simulate a.yaml --bogus").exit_code, 2);
}

// Review (2026-12-24): each of these was accepted and did something else
// (no call at all and exit 0, a crash, a deadline in the past, a wrapped
// seed, an index read as another joint, a grid that took all the memory, an
// axis given twice whose table showed the first value): each is exit 2 now,
// naming the option and its rule.
TEST(Impactctl, OutOfRangeOptionsExitTwoNamingTheRule) {
  const std::string file = kExamples + "/paper-proposed.yaml";
  const struct {
    std::string args, words;
  } cases[] = {
      {"--retries -1 list", "--retries: Value -1 not in range 0 to 100"},
      {"--rpc-timeout nan list", "--rpc-timeout: must be a number of seconds in 0..1000000000, got 'nan'"},
      {"compare --local " + file + " --variants ''", "--variants: a variant starts with its preset"},
      {"compare --local " + file + " --variants +controller.kappa=1", "got '+controller.kappa=1'"},
      {"ci --local x.yaml --case-timeout 1e10", "--case-timeout: must be a number of seconds in 0..1000000000"},
      {"ci --local x.yaml --case-timeout -5", "--case-timeout: must be a number of seconds"},
      {"wait j --timeout inf", "--timeout: must be a number of seconds"},
      {"sweep --local " + file + " --random 2 --seed -1 --perturb walls[0].restitution=0.01",
       "--seed: must be an integer in 0..18446744073709551615, got '-1'"},
      {"sweep --local " + file + " --random 2 --seed 18446744073709551616 --perturb walls[0].restitution=0.01",
       "--seed: must be an integer"},
      {"sweep --local " + file + " --axis controller.kappa=1,2 --threads -3", "--threads: Value -3 not in range"},
      {"list --limit 0", "--limit: Value 0 not in range"},
      {"simulate " + file + " --expect 'peak_torque[4294967296] < 1000'", "joint index 4294967296 is over 999999"},
      {"sweep --local " + file + " --axis controller.kappa=0:1:100000 --axis walls[0].restitution=0:1:100000",
       "the grid has 10000000000 points, more than 100000"},
      {"sweep --local " + file + " --axis controller.kappa=1 --axis controller.kappa=20000",
       "--axis controller.kappa is given twice"},
      {"sweep --local " + file + " --axis controller.kappa=1,2 --plot /etc/passwd",
       "--plot /etc/passwd: cannot create the directory"},
  };
  for (const auto& c : cases) {
    const auto r = run_command(kCtl + " " + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.out << r.err;
    EXPECT_NE(r.err.find(c.words), std::string::npos) << c.args << "\n" << r.err;
  }
}

// Standard input, a directory and an empty file: each refused naming what
// it is (stdin had no bound and a large one ended in std::bad_alloc).
TEST(Impactctl, ADocumentPastItsBoundOrEmptyOrADirectoryExitsTwo) {
  const std::string big(17000000, ' ');
  auto r = run_command(kCtl + " simulate -", big);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("standard input is more than the limit of 16777216 bytes"), std::string::npos) << r.err;
  r = run_command(kCtl + " plot -", big);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("standard input is more than the limit of 16777216 bytes"), std::string::npos) << r.err;
  r = run_command(kCtl + " simulate /tmp");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("cannot read /tmp: it is a directory"), std::string::npos) << r.err;
  r = run_command(kCtl + " simulate /dev/null");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("/dev/null is empty"), std::string::npos) << r.err;
}

// Review: a FAILED reference's numbers (a peak torque of 4e302 N·m) passed
// every 'peak_torque <= ref.peak_torque'; no verdict reads a FAILED run as a
// whole run, and no reference is one.
TEST(Impactctl, AFailedRunIsNoReference) {
  const std::string file = kExamples + "/paper-baseline.yaml";
  const std::string dir = ::testing::TempDir();
  const std::string ref = dir + "/impactctl-failed-ref.json";
  const auto failed = run_command(kCtl + " simulate " + file + " --set controller.kappa=1e308" +
                                  " --set controller.preset=proposed --json --no-samples > " + ref);
  ASSERT_EQ(failed.exit_code, 1) << failed.err;
  const auto r = run_command(kCtl + " simulate " + file + " --reference " + ref +
                             " --expect 'peak_torque[0] <= ref.peak_torque[0]'");
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("is a run that ended failed: its numbers are not a whole run's"), std::string::npos) << r.err;
  std::remove(ref.c_str());
}

// Review: a write that failed (a full disk) exited 0, the file truncated or
// empty. Each output, to /dev/full, is exit 2 naming it.
TEST(Impactctl, AnOutputThatCannotBeWrittenExitsTwo) {
  const std::string file = kExamples + "/paper-baseline.yaml";
  const struct {
    std::string args, words;
  } cases[] = {
      {"simulate " + file + " --csv /dev/full", "cannot write /dev/full"},
      {"simulate " + file + " --junit /dev/full --expect 'impulse < 137'", "cannot write /dev/full"},
      {"compare --local " + file + " --variants baseline --csv /dev/full", "cannot write /dev/full"},
      {"simulate " + file + " --json > /dev/full", "cannot write standard output"},
  };
  for (const auto& c : cases) {
    const auto r = run_command(kCtl + " " + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.err;
    EXPECT_NE(r.err.find(c.words), std::string::npos) << c.args << "\n" << r.err;
  }
}

// Review: with --plot failing (gnuplot missing) the sweep returned before
// its expectations: no JUnit report, no failed expectation said.
TEST(Impactctl, AFigureThatCannotBeDrawnStillLeavesTheJunitReport) {
  const std::string dir = ::testing::TempDir() + "/impactctl-plot-junit";
  const auto r = run_command("rm -rf " + dir + " && " + kCtl + " sweep --local " + kExamples +
                             "/paper-proposed.yaml --axis controller.kappa=1,2 --plot " + dir + "/figs --gnuplot " +
                             dir + "/no-gnuplot --junit " + dir + "/j.xml --expect 'impulse < 1'");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("expectation failed"), std::string::npos) << r.err;
  std::ifstream junit(dir + "/j.xml");
  ASSERT_TRUE(junit) << "no JUnit report:\n" << r.err;
  const std::string xml((std::istreambuf_iterator<char>(junit)), std::istreambuf_iterator<char>());
  EXPECT_NE(xml.find("<failure"), std::string::npos) << xml;
  run_command("rm -rf " + dir);
}

TEST(Impactctl, SimulatesEveryExample) {
  for (const char* name : {"paper-baseline", "paper-proposed", "paper-min-norm",
                           "five-link-gravity-rebound"}) {
    const auto r = run_command(kCtl + " simulate " + kExamples + "/" + name + ".yaml");
    EXPECT_EQ(r.exit_code, 0) << name << r.err;
    EXPECT_NE(r.out.find(name), std::string::npos);
  }
}

TEST(Impactctl, ReadsTheScenarioFromStdin) {
  const auto r = run_command(kCtl + " simulate -",
                             "trajectory: {bang_bang: {acceleration: [3, -2]}}\n"
                             "walls: [{point: [1, 0], normal: [-1, 0]}]\n"
                             "controller: {preset: baseline}\n");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("135.351"), std::string::npos) << r.out;
}

TEST(Impactctl, InvalidInputExitsTwoWithTheFieldOnStderr) {
  const auto r = run_command(kCtl + " simulate -", "controller: {kappa: -1}\n");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("controller.kappa: must be >= 0"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("trajectory: is required"), std::string::npos) << r.err;
}

TEST(Impactctl, ExpectationsExitFourOrTwo) {
  auto r = run_command(kCtl + " simulate " + kExamples + "/paper-baseline.yaml --expect 'impulse < 70'");
  EXPECT_EQ(r.exit_code, 4);
  EXPECT_NE(r.err.find("expectation failed: impulse < 70: impulse = 135.351"), std::string::npos) << r.err;
  r = run_command(kCtl + " simulate " + kExamples + "/paper-baseline.yaml --expect 'impulse < 140'");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  r = run_command(kCtl + " simulate " + kExamples + "/paper-baseline.yaml --expect 'impulse <'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("column 10"), std::string::npos) << r.err;
  r = run_command(kCtl + " ci --local " + kExamples + "/ci-suite.yaml");
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
}

// One JSON document on stdout, as Python's json module reads it.
bool one_json_document(const std::string& text) {
  return run_command("python3 -c 'import json,sys; json.load(sys.stdin)'", text).exit_code == 0;
}
bool json_lines(const std::string& text) {
  return run_command("python3 -c 'import json,sys; [json.loads(l) for l in sys.stdin if l.strip()]'", text)
             .exit_code == 0;
}

TEST(Impactctl, VersionIsTheProjectVersion) {
  const auto r = run_command(kCtl + " --version");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("impactctl " IMPACTSIM_VERSION), std::string::npos) << r.out;
}

// Issue 15, bug 1 as a process: before, this exited 4.
TEST(Impactctl, ASingularStartWithExpectationsExitsOne) {
  const auto r = run_command(kCtl + " simulate " + kExamples +
                             "/paper-baseline.yaml --set 'initial.theta_deg=[0,0,0]' --set 'walls[0].point=[3.5,0.6]'"
                             " --expect 'impulse < 5'");
  EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
  EXPECT_NE(r.out.find("FAILED: singular"), std::string::npos) << r.out;
}

// Issue 15, bug 2 as a process: before, this exited 4.
TEST(Impactctl, AnExpectationOnAMissingJointExitsTwo) {
  const auto r = run_command(kCtl + " simulate " + kExamples + "/paper-baseline.yaml --expect 'peak_torque[9] < 5'");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("the arm has 3 joints"), std::string::npos) << r.err;
}

// Issue 15, bug 3: before, ci against no server exited 1.
TEST(Impactctl, CiAgainstAnUnreachableServerExitsThree) {
  const auto r = run_command(kCtl + " --server 127.0.0.1:1 --retries 0 --rpc-timeout 2 ci " + kExamples +
                             "/ci-suite.yaml");
  EXPECT_EQ(r.exit_code, 3) << r.out << r.err;
}

// --strict: a warning (a torque limit of 1 N·m, exceeded by any run) is exit 1, naming it.
TEST(Impactctl, StrictTurnsAWarningIntoExitOne) {
  const std::string run = kCtl + " simulate " + kExamples + "/paper-baseline.yaml --set 'controller.torque_limit=[1,1,1]'";
  const auto plain = run_command(run);
  EXPECT_EQ(plain.exit_code, 0) << plain.err;
  EXPECT_NE(plain.out.find("\nwarnings "), std::string::npos) << plain.out;
  const auto strict = run_command(run + " --strict");
  EXPECT_EQ(strict.exit_code, 1);
  EXPECT_NE(strict.err.find("--strict: warning torque_limit"), std::string::npos) << strict.err;
  const auto sweep = run_command(kCtl + " compare --local " + kExamples +
                                 "/paper-baseline.yaml --set 'controller.torque_limit=[1,1,1]' --strict");
  EXPECT_EQ(sweep.exit_code, 1) << sweep.err;
}

// Issue 15, bug 4 (the in-process commands; the server's are in remote_test).
TEST(Impactctl, EveryJsonOutputOfTheLocalCommandsIsOneJsonDocument) {
  const std::string file = kExamples + "/paper-baseline.yaml";
  for (const std::string& args : std::vector<std::string>{"simulate " + file + " --json --no-samples", "compare --local " + file + " --json --variants baseline,proposed",
        "sweep --local " + file + " --json --axis controller.kappa=0,100", "scenario --print-default --json",
        "ci --local " + kExamples + "/ci-suite.yaml --json"}) {
    const auto r = run_command(kCtl + " " + args);
    EXPECT_EQ(r.exit_code, 0) << args << r.err;
    EXPECT_TRUE(one_json_document(r.out)) << args << ":\n" << r.out.substr(0, 400);
  }
  // eval is JSON Lines by design: one object per input state (docs/cli.md).
  const auto eval = run_command(kCtl + " eval " + file + " --states - --json",
                                "{\"theta_deg\": [180, -90, 0]}\n{\"theta_deg\": [170, -80, 10]}\n");
  EXPECT_EQ(eval.exit_code, 0) << eval.err;
  EXPECT_TRUE(json_lines(eval.out)) << eval.out.substr(0, 400);
}

}  // namespace
