// Human-readable and CSV renderings of a result. No physics: everything
// printed comes from the Result message.
#pragma once

#include <ostream>
#include <string>

#include "impactsim/core/arm.hpp"
#include "impactsim/v1/result.pb.h"

namespace impactsim::client {

// The summary `impactctl simulate` prints.
std::string format_summary(const v1::Summary& summary);

// One row per sample: t, θ, θ̇, θ̈, τ, x, ẋ, x_d, H, κ, κmax, terms, ‖τ‖;
// with `arm`, also the base, joint and tip positions (px0, py0, … pxn, pyn)
// for stick diagrams.
void write_samples_csv(const v1::Result& result, std::ostream& out,
                       const core::ArmModel* arm = nullptr);

}  // namespace impactsim::client
