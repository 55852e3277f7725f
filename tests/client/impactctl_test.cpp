// impactctl as a process: argument parsing, exit codes, stdin.
#include <gtest/gtest.h>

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

}  // namespace
