#include "ci.hpp"

#include <google/protobuf/util/message_differencer.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <ostream>
#include <sstream>
#include <system_error>

#include "connection.hpp"
#include "exit_codes.hpp"
#include "text_out.hpp"
#include "impactsim/core/simulator.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/v1/ci_suite.pb.h"

namespace impactsim::client {

bool parse_expectations(const std::vector<std::string>& texts, std::vector<Expectation>& out,
                        std::ostream& err) {
  bool ok = true;
  for (const std::string& t : texts) {
    std::string error;
    if (auto e = parse_expectation(t, error)) {
      out.push_back(*e);
    } else {
      err << "error: malformed expectation '" << t << "': " << error << "\n";
      ok = false;
    }
  }
  return ok;
}

bool expectations_fit(const std::vector<Expectation>& expectations, int dof, bool have_reference,
                      std::ostream& err) {
  bool ok = true;
  for (const Expectation& e : expectations) {
    if (const std::string problem = joint_index_problem(e, dof); !problem.empty()) {
      err << "error: " << problem << "\n";
      ok = false;
    }
    if (e.uses_reference && !have_reference) {
      err << "error: expectation '" << e.text << "' uses ref." << e.ref_metric
          << " but there is no reference result (--reference RESULT.json, or reference: in a suite case)\n";
      ok = false;
    }
  }
  return ok;
}

namespace {

// The scenario with its defaults applied (through core and back), so that
// a file that omits a default and one that writes it compare equal.
bool normalised(const v1::Scenario& in, v1::Scenario& out) {
  core::Scenario s;
  if (!schema::to_core(in, s).empty()) return false;
  out = schema::to_proto(s);
  return true;
}

}  // namespace

std::string scenario_difference(const v1::Scenario& run, const v1::Scenario& reference) {
  v1::Scenario a, b;
  if (!normalised(run, a)) return "the run's scenario is invalid";
  if (!normalised(reference, b)) return "the reference's scenario is invalid";
  std::string differs;
  const auto* d = v1::Scenario::descriptor();
  for (const char* name : {"arm", "initial", "trajectory", "walls", "simulation"}) {
    const auto* f = d->FindFieldByName(name);
    v1::Scenario only_a, only_b;
    const auto* r = only_a.GetReflection();
    if (f->is_repeated()) {
      for (int i = 0; i < a.GetReflection()->FieldSize(a, f); ++i)
        r->AddMessage(&only_a, f)->CopyFrom(a.GetReflection()->GetRepeatedMessage(a, f, i));
      for (int i = 0; i < b.GetReflection()->FieldSize(b, f); ++i)
        r->AddMessage(&only_b, f)->CopyFrom(b.GetReflection()->GetRepeatedMessage(b, f, i));
    } else {
      if (a.GetReflection()->HasField(a, f)) r->MutableMessage(&only_a, f)->CopyFrom(a.GetReflection()->GetMessage(a, f));
      if (b.GetReflection()->HasField(b, f)) r->MutableMessage(&only_b, f)->CopyFrom(b.GetReflection()->GetMessage(b, f));
    }
    if (!google::protobuf::util::MessageDifferencer::Equals(only_a, only_b))
      differs += std::string(differs.empty() ? "" : ", ") + name;
  }
  return differs.empty() ? "" : differs + " differ";
}

bool load_reference(const std::string& path, const v1::Scenario& run, v1::Result& reference,
                    std::ostream& err) {
  reference.Clear();
  const auto issues = schema::load_document(path, reference);
  if (!issues.empty()) {
    err << "error: reference " << path << " is not a result (simulate/run/result --json):\n"
        << schema::format_issues(issues);
    return false;
  }
  if (!reference.has_scenario()) {
    err << "error: reference " << path
        << " has no scenario: write it with impactctl simulate/run/result --json\n";
    return false;
  }
  if (const std::string d = scenario_difference(run, reference.scenario()); !d.empty()) {
    err << "error: reference " << path << " is from another scenario: " << d
        << " (only the controller may differ)\n";
    return false;
  }
  // As no verdict reads a FAILED or cancelled run's numbers as a whole run's
  // (report.hpp), no reference is one (review: a FAILED reference's 4e302 N·m
  // passed every 'peak_torque <= ref.peak_torque').
  const v1::EndReason end = reference.summary().end_reason();
  if (end == v1::END_REASON_FAILED || end == v1::END_REASON_CANCELLED) {
    err << "error: reference " << path << " is a run that ended "
        << schema::enum_short_name(*v1::EndReason_descriptor()->FindValueByNumber(end))
        << ": its numbers are not a whole run's\n";
    return false;
  }
  return true;
}

bool make_parent_dirs(const std::string& file, std::ostream& err) {
  const std::filesystem::path parent = std::filesystem::path(file).parent_path();
  if (parent.empty()) return true;
  std::error_code ec;
  std::filesystem::create_directories(parent, ec);
  if (ec) {
    err << "error: cannot create " << parent.string() << " for " << file << ": " << ec.message() << "\n";
    return false;
  }
  return true;
}

bool open_output(const std::string& path, std::ofstream& file, std::ostream& err) {
  if (!make_parent_dirs(path, err)) return false;
  file.open(path);
  if (!file) {
    err << "error: cannot write " << path << ": " << std::strerror(errno) << "\n";
    return false;
  }
  return true;
}

bool close_output(const std::string& path, std::ofstream& file, std::ostream& err) {
  file.flush();
  const bool ok = !file.fail();
  const int why = errno;
  file.close();
  if (ok && !file.fail()) return true;
  err << "error: cannot write " << path << ": " << std::strerror(why ? why : EIO) << "\n";
  return false;
}

namespace {

bool write_junit_file(const std::string& path, const std::string& suite, const std::vector<CaseReport>& cases,
                      std::ostream& err) {
  if (!make_parent_dirs(path, err)) return false;
  std::ofstream junit(path);
  if (!junit) {
    err << "error: cannot write " << path << "\n";
    return false;
  }
  write_junit(suite, cases, junit);
  return close_output(path, junit, err);
}

}  // namespace

int finish_expectations(const std::vector<Expectation>& expectations, const std::vector<NamedRun>& runs,
                        const VerdictOptions& o, int exit_code, std::ostream& err) {
  std::vector<CaseReport> cases;
  bool expectation_failed = false, broken = false;
  const bool colour = &err == &std::cerr && colour_enabled(STDERR_FILENO);
  for (const NamedRun& r : runs) {
    CaseReport c;
    c.suite = o.suite;
    c.name = r.name;
    c.seconds = r.seconds;
    const std::string which = runs.size() > 1 ? " (" + r.name + ")" : "";
    if (!r.ok) {
      c.error = true;
      c.error_kind = CaseError::invalid;
      c.error_message = r.error;
    } else {
      judge(c, r.summary, expectations, o.reference, o.strict);
      if (c.error_kind == CaseError::failed || c.error_kind == CaseError::cancelled) {
        broken = true;
        if (!expectations.empty())
          err << paint("error", Colour::red, colour) << which << ": " << c.error_message
              << " — the expectations were not checked\n";
      }
      if (c.error_kind == CaseError::warning) {
        broken = true;
        for (const v1::Warning& w : c.warnings)
          err << paint("error", Colour::red, colour) << which << ": --strict: warning " << warning_name(w.code())
              << ": " << w.message() << "\n";
      }
      for (const auto& [e, res] : c.checks)
        if (!res.passed) {
          expectation_failed = true;
          err << paint("expectation failed", Colour::red, colour) << which << ": " << res.message << "\n";
        }
    }
    cases.push_back(std::move(c));
  }
  if (!o.junit_path.empty() && !write_junit_file(o.junit_path, o.suite, cases, err)) return kExitInvalidInput;
  if (exit_code == kExitInvalidInput || exit_code == kExitUnreachable) return exit_code;
  if (broken || exit_code == kExitJobFailed) return kExitJobFailed;
  return expectation_failed ? kExitExpectationFailed : exit_code;
}

namespace {

// A suite that cannot be run at all still leaves a JUnit report: one
// <error> test case saying what is wrong.
int malformed_suite(const CiOptions& o, const std::string& suite_name, const std::string& message,
                    std::ostream& err) {
  err << message;
  if (!o.junit_path.empty()) {
    CaseReport c;
    c.suite = suite_name;
    c.name = "suite " + o.file;
    c.error = true;
    c.error_kind = CaseError::invalid;
    c.error_message = message;
    while (!c.error_message.empty() && c.error_message.back() == '\n') c.error_message.pop_back();
    write_junit_file(o.junit_path, suite_name, {c}, err);
  }
  return kExitInvalidInput;
}

CaseError case_error(RunOutcome outcome) {
  switch (outcome) {
    case RunOutcome::ok: return CaseError::none;
    case RunOutcome::invalid: return CaseError::invalid;
    case RunOutcome::unavailable: return CaseError::unavailable;
    case RunOutcome::timeout: return CaseError::timeout;
    case RunOutcome::error: return CaseError::failed;
  }
  return CaseError::failed;
}

}  // namespace

namespace {

// Ends a run at its deadline (polled once per control period).
class Deadline : public core::Observer {
 public:
  explicit Deadline(double seconds)
      : until_(std::chrono::steady_clock::now() +
               std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(seconds))) {}
  bool stop_requested() override {
    passed_ = passed_ || std::chrono::steady_clock::now() >= until_;
    return passed_;
  }
  bool passed() const { return passed_; }

