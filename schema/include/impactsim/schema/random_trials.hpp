// Monte Carlo trials: N seeded random perturbations of one scenario, as the
// points of a sweep. Shared by impactctl's local sweeps and the server's
// SubmitSweep, so that the same seed gives the same trials bit for bit on
// every path.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/grid.hpp"
#include "impactsim/v1/scenario.pb.h"

namespace impactsim::schema {

inline constexpr long long kMaxTrials = 100000;
inline constexpr int kMaxPerturbations = 32;

// "PATH=±A" (or "+-A"): the value plus a uniform draw from [−A, A);
// "PATH=±A%": the value times 1 + a draw from [−A/100, A/100). PATH names a
// number, a list of numbers (each entry drawn on its own) or an entry of one
// (walls[0].point[0]); `[*]` stands for every index of a list
// (arm.links[*].mass).
struct Perturbation {
  std::string path;
  double amount = 0.0;
  bool relative = false;
};
bool parse_perturbation(const std::string& spec, Perturbation& p, std::string& error);

struct TrialPlan {
  // The scenario a point's assignments apply to: `base` as given, so that a
  // trial is `base` with --set PATH=VALUE of each value drawn, and what a
  // default derives from a perturbed field (a link's inertia from its mass,
  // simulation.duration from the trajectory's) follows it, and the fields
  // the core scenario has not (stream) stay. Only where `base` leaves out
  // what a perturbation names is it written out: the paper's arm's links.
  // A perturbation's nominal value is read with every default written out.
  v1::Scenario canonical;
  // "trial", then one per perturbed value (the [*] expanded).
  std::vector<std::string> label_names;
  // Trial t's labels: t, then the values drawn; its PATH=VALUE assignments.
  std::vector<GridPoint> points;
};

// The trials of `base`. Trial t draws from its own stream (splitmix64 of
// the seed and t), so that the first k trials of N are the k trials of k.
// Issues name the perturbation ("perturb[1]: ...") or the base scenario.
std::vector<Issue> random_trials(const v1::Scenario& base, const std::vector<Perturbation>& perturbations,
                                 long long trials, std::uint64_t seed, TrialPlan& plan);

}  // namespace impactsim::schema
