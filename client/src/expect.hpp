// CI expectations on a run's summary: "impulse < 70", "peak_torque[0] <= 400",
// "end_reason == impact", relative to a reference result ("impulse <= 1.02 *
// ref.impulse", "peak_torque[0] <= ref.peak_torque[0] + 5"), and JUnit XML
// for a set of checked runs.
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
  // The right-hand side: scale * (number, or ref.<ref_metric>[ref_index]) + offset.
  double number = 0;
  bool uses_reference = false;
  std::string ref_metric;
  int ref_index = -1;
  double scale = 1, offset = 0;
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
// `reference`: the summary that ref.<metric> reads (nullptr: none; an
// expectation that uses ref then fails saying so).
CheckResult check(const Expectation& e, const v1::Summary& summary,
                  const v1::Summary* reference = nullptr);

// Empty if every joint index of `e` (left and ref side) exists on an arm
// with `dof` joints; else why not, naming the expectation and the count.
std::string joint_index_problem(const Expectation& e, int dof);

// Why a JUnit test case is an <error> (the run is broken or was not done),
// as opposed to a <failure> (an expectation does not hold).
enum class CaseError {
  none,
  invalid,      // the scenario or the case could not be loaded
  failed,       // the simulation ended FAILED
  cancelled,    // the job was cancelled (by a client, or a server's shutdown): a partial run
  unavailable,  // no server answered
  timeout,      // the case ran over its timeout
  warning,      // --strict and the run carries warnings
};
const char* to_string(CaseError e);

// One checked run for a JUnit report.
struct CaseReport {
  std::string suite, name;
  double seconds = 0;
  bool error = false;  // the run could not be done (invalid, failed)
  std::string error_message;
  std::vector<std::pair<Expectation, CheckResult>> checks;
  CaseError error_kind = CaseError::none;  // with error: why (the JUnit error type)
  std::vector<v1::Warning> warnings;       // JUnit properties "warning.<code>"
  bool passed() const;
};

// Fills `c` from a run that produced `summary`: a FAILED or CANCELLED run is
// an error (never an expectation failure, nor a pass: a cancelled job's
// numbers are those of the part it ran), the expectations are checked otherwise,
// the warnings are recorded, and with `strict` a warning makes it an error.
void judge(CaseReport& c, const v1::Summary& summary, const std::vector<Expectation>& expectations,
           const v1::Summary* reference, bool strict);

// "tracking_error": the short name of a warning code.
std::string warning_name(v1::WarningCode code);
void write_junit(const std::string& suite_name, const std::vector<CaseReport>& cases, std::ostream& out);

}  // namespace impactsim::client
