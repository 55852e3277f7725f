// CI expectations on a run's summary: "impulse < 70", "peak_torque[0] <= 400",
// "end_reason == impact", and JUnit XML for a set of checked runs.
#pragma once

#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "impactsim/v1/result.pb.h"

namespace impactsim::client {

struct Expectation {
  std::string text;    // as written
  std::string metric;  // e.g. "peak_torque"
  int index = -1;      // [i] for per-joint metrics
  std::string op;      // < <= > >= == !=
  double number = 0;
  std::string word;    // for end_reason: impact, duration, ...
};

// Parses one expectation; on failure returns nullopt with `error` saying
// where it broke (e.g. "column 10: expected a number after '<'").
std::optional<Expectation> parse_expectation(const std::string& text, std::string& error);

// The metrics an expectation may name, for help texts and errors.
const char* expectation_metrics();

struct CheckResult {
  bool passed = true;
  std::string message;  // "impulse < 70: impulse = 135.351" on failure
};
CheckResult check(const Expectation& e, const v1::Summary& summary);

// One checked run for a JUnit report.
struct CaseReport {
  std::string suite, name;
  double seconds = 0;
  bool error = false;  // the run could not be done (invalid, failed)
  std::string error_message;
  std::vector<std::pair<Expectation, CheckResult>> checks;
  bool passed() const;
};
void write_junit(const std::string& suite_name, const std::vector<CaseReport>& cases, std::ostream& out);

}  // namespace impactsim::client
