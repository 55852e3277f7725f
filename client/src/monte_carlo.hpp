// Monte Carlo robustness (issue 16, part 4): `impactctl sweep --random N`
// runs N seeded random perturbations of a scenario (schema/random_trials.hpp,
// the same trials locally and on a server) and reports the spread of what
// matters: impulse, peak torque and the jump metrics as percentiles, how
// often a limit was exceeded, and how many trials hit a wall at all.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "batch.hpp"
#include "impactsim/schema/random_trials.hpp"

namespace impactsim::client {

// The trials --random/--seed/--perturb ask for; false with the problems
// (naming --perturb and the rule) on `err`.
bool plan_trials(const v1::Scenario& base, long long trials, std::uint64_t seed,
                 const std::vector<std::string>& perturb, schema::TrialPlan& plan, std::ostream& err);

// Percentiles by nearest rank (the ⌈q·n⌉-th smallest), over the trials that
// have the value.
struct Quantiles {
  int count = 0;
  double p5 = 0, p50 = 0, p95 = 0, max = 0, mean = 0;
  // (p95 − p5) / p50: the spread the goal bounds (0 without values).
  double spread() const { return count > 0 && p50 != 0.0 ? (p95 - p5) / p50 : 0.0; }
};
Quantiles quantiles(std::vector<double> values);

struct TrialStatistics {
  int trials = 0, valid = 0, failed = 0, cancelled = 0, with_impact = 0;
  Quantiles impulse;            // N·s, trials with an impact
  Quantiles floor_ratio;        // impulse / the trial's floor
  Quantiles peak_torque;        // max_i peak |τ_i| before the first impact, N·m
  Quantiles velocity_jump;      // max_i |Δθ̇_i| over the impacts, rad/s
  Quantiles post_impact_speed;  // max_i |θ̇⁺_i|, rad/s
  Quantiles joint_impulse;      // max_i |(JᵀnF)_i|, N·m·s
  int torque_exceeded = 0;      // trials with some |τ_i| > τL_i before the first impact
  int impact_bound_exceeded = 0;  // trials with an impact over an impact bound
  int warned = 0;               // trials with any run-health warning
};
TrialStatistics trial_statistics(const std::vector<BatchRow>& rows);

// The statistics as a text block: one line per quantity.
void print_trial_statistics(const TrialStatistics& stats, std::ostream& out);

}  // namespace impactsim::client
