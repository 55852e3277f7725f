// The checks a request must pass before any work is done for it: the
// request's own fields, the scenario against the server's limits, the
// idempotency key. Pure (no state, no gRPC), so that the fuzz targets run
// exactly these.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "impactsim/core/evaluate_state.hpp"
#include "impactsim/core/scenario.hpp"
#include "impactsim/core/validation.hpp"
#include "impactsim/v1/service.pb.h"
#include "status.hpp"

namespace impactsim::server {

// Server-side limits on what one request may ask for.
struct Limits {
  double max_duration = 600.0;       // simulated seconds per job
  double max_steps = 1.0e7;          // control periods per job
  double max_samples = 2.0e6;        // stored samples per job
  std::size_t max_sweep_points = 10000;
  std::size_t max_eval_states = 10000;
  double max_result_bytes = 256.0 * 1048576;  // stored samples per job, bytes
  double max_scenario_bytes = 65536;          // one scenario, serialized
  double max_paced_seconds = 3600;            // duration / stream.realtime_factor
  std::size_t max_walls = 64;                 // walls per scenario
  std::size_t max_name_bytes = 256;           // the scenario's name, a sweep axis's path
  std::size_t max_issues = 100;               // problems listed in one rejection
  std::size_t max_streams = 256;              // WatchJob and GetResult streams open at once
  double max_reply_bytes = 16.0 * 1048576;    // one response message (--max-message-bytes)
};

// How an id (or any client-given text) is quoted in a message: whole when it
// is short, else its first kMaxQuotedBytes bytes and its length.
inline constexpr std::size_t kMaxQuotedBytes = 64;
std::string quoted(const std::string& text);

// At most `limit` problems, and a last one that says how many were left out.
std::vector<core::ValidationIssue> capped(std::vector<core::ValidationIssue> issues, std::size_t limit);

// A token comparison whose time does not depend on where the texts differ
// (the gRPC API and the web view check the bearer token with it).
bool constant_time_equal(std::string_view a, std::string_view b);

inline constexpr std::size_t kMaxIdempotencyKey = 128;

// A result's impact events go to a GetResult reader in one message, and a
// running job keeps them in memory: at most this many bytes of them
// (estimated, impact_event_bytes() each times simulation.max_impacts).
inline constexpr double kMaxImpactBytes = 4.0 * 1048576;
// One impact event of an arm of `dof` joints, serialized, about (its five
// joint vectors, its two task vectors, the scalars and the framing).
inline double impact_event_bytes(int dof) { return 109.0 + 40.0 * dof; }
// One state's evaluation of an arm of `dof` joints in an EvaluateState
// reply, serialized, about (M, the vectors of the controller and its terms).
inline double state_evaluation_bytes(int dof) { return 9.0 * (dof * dof + 12.0 * dof + 24.0); }

Status check_request(const v1::SubmitScenarioRequest& request);
Status check_request(const v1::SubmitSweepRequest& request);
Status check_request(const v1::GetJobRequest& request);
Status check_request(const v1::WatchJobRequest& request);
Status check_request(const v1::GetResultRequest& request);
Status check_request(const v1::CancelJobRequest& request);
Status check_request(const v1::GetSweepRequest& request);
// EvaluateState: the number of states against `limits`, the scenario and
// every state; `scenario` and `queries` are usable only if it is ok.
Status check_request(const v1::EvaluateStateRequest& request, const Limits& limits,
                     core::Scenario& scenario, std::vector<core::StateQuery>& queries);

// The sizes of a scenario, before any conversion: its serialized bytes, its
// walls, its name. What costs work in proportion to the request is refused
// here, first.
Status check_scenario_size(const v1::Scenario& scenario, const Limits& limits);
// check_scenario_size, validation (schema::to_core) and then the server's
// limits, with at most limits.max_issues problems listed; `converted` is
// usable only if it is ok.
Status check_scenario(const v1::Scenario& scenario, const Limits& limits, core::Scenario& converted);
// At most kMaxIdempotencyKey characters.
Status check_idempotency_key(const std::string& key);

// FNV-1a 64 of the fully specified scenario's deterministic serialization,
// and of its stream options (`stream`, the submitted scenario's: they are
// not the core's), unless they are all defaults: the idempotency check's
// "the same scenario" covers how the job streams and is paced too.
std::string scenario_hash(const core::Scenario& scenario, const v1::StreamOptions& stream = {});

}  // namespace impactsim::server
