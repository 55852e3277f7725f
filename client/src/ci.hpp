// Expectations on runs (--expect, --junit) and `impactctl ci SUITE.yaml`.
#pragma once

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

struct NamedRun {
  std::string name;
  bool ok = true;  // false: no summary (invalid or not run); `error` says why
  std::string error;
  v1::Summary summary;
  double seconds = 0;
};

// Checks the runs, reports failed expectations on `err`, writes JUnit if
// `junit_path` is set; returns 4 if an expectation failed, else `exit_code`.
int finish_expectations(const std::vector<Expectation>& expectations, const std::vector<NamedRun>& runs,
                        const std::string& suite, const std::string& junit_path, int exit_code,
                        std::ostream& err);

struct CiOptions {
  std::string file;
  std::string junit_path;
  bool local = false;
  bool json = false;
};
// Runs one scenario and returns its summary (in-process or on a server).
using ScenarioRunner = std::function<bool(const v1::Scenario&, v1::Summary&, std::string& error)>;
int run_ci(const CiOptions& options, const ScenarioRunner& runner, std::ostream& out, std::ostream& err);

}  // namespace impactsim::client
