// What a server operation answers: a code and a message, and for
// INVALID_ARGUMENT every problem with its field path. The service maps it
// onto grpc::Status; nothing here sees gRPC.
#pragma once

#include <string>
#include <vector>

#include "impactsim/core/validation.hpp"

namespace impactsim::server {

enum class Code { ok, invalid_argument, not_found, resource_exhausted, failed_precondition, unavailable, internal, data_loss };

// Why a request was refused, where a caller acts on it (the code alone does
// not say): the service turns it into a machine-readable signal, never into
// words that a client would have to match.
enum class Reason {
  unspecified,
  draining,  // UNAVAILABLE: the server is shutting down and takes no new work
};

struct Status {
  Code code = Code::ok;
  std::string message;
  std::vector<core::ValidationIssue> issues;  // INVALID_ARGUMENT: every problem
  Reason reason = Reason::unspecified;
  bool ok() const { return code == Code::ok; }
  static Status error(Code c, std::string m) { return {c, std::move(m), {}}; }
  // What submissions get once drain() has begun.
  static Status draining() {
    return {Code::unavailable, "the server is shutting down", {}, Reason::draining};
  }
};

}  // namespace impactsim::server
