// The physical and structural rules of a scenario that need no file format
// (schema/ adds its own on top).
#pragma once

#include <string>
#include <vector>

#include "impactsim/core/scenario.hpp"

namespace impactsim::core {

// Longest run accepted by the core, in control periods; servers may set
// lower limits.
inline constexpr double kMaxControlPeriods = 1.0e9;
// The largest |initial.theta[i]|, rad.
inline constexpr double kMaxInitialAngle = 1.0e6;

// One field-level problem with a scenario: "arm.links[1].length", "must be > 0, got -1".
struct ValidationIssue {
  std::string path;
  std::string message;
};
// Reports every problem, not just the first.
std::vector<ValidationIssue> validate(const Scenario& scenario);

}  // namespace impactsim::core
