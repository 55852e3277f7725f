// Human-readable and CSV renderings of a result. No physics: everything
// printed comes from the Result message.
#pragma once

#include <ostream>
#include <string>

#include "impactsim/core/arm.hpp"
#include "impactsim/v1/result.pb.h"

namespace impactsim::client {

// False for a run that did not end by its own rules: FAILED, or CANCELLED
// (by a client, or by a server's shutdown), whose numbers are those of the
// part it ran. No verdict, exit code, statistic or figure reads such a
// summary as a whole run's.
inline bool ran_to_its_end(const v1::Summary& s) {
  return s.end_reason() != v1::END_REASON_FAILED && s.end_reason() != v1::END_REASON_CANCELLED;
}

// The summary `impactctl simulate` prints.
std::string format_summary(const v1::Summary& summary);

// One row per sample: t, θ, θ̇, θ̈, τ, x, ẋ, x_d, H, κ, κmax, terms, ‖τ‖;
// with `arm`, also the base, joint and tip positions (px0, py0, … pxn, pyn)
// for stick diagrams.
void write_samples_csv(const v1::Result& result, std::ostream& out,
                       const core::ArmModel* arm = nullptr);

}  // namespace impactsim::client
