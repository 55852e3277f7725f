#include "request_checks.hpp"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <cstdio>

#include "impactsim/schema/convert.hpp"
#include "impactsim/core/number_format.hpp"

namespace impactsim::server {

using core::fmt;

bool constant_time_equal(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

std::string quoted(const std::string& text) {
  if (text.size() <= kMaxQuotedBytes) return "'" + text + "'";
  std::size_t cut = kMaxQuotedBytes;
  while (cut > 0 && (static_cast<unsigned char>(text[cut]) & 0xC0) == 0x80) --cut;  // not inside a UTF-8 sequence
  return "'" + text.substr(0, cut) + "…' (" + std::to_string(text.size()) + " bytes)";
}

Status check_scenario_size(const v1::Scenario& scenario, const Limits& lim) {
  std::vector<schema::Issue> issues;
  const double bytes = static_cast<double>(scenario.ByteSizeLong());
  if (bytes > lim.max_scenario_bytes)
    issues.push_back({"", "the scenario is " + fmt(bytes) + " bytes, more than this server's limit of " +
                              fmt(lim.max_scenario_bytes) + " (--max-scenario-bytes)"});
  if (static_cast<std::size_t>(scenario.walls_size()) > lim.max_walls)
    issues.push_back({"walls", std::to_string(scenario.walls_size()) + " walls, more than this server's limit of " +
                                   std::to_string(lim.max_walls) + " (--max-walls)"});
  if (scenario.name().size() > lim.max_name_bytes)
    issues.push_back({"name", "is " + std::to_string(scenario.name().size()) + " bytes, more than the limit of " +
                                  std::to_string(lim.max_name_bytes)});
  if (!issues.empty()) return {Code::invalid_argument, "over a server limit", std::move(issues)};
  return {};
}

std::vector<core::ValidationIssue> capped(std::vector<core::ValidationIssue> issues, std::size_t limit) {
  if (issues.size() <= limit) return issues;
  const std::size_t more = issues.size() - limit;
  issues.resize(limit);
  issues.push_back({"", std::to_string(more) + " more problems are not listed (the first " + std::to_string(limit) +
                            " are)"});
  return issues;
}

Status check_scenario(const v1::Scenario& scenario, const Limits& lim, core::Scenario& s) {
  if (Status st = check_scenario_size(scenario, lim); !st.ok()) return st;
  std::vector<schema::Issue> issues = schema::to_core(scenario, s);
  if (!issues.empty()) {
    return {Code::invalid_argument, "invalid scenario", capped(std::move(issues), lim.max_issues)};
  }
  const double steps = s.simulation.duration / s.simulation.dt;
  if (s.simulation.duration > lim.max_duration)
    issues.push_back({"simulation.duration", fmt(s.simulation.duration) +
                                                 " s exceeds this server's limit of " +
                                                 fmt(lim.max_duration) + " s (--max-duration)"});
  if (steps > lim.max_steps)
    issues.push_back({"simulation.dt", "duration/dt = " + fmt(steps) +
                                           " control periods exceeds this server's limit of " +
                                           fmt(lim.max_steps) + " (--max-steps)"});
  if (steps / s.simulation.sample_every > lim.max_samples)
    issues.push_back({"simulation.sample_every", fmt(steps / s.simulation.sample_every) +
                                                     " samples exceed this server's limit of " +
                                                     fmt(lim.max_samples) +
                                                     " per job: raise sample_every"});
  const double impact_bytes = impact_event_bytes(s.arm.dof()) * s.simulation.max_impacts;
  if (impact_bytes > kMaxImpactBytes)
    issues.push_back({"simulation.max_impacts",
                      std::to_string(s.simulation.max_impacts) + " impacts would be about " +
                          fmt(impact_bytes / 1048576.0) + " MiB of impact events, more than this server's limit of " +
                          fmt(kMaxImpactBytes / 1048576.0) + " MiB per job (they are sent in one message): at most " +
                          std::to_string(static_cast<long long>(kMaxImpactBytes / impact_event_bytes(s.arm.dof()))) +
                          " for this arm"});
  const double row_bytes = (4.0 * s.arm.dof() + 11.0) * 8.0;
  const double result_bytes = steps / s.simulation.sample_every * row_bytes + impact_bytes;
  if (result_bytes > lim.max_result_bytes)
    issues.push_back({"simulation.sample_every", "the result would be about " + fmt(result_bytes / 1048576.0) +
                                                     " MiB, more than this server's limit of " +
                                                     fmt(lim.max_result_bytes / 1048576.0) +
                                                     " MiB (--max-result-bytes): raise sample_every"});
  const double factor = scenario.stream().realtime_factor();
  if (factor > 0 && s.simulation.duration / factor > lim.max_paced_seconds)
    issues.push_back({"stream.realtime_factor", "paces the run to " + fmt(s.simulation.duration / factor) +
                                                    " s of wall time, more than this server's limit of " +
                                                    fmt(lim.max_paced_seconds) + " s"});
  if (!issues.empty()) return {Code::invalid_argument, "over a server limit", std::move(issues)};
  return {};
}

Status check_idempotency_key(const std::string& key) {
  if (key.size() > kMaxIdempotencyKey)
    return {Code::invalid_argument, "invalid request",
            {{"idempotency_key", "must be at most " + std::to_string(kMaxIdempotencyKey) +
                                     " characters, got " + std::to_string(key.size())}}};
  return {};
}

namespace {

Status missing(const std::string& field) {
  return Status::error(Code::invalid_argument, field + ": is required");
}

}  // namespace

Status check_request(const v1::SubmitScenarioRequest& request) {
  return request.has_scenario() ? Status{} : missing("scenario");
}

Status check_request(const v1::SubmitSweepRequest& request) {
  return request.has_scenario() ? Status{} : missing("scenario");
}

Status check_request(const v1::GetJobRequest& request) {
  return request.job_id().empty() ? missing("job_id") : Status{};
}

Status check_request(const v1::WatchJobRequest& request) {
  return request.job_id().empty() ? missing("job_id") : Status{};
}

Status check_request(const v1::GetResultRequest& request) {
  if (request.job_id().empty()) return missing("job_id");
  if (request.sample_every() < 0)
    return Status::error(Code::invalid_argument, "sample_every: must be >= 1 (or 0 for 1), got " +
                                                     std::to_string(request.sample_every()));
  return {};
}

Status check_request(const v1::CancelJobRequest& request) {
  return request.job_id().empty() ? missing("job_id") : Status{};
}

Status check_request(const v1::GetSweepRequest& request) {
  if (request.sweep_id().empty()) return missing("sweep_id");
  if (request.jobs_from() != 0 && !request.include_jobs())
    return Status::error(Code::invalid_argument, "jobs_from: only with include_jobs, got " +
                                                     std::to_string(request.jobs_from()));
  if (request.page_rows_only() && !request.include_jobs())
    return Status::error(Code::invalid_argument,
                         "page_rows_only: only with include_jobs (a page is the rows that carry jobs)");
  if (request.progress_only() && request.include_jobs())
    return Status::error(Code::invalid_argument, "progress_only: a progress-only request has no rows to carry jobs "
                                                 "(include_jobs is set too)");
  return {};
}

Status check_request(const v1::EvaluateStateRequest& request, const Limits& limits,
                     core::Scenario& scenario, std::vector<core::StateQuery>& queries) {
  if (static_cast<std::size_t>(request.states_size()) > limits.max_eval_states)
    return Status::error(Code::invalid_argument,
                         "states: " + std::to_string(request.states_size()) +
                             " states, more than this server's limit of " +
                             std::to_string(limits.max_eval_states));
  if (Status st = check_scenario_size(request.scenario(), limits); !st.ok()) {
    for (auto& i : st.issues) i.path = i.path.empty() ? "scenario" : "scenario." + i.path;
    return st;
  }
  std::vector<schema::Issue> issues = schema::to_core(request.scenario(), scenario);
  for (auto& i : issues) i.path = "scenario." + i.path;
  // Before any state is evaluated: a reply over the message limit would be
  // built whole and then refused by gRPC.
  const double reply_bytes = state_evaluation_bytes(scenario.arm.dof()) * request.states_size();
  if (issues.empty() && reply_bytes > limits.max_reply_bytes)
    return Status::error(
        Code::invalid_argument,
        "states: " + std::to_string(request.states_size()) + " states of a " + std::to_string(scenario.arm.dof()) +
            "-joint arm make a reply of about " + fmt(reply_bytes / 1048576.0) +
            " MiB, more than this server's limit of " + fmt(limits.max_reply_bytes / 1048576.0) +
            " MiB (--max-message-bytes): at most " +
            std::to_string(static_cast<long long>(limits.max_reply_bytes / state_evaluation_bytes(scenario.arm.dof()))) +
            " states per request for this arm");
  queries.assign(static_cast<std::size_t>(request.states_size()), core::StateQuery{});
  if (issues.empty()) {
    for (int i = 0; i < request.states_size(); ++i)
      for (auto& issue : schema::to_core(request.states(i), scenario, queries[static_cast<std::size_t>(i)],
                                         "states[" + std::to_string(i) + "]"))
        issues.push_back(issue);
  }
  if (!issues.empty()) return {Code::invalid_argument, "invalid request", capped(std::move(issues), limits.max_issues)};
  return {};
}

std::string scenario_hash(const core::Scenario& scenario, const v1::StreamOptions& stream) {
  std::string bytes;
  google::protobuf::io::StringOutputStream raw(&bytes);
  {
    google::protobuf::io::CodedOutputStream out(&raw);
    out.SetSerializationDeterministic(true);
    v1::Scenario full = schema::to_proto(scenario);
    // An option set to its default is the option left out; all defaults
    // serialize to nothing, and such a scenario's hash is what it was
    // before the stream was hashed.
    v1::StreamOptions s = stream;
    if (s.has_enabled() && s.enabled()) s.clear_enabled();
    if (s.has_publish_every() && s.publish_every() == schema::kDefaultPublishEvery) s.clear_publish_every();
    if (s.has_realtime_factor() && s.realtime_factor() == 0.0) s.clear_realtime_factor();
    if (s.ByteSizeLong() > 0) *full.mutable_stream() = s;
    full.SerializeToCodedStream(&out);
  }
  std::uint64_t h = 1469598103934665603ull;
  for (const unsigned char c : bytes) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

}  // namespace impactsim::server
