#include "local_commands.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "exit_codes.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "support/comma_locale.hpp"
#include "support/process.hpp"
#include "support/temp_dir.hpp"

namespace impactsim::client {
namespace {

using impactsim::testing::write_temp_file;

const std::string kExamples = IMPACTSIM_EXAMPLES_DIR;

TEST(LocalCommands, SimulatePrintsTheSummaryAndWritesCsv) {
  SimulateOptions o;
  o.file = kExamples + "/paper-baseline.yaml";
  o.csv_path = write_temp_file("", ".csv");
  std::ostringstream out, err;
  EXPECT_EQ(run_simulate(o, out, err), kExitOk) << err.str();
  EXPECT_NE(out.str().find("impulse         135.351"), std::string::npos) << out.str();
  std::ifstream csv(o.csv_path);
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("t,theta1", 0), 0u);
  std::remove(o.csv_path.c_str());
}

TEST(LocalCommands, SimulateJsonIsTheResultMessage) {
  SimulateOptions o;
  o.file = kExamples + "/paper-proposed.yaml";
  o.json = true;
  std::ostringstream out, err;
  ASSERT_EQ(run_simulate(o, out, err), kExitOk) << err.str();
  v1::Result r;
  const auto issues = schema::parse_document(out.str(), r);
  ASSERT_TRUE(issues.empty()) << schema::format_issues(issues);
  EXPECT_EQ(r.summary().end_reason(), v1::END_REASON_IMPACT);
  EXPECT_GT(r.samples_size(), 1000);
  // Same numbers as in-process core.
  v1::Scenario proto;
  core::Scenario s;
  ASSERT_TRUE(schema::load_scenario(o.file, proto, s).empty());
  EXPECT_EQ(r.summary().first_impact().impulse(), core::simulate(s).summary.first_impact->impulse);
}

// The preset the file names stays in the Result's scenario (as a server
// keeps it), with the fields the file overrides it by, though another
// preset decides more of them: baseline with impact_term switched is
// proposed but for its damping and hold fields.
TEST(LocalCommands, SimulateJsonKeepsThePresetTheFileNamed) {
  SimulateOptions o;
  o.file = kExamples + "/paper-baseline.yaml";
  o.overrides = {"controller.impact_term=switched"};
  o.json = true;
  o.include_samples = false;
  std::ostringstream out, err;
  ASSERT_EQ(run_simulate(o, out, err), kExitOk) << err.str();
  v1::Result r;
  const auto issues = schema::parse_document(out.str(), r);
  ASSERT_TRUE(issues.empty()) << schema::format_issues(issues);
  EXPECT_EQ(r.scenario().controller().preset(), v1::PRESET_BASELINE);
  EXPECT_EQ(r.scenario().controller().impact_term(), v1::TERM_MODE_SWITCHED);
  // The same controller as the file's.
  v1::Scenario proto;
  core::Scenario file, saved;
  ASSERT_TRUE(schema::load_scenario(o.file, proto, file, o.overrides).empty());
  ASSERT_TRUE(schema::to_core(r.scenario(), saved).empty());
  EXPECT_EQ(schema::to_proto(saved).SerializeAsString(), schema::to_proto(file).SerializeAsString());
}

// Review: simulate stored the scenario with every default written out (a
// link's com and inertia included), where a server keeps it as submitted;
// a later --set of a link's length on the saved scenario then kept the old
// com. The saved scenario is the file as loaded, its overrides applied, and
// a field derived from another follows it from there on every path.
TEST(LocalCommands, SimulateJsonKeepsTheScenarioAsLoaded) {
  SimulateOptions o;
  o.file = kExamples + "/paper-baseline.yaml";
  o.overrides = {"controller.kappa=3"};
  o.json = true;
  o.include_samples = false;
  std::ostringstream out, err;
  ASSERT_EQ(run_simulate(o, out, err), kExitOk) << err.str();
  v1::Result r;
  ASSERT_TRUE(schema::parse_document(out.str(), r).empty());
  v1::Scenario proto;
  core::Scenario loaded;
  ASSERT_TRUE(schema::load_scenario(o.file, proto, loaded, o.overrides).empty());
  EXPECT_EQ(r.scenario().SerializeAsString(), proto.SerializeAsString());
  // Saved, then a link lengthened: its com follows (half the new length).
  const testing::TempDir tmp;
  const std::string saved = tmp.file("saved.json");
  std::ofstream(saved) << schema::to_json(r.scenario());
  v1::Scenario again, fresh;
  core::Scenario longer, from_file;
  ASSERT_TRUE(schema::load_scenario(saved, again, longer, {"arm.links[0].length=2"}).empty());
  ASSERT_TRUE(schema::load_scenario(o.file, fresh, from_file, {"controller.kappa=3", "arm.links[0].length=2"}).empty());
  EXPECT_EQ(longer.arm.links[0].com, from_file.arm.links[0].com);
  EXPECT_EQ(longer.arm.links[0].inertia, from_file.arm.links[0].inertia);
}

// Monte Carlo's invalid trials, listed under the statistics: an error as a
// server gives it (no newline at its end) does not run into the next one.
TEST(LocalCommands, EachInvalidTrialsErrorEndsItsLine) {
  BatchOptions o;
  o.random = 2;
  std::vector<BatchRow> rows(2);
  rows[0].labels = {"4"};
  rows[0].error = "invalid scenario: walls[0].restitution: must be in [0, 1], got 1.11517";
  rows[1].labels = {"5"};
  rows[1].error = "rejected by the server";
  std::ostringstream out, err;
  EXPECT_EQ(finish_batch(o, {"trial"}, rows, out, err), kExitInvalidInput);
  EXPECT_NE(out.str().find("got 1.11517\ninvalid (trial 5):\nrejected by the server\n"), std::string::npos)
      << out.str();
}

TEST(LocalCommands, InvalidScenarioExitsTwoNamingEveryField) {
  const std::string path = write_temp_file(R"(
trajectory: {bang_bang: {acceleration: [3, -2]}}
walls: [{point: [1, 0], normal: [-1, 0], restitution: 1.5}]
arm: {links: [{length: 1}, {length: -1}, {length: 1}]}
initial: {theta: [3, -1.5, .nan]}
)", ".yaml");
  SimulateOptions o;
  o.file = path;
  std::ostringstream out, err;
  EXPECT_EQ(run_simulate(o, out, err), kExitInvalidInput);
  EXPECT_NE(err.str().find("arm.links[1].length: must be > 0, got -1"), std::string::npos) << err.str();
  EXPECT_NE(err.str().find("walls[0].restitution"), std::string::npos);
  EXPECT_NE(err.str().find("initial.theta[2]: must be a finite number"), std::string::npos);
  EXPECT_TRUE(out.str().empty());
  std::remove(path.c_str());
}

TEST(LocalCommands, FailedSimulationExitsOne) {
  const std::string path = write_temp_file(R"(
trajectory: {bang_bang: {acceleration: [3, -2]}}
initial: {theta: [0, 0, 0]}
controller: {preset: baseline}
)", ".yaml");
  SimulateOptions o;
  o.file = path;
  std::ostringstream out, err;
  EXPECT_EQ(run_simulate(o, out, err), kExitJobFailed);
  EXPECT_NE(out.str().find("FAILED: singular pose"), std::string::npos) << out.str();
  std::remove(path.c_str());
}

// Issue 15, bug 1: before, the singular start with --expect exited 4 ("there was no impact").
TEST(LocalCommands, AFailedSimulationWithExpectationsExitsOneNotFour) {
  SimulateOptions o;
  o.file = kExamples + "/paper-baseline.yaml";
  o.overrides = {"initial.theta_deg=[0,0,0]", "walls[0].point=[3.5,0.6]"};
  o.expectations = {"impulse < 5"};
  std::ostringstream out, err;
  EXPECT_EQ(run_simulate(o, out, err), kExitJobFailed) << err.str();
  EXPECT_NE(out.str().find("FAILED: singular"), std::string::npos) << out.str();
  EXPECT_EQ(err.str().find("expectation failed"), std::string::npos) << err.str();
}

// Issue 15, bug 2: before, peak_torque[9] on the 3-joint arm exited 4.
TEST(LocalCommands, AnExpectationOnAMissingJointExitsTwoBeforeRunning) {
  SimulateOptions o;
  o.file = kExamples + "/paper-baseline.yaml";
  o.expectations = {"peak_torque[9] < 5"};
  std::ostringstream out, err;
  EXPECT_EQ(run_simulate(o, out, err), kExitInvalidInput);
  EXPECT_NE(err.str().find("'peak_torque[9] < 5'"), std::string::npos) << err.str();
  EXPECT_NE(err.str().find("3 joints"), std::string::npos) << err.str();
  EXPECT_TRUE(out.str().empty()) << "nothing is run";
  BatchOptions b;
  b.file = o.file;
  b.variants = {"baseline"};
  b.expectations = o.expectations;
  std::ostringstream out2, err2;
  EXPECT_EQ(run_compare(b, out2, err2), kExitInvalidInput);
}

// Issue 15, bug 6: before, --csv and --junit into a missing folder exited 2.
TEST(LocalCommands, CsvAndJunitCreateTheirFolders) {
  impactsim::testing::TempDir dir;
  SimulateOptions o;
  o.file = kExamples + "/paper-baseline.yaml";
  o.csv_path = dir.file("out/run/samples.csv");
  o.junit_path = dir.file("out/reports/junit.xml");
  o.expectations = {"impulse < 140"};
  std::ostringstream out, err;
  EXPECT_EQ(run_simulate(o, out, err), kExitOk) << err.str();
  EXPECT_TRUE(std::filesystem::exists(o.csv_path));
  EXPECT_TRUE(std::filesystem::exists(o.junit_path));
  BatchOptions b;
  b.file = o.file;
  b.variants = {"baseline"};
  b.csv_path = dir.file("out/compare/table.csv");
  b.junit_path = dir.file("out/compare/junit.xml");
  std::ostringstream out2, err2;
  EXPECT_EQ(run_compare(b, out2, err2), kExitOk) << err2.str();
  EXPECT_TRUE(std::filesystem::exists(b.csv_path));
  EXPECT_TRUE(std::filesystem::exists(b.junit_path));
}

TEST(LocalCommands, ReferenceResultsAreReadAndOtherScenariosRefused) {
  impactsim::testing::TempDir dir;
  // The baseline run is the reference for the proposed one: same scenario, another controller.
  SimulateOptions ref;
  ref.file = kExamples + "/paper-baseline.yaml";
  ref.json = true;
  ref.include_samples = false;
  std::ostringstream ref_json, ref_err;
  ASSERT_EQ(run_simulate(ref, ref_json, ref_err), kExitOk) << ref_err.str();
  const std::string ref_path = dir.file("baseline.json");
  std::ofstream(ref_path) << ref_json.str();

  SimulateOptions o;
  o.file = kExamples + "/paper-baseline.yaml";
  o.overrides = {"controller.preset=proposed"};
  o.reference_path = ref_path;
  o.expectations = {"impulse <= 1.0 * ref.impulse", "peak_torque[0] >= ref.peak_torque[0] + 1000"};
  std::ostringstream out, err;
  EXPECT_EQ(run_simulate(o, out, err), kExitOk) << err.str();
  o.expectations = {"impulse <= 0.5 * ref.impulse"};
  std::ostringstream out2, err2;
  EXPECT_EQ(run_simulate(o, out2, err2), kExitExpectationFailed);
  EXPECT_NE(err2.str().find("ref.impulse = 135.351"), std::string::npos) << err2.str();

  // Another wall: refused, naming what differs.
  o.overrides.push_back("walls[0].point=[1.2,0]");
  std::ostringstream out3, err3;
  EXPECT_EQ(run_simulate(o, out3, err3), kExitInvalidInput);
  EXPECT_NE(err3.str().find("walls differ"), std::string::npos) << err3.str();
  // ref.* without a reference is malformed input.
  SimulateOptions no_ref;
  no_ref.file = kExamples + "/paper-baseline.yaml";
  no_ref.expectations = {"impulse <= ref.impulse"};
  std::ostringstream out4, err4;
  EXPECT_EQ(run_simulate(no_ref, out4, err4), kExitInvalidInput);
  EXPECT_NE(err4.str().find("no reference result"), std::string::npos) << err4.str();
}

TEST(LocalCommands, MissingFileExitsTwo) {
  SimulateOptions o;
  o.file = "/nonexistent.yaml";
  std::ostringstream out, err;
  EXPECT_EQ(run_simulate(o, out, err), kExitInvalidInput);
  EXPECT_NE(err.str().find("cannot read /nonexistent.yaml"), std::string::npos);
}

TEST(LocalCommands, EvalOneLinePerStateWithTheDocumentedKeys) {
  const std::string states = write_temp_file(
      "{\"theta\": [3.1066, -1.5533, -0.01745], \"xddot_desired\": [3, -2]}\n\n"
      "{\"theta\": [3.0, -1.5, 0.1], \"theta_dot\": [0.1, 0.2, 0.3], \"x_desired\": [-1, 2], "
      "\"xdot_desired\": [0, 0], \"xddot_desired\": [0, 0]}\n",
      ".jsonl");
  EvalOptions o;
  o.file = kExamples + "/paper-proposed.yaml";
  o.states_path = states;
  o.json = true;
  std::ostringstream out, err;
  ASSERT_EQ(run_eval(o, out, err), kExitOk) << err.str();
  std::istringstream lines(out.str());
  std::string line;
  int count = 0;
  while (std::getline(lines, line)) {
    ++count;
    for (const char* key : {"mass_matrix", "bias", "jacobian", "jdot_thetadot", "\"h\"", "grad_h",
                            "kappa_max", "\"kappa\"", "thdd_min_norm", "\"terms\"", "acceleration",
                            "switch_product", "\"added\"", "\"damping\"", "impact_direction", "thetadot_null",
                            "terms_added", "thdd_command", "\"tau\""})
      EXPECT_NE(line.find(key), std::string::npos) << key << " missing in " << line;
    v1::StateEvaluation ev;
    EXPECT_TRUE(schema::parse_document(line, ev).empty());
    EXPECT_EQ(ev.mass_matrix_size(), 9);
  }
  EXPECT_EQ(count, 2);
  std::remove(states.c_str());
}

TEST(LocalCommands, EvalRejectsBadLinesBeforePrintingAnything) {
  const std::string states = write_temp_file(
      "{\"theta\": [3.1, -1.5, 0.0]}\n{\"theta\": [1, 2]}\n{\"thetta\": [1, 2, 3]}\nnot json: [\n",
      ".jsonl");
  EvalOptions o;
  o.file = kExamples + "/paper-proposed.yaml";
  o.states_path = states;
  std::ostringstream out, err;
  EXPECT_EQ(run_eval(o, out, err), kExitInvalidInput);
  EXPECT_TRUE(out.str().empty());
  EXPECT_NE(err.str().find("line 2: theta: must have 3 entries"), std::string::npos) << err.str();
  EXPECT_NE(err.str().find("line 3: thetta: unknown field"), std::string::npos) << err.str();
  EXPECT_NE(err.str().find("line 4"), std::string::npos) << err.str();
  std::remove(states.c_str());
}

TEST(LocalCommands, PrintedDefaultIsAValidCompleteScenario) {
  for (bool json : {false, true}) {
    std::ostringstream out;
    EXPECT_EQ(run_print_default(json, out), kExitOk);
    v1::Scenario proto;
    core::Scenario s;
    ASSERT_TRUE(schema::parse_document(out.str(), proto).empty());
    const auto issues = schema::to_core(proto, s);
    ASSERT_TRUE(issues.empty()) << schema::format_issues(issues);
    EXPECT_EQ(core::simulate(s).summary.first_impact->impulse,
              core::simulate(core::paper_scenario(core::Preset::proposed)).summary.first_impact->impulse);
  }
}

// simulate --json --set under a comma locale: the --set value is read with
// its '.', and the JSON (and CSV) has '.' in every number, byte for byte
// what the classic locale gives.
void expect_simulate_unchanged_under(testing::CommaLocale::Reach reach) {
  SimulateOptions o;
  o.file = kExamples + "/paper-baseline.yaml";
  o.overrides = {"simulation.dt=0.0005", "simulation.duration=0.05", "initial.theta_deg[2]=0.5"};
  o.json = true;
  o.csv_path = write_temp_file("", ".csv");
  auto run = [&](std::string& json, std::string& csv) {
    std::ostringstream out, err;
    EXPECT_EQ(run_simulate(o, out, err), kExitOk) << err.str();
    json = out.str();
    std::ifstream in(o.csv_path);
    csv.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  };
  std::string json, csv, json_comma, csv_comma;
  run(json, csv);
  EXPECT_NE(json.find("\"dt\": 0.0005"), std::string::npos) << json.substr(0, 2000);
  {
    testing::CommaLocale comma(reach);
    SCOPED_TRACE(comma.describe());
    run(json_comma, csv_comma);
  }
  EXPECT_EQ(json_comma, json);
  EXPECT_EQ(csv_comma, csv);
  std::remove(o.csv_path.c_str());
}

TEST(LocalCommands, SimulateJsonCsvAndSetAreTheSameUnderACommaIostreamLocale) {
  expect_simulate_unchanged_under(testing::CommaLocale::Reach::iostreams_only);
}

// The same with the C library's locale changed too (setlocale): the --set
// parser and the JSON writer (schema/src/document.cpp) use
// std::from_chars/std::to_chars, which never look at the locale.
TEST(LocalCommands, SimulateJsonCsvAndSetAreTheSameUnderACommaCLocale) {
  expect_simulate_unchanged_under(testing::CommaLocale::Reach::c_library_and_iostreams);
}

}  // namespace
}  // namespace impactsim::client
