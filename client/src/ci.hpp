// Expectations on runs (--expect, --junit, --strict, --reference) and
// `impactctl ci SUITE.yaml`.
#pragma once

#include <fstream>
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "expect.hpp"
#include "impactsim/v1/result.pb.h"
#include "impactsim/v1/scenario.pb.h"

namespace impactsim::client {

// Parses every --expect; false (messages on `err`) if one is malformed.
bool parse_expectations(const std::vector<std::string>& texts, std::vector<Expectation>& out,
                        std::ostream& err);
// False (messages on `err`) if an expectation names a joint an arm with
// `dof` joints does not have, or uses ref.* without a reference.
bool expectations_fit(const std::vector<Expectation>& expectations, int dof, bool have_reference,
                      std::ostream& err);

// "" if `run` and `reference` are the same scenario apart from the
// controller (and the name, live stream and health thresholds); else what
// differs, e.g. "walls differ". Both are compared with their defaults applied.
std::string scenario_difference(const v1::Scenario& run, const v1::Scenario& reference);
// Reads a RESULT.json (simulate/run/result --json) for ref.* expectations and
// refuses one without a scenario or from another scenario. False with the
// reason on `err` (exit 2).
bool load_reference(const std::string& path, const v1::Scenario& run, v1::Result& reference,
                    std::ostream& err);

struct NamedRun {
  std::string name;
  bool ok = true;  // false: no summary (invalid or not run); `error` says why
  std::string error;
  v1::Summary summary;
  double seconds = 0;
};

struct VerdictOptions {
  std::string suite;       // JUnit suite name
  std::string junit_path;  // empty: no report
  bool strict = false;     // any warning is exit 1
  const v1::Summary* reference = nullptr;  // what ref.* reads
};

// Checks the runs, reports failed expectations, FAILED runs and (with
// strict) warnings on `err`, writes JUnit if asked. The exit code: 2 or 3
// when `exit_code` is; 1 if a run FAILED, was not done, or (strict) has a
// warning; 4 if an expectation failed; else `exit_code`.
int finish_expectations(const std::vector<Expectation>& expectations, const std::vector<NamedRun>& runs,
                        const VerdictOptions& options, int exit_code, std::ostream& err);

// Creates the missing parent folders of a file about to be written; false
// with the reason on `err`.
bool make_parent_dirs(const std::string& file, std::ostream& err);
// make_parent_dirs, then opens `path` for writing; false with the reason on `err`.
bool open_output(const std::string& path, std::ofstream& file, std::ostream& err);
// Flushes and closes what open_output opened; false, saying so, if any write
// failed (a full disk): no truncated file is reported as written.
bool close_output(const std::string& path, std::ofstream& file, std::ostream& err);

struct CiOptions {
  std::string file;
  std::string junit_path;
  bool local = false;
  bool json = false;
  bool strict = false;
  double case_timeout = 0;  // --case-timeout: s per case (0: none); a case over it is an <error type="timeout">
};

// How a run that a suite case asked for went.
enum class RunOutcome {
  ok,           // `summary` is the run's (which may itself be FAILED)
  invalid,      // the scenario was refused
  unavailable,  // no server answered
  timeout,      // the run was stopped at its timeout
  error,        // anything else; `error` says what
};
// Runs one scenario, within `timeout_s` seconds if > 0 (in-process or on a
// server), and returns its summary.
using ScenarioRunner = std::function<RunOutcome(const v1::Scenario&, double timeout_s, v1::Summary&,
                                                std::string& error)>;
// The in-process runner of `ci --local`: core's simulation, stopped through
// core::Observer::stop_requested once `timeout_s` (> 0) has passed.
RunOutcome run_local_case(const v1::Scenario& scenario, double timeout_s, v1::Summary& summary,
                          std::string& error);
int run_ci(const CiOptions& options, const ScenarioRunner& runner, std::ostream& out, std::ostream& err);

}  // namespace impactsim::client