 private:
  std::chrono::steady_clock::time_point until_;
  bool passed_ = false;
};

}  // namespace

RunOutcome run_local_case(const v1::Scenario& proto, double timeout_s, v1::Summary& summary,
                          std::string& error) {
  core::Scenario scenario;
  const auto issues = schema::to_core(proto, scenario);
  if (!issues.empty()) {
    error = schema::format_issues(issues);
    return RunOutcome::invalid;
  }
  Deadline deadline(timeout_s);
  const core::Result result = core::simulate(scenario, timeout_s > 0 ? &deadline : nullptr);
  if (deadline.passed()) {
    error = "timeout: still running after " + json_number(timeout_s) + " s (stopped at t = " +
            json_number(result.summary.end_time) + " s of the simulation)";
    return RunOutcome::timeout;
  }
  schema::to_proto(result.summary, scenario.arm.dof(), summary);
  summary.set_scenario_name(scenario.name);
  return RunOutcome::ok;
}

int run_ci(const CiOptions& o, const ScenarioRunner& runner, std::ostream& out, std::ostream& err) {
  v1::CiSuite suite;
  const auto issues = schema::load_document(o.file, suite);
  if (!issues.empty())
    return malformed_suite(o, "impactsim", "error: " + o.file + " is invalid:\n" + schema::format_issues(issues), err);
  const std::string suite_name = suite.name().empty() ? "impactsim" : suite.name();
  if (suite.cases_size() == 0)
    return malformed_suite(o, suite_name, "error: " + o.file + ": cases: is required (at least one case)\n", err);

  // Load every case and check every expectation before running anything.
  const std::filesystem::path base = std::filesystem::path(o.file).parent_path();
  const std::size_t n = static_cast<std::size_t>(suite.cases_size());
  std::vector<std::vector<Expectation>> expectations(n);
  std::vector<v1::Scenario> protos(n);
  std::vector<std::string> load_errors(n);
  std::vector<std::optional<v1::Result>> references(n);
  {
    std::ostringstream problems;
    for (std::size_t i = 0; i < n; ++i) {
      const v1::CiCase& c = suite.cases(static_cast<int>(i));
      const std::string name = c.name().empty() ? "case " + std::to_string(i) : c.name();
      std::ostringstream why;
      if (!parse_expectations({c.expect().begin(), c.expect().end()}, expectations[i], why)) {
        problems << "case '" << name << "': " << why.str();
        continue;
      }
      const std::string path = (base / c.scenario()).string();
      core::Scenario scenario;
      const auto bad = schema::load_scenario(path, protos[i], scenario, {c.set().begin(), c.set().end()});
      if (!bad.empty()) {
        load_errors[i] = path + ": " + schema::format_issues(bad);
        continue;
      }
      if (!c.reference().empty()) {
        v1::Result ref;
        if (!load_reference((base / c.reference()).string(), protos[i], ref, why)) {
          problems << "case '" << name << "': " << why.str();
          continue;
        }
        references[i] = std::move(ref);
      }
      if (c.has_timeout() && !(c.timeout() > 0 && c.timeout() <= kMaxSeconds))
        problems << "case '" << name << "': timeout must be a number of seconds in (0, 1e9], got "
                 << schema::json_number(c.timeout()) << "\n";
      if (!expectations_fit(expectations[i], scenario.arm.dof(), references[i].has_value(), why))
        problems << "case '" << name << "': " << why.str();
    }
    if (!problems.str().empty()) return malformed_suite(o, suite_name, problems.str(), err);
  }

  std::vector<CaseReport> reports;
  int failed_cases = 0, errored = 0;
  bool invalid = false, unavailable = false, broken = false;
  char line[512];
  std::snprintf(line, sizeof line, "%-28s %-7s %s\n", "case", "result", "details");
  if (!o.json) out << line;
  const bool colour = !o.json && &out == &std::cout && colour_enabled(STDOUT_FILENO);
  std::vector<std::string> json_cases;
  for (std::size_t i = 0; i < n; ++i) {
    const v1::CiCase& c = suite.cases(static_cast<int>(i));
    CaseReport report;
    report.suite = suite_name;
    report.name = c.name().empty() ? "case " + std::to_string(i) : c.name();
    const auto start = std::chrono::steady_clock::now();
    v1::Summary summary;
    bool have_summary = false;
    if (!load_errors[i].empty()) {
      report.error = true;
      report.error_kind = CaseError::invalid;
      report.error_message = load_errors[i];
    } else if (unavailable) {
      report.error = true;
      report.error_kind = CaseError::unavailable;
      report.error_message = "not run: the server is unreachable";
    } else {
      std::string error;
      // A case's own timeout, else --case-timeout.
      const double timeout = c.has_timeout() ? c.timeout() : o.case_timeout;
      const RunOutcome outcome = runner(protos[i], timeout, summary, error);
      if (outcome == RunOutcome::ok) {
        have_summary = true;
        judge(report, summary, expectations[i], references[i] ? &references[i]->summary() : nullptr, o.strict);
      } else {
        report.error = true;
        report.error_kind = case_error(outcome);
        report.error_message = outcome == RunOutcome::timeout && error.empty() ? "timeout" : error;
      }
    }
    report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::string details;
    if (report.error) {
      ++errored;
      details = report.error_message;
      invalid = invalid || report.error_kind == CaseError::invalid;
      unavailable = unavailable || report.error_kind == CaseError::unavailable;
      broken = broken || (report.error_kind != CaseError::invalid && report.error_kind != CaseError::unavailable);
    } else {
      int failed = 0;
      for (const auto& [e, r] : report.checks)
        if (!r.passed) {
          ++failed;
          details += (details.empty() ? "" : "; ") + r.message;
        }
      if (failed > 0) ++failed_cases;
      if (details.empty()) details = std::to_string(report.checks.size()) + " expectation(s) hold";
    }
    if (!report.warnings.empty() && report.error_kind != CaseError::warning)
      details += " [" + std::to_string(report.warnings.size()) + " warning(s): " +
                 warning_name(report.warnings[0].code()) + (report.warnings.size() > 1 ? ", ..." : "") + "]";
    const char* result = report.error ? "ERROR" : report.passed() ? "ok" : "FAILED";
    if (o.json) {
      std::string checks;
      for (const auto& [e, r] : report.checks)
        checks += std::string(checks.empty() ? "" : ", ") + "{\"expectation\": " + json_string(e.text) +
                  ", \"passed\": " + (r.passed ? "true" : "false") +
                  (r.passed ? "" : ", \"message\": " + json_string(r.message)) + "}";
      std::string fields = "{\"name\": " + json_string(report.name) + ", \"result\": " + json_string(result) +
                           ", \"seconds\": " + json_number(report.seconds);
      if (report.error)
        fields += ", \"error\": " + json_string(report.error_message) + ", \"error_type\": " +
                  json_string(to_string(report.error_kind));
      if (have_summary) fields += ", \"summary\": " + schema::to_json(summary, {0, true});
      json_cases.push_back(fields + ", \"checks\": [" + checks + "]}");
    } else {
      std::snprintf(line, sizeof line, "%-28s ", report.name.c_str());
      char padded[16];
      std::snprintf(padded, sizeof padded, "%-7s", result);
      out << line << paint(padded, report.passed() && !report.error ? Colour::green : Colour::red, colour) << " "
          << details << "\n";
      for (const v1::Warning& w : report.warnings)
        out << "  warning " << warning_name(w.code()) << ": " << w.message() << "\n";
    }
    reports.push_back(std::move(report));
  }
  const int passed = suite.cases_size() - failed_cases - errored;
  if (o.json) {
    out << "{\"suite\": " << json_string(suite_name)
        << ", \"passed\": " << std::to_string(passed) << ", \"failed\": " << std::to_string(failed_cases + errored)
        << ", \"cases\": [";
    for (std::size_t i = 0; i < json_cases.size(); ++i) out << (i ? ",\n  " : "\n  ") << json_cases[i];
    out << "\n]}\n";
  } else {
    out << passed << " passed, " << failed_cases + errored << " failed\n";
  }
  if (!o.junit_path.empty() && !write_junit_file(o.junit_path, suite_name, reports, err)) return kExitInvalidInput;
  if (invalid) return kExitInvalidInput;
  if (unavailable) return kExitUnreachable;
  if (broken) return kExitJobFailed;
  return failed_cases > 0 ? kExitExpectationFailed : kExitOk;
}

}  // namespace impactsim::client
