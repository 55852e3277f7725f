// Sweeps before they run: the axes checked and sized before any value is
// built, the grid, and every point's scenario checked as a submission would
// be, with at most kMaxSweepIssues problems listed. And a sweep row from its
// job, for GetSweep.
#pragma once

#include <vector>

#include "impactsim/schema/grid.hpp"
#include "impactsim/v1/service.pb.h"
#include "request_checks.hpp"
#include "status.hpp"

namespace impactsim::server {

// A sweep's axes, and the problems one invalid sweep reports (its points
// are not checked further): each point costs every axis's assignment.
inline constexpr int kMaxSweepAxes = 32;
inline constexpr std::size_t kMaxSweepIssues = 100;
// A Monte Carlo sweep writes every trial's perturbed numbers into its
// points: at most this many in all (trials × numbers per trial).
inline constexpr std::size_t kMaxDrawnNumbers = 1000000;

// What a checked point's job records: its scenario's hash and name.
struct CheckedPoint {
  std::string hash;
  std::string name;
};

// A sweep checked and expanded: every point's scenario, in grid order.

struct SweepPlan {
  std::vector<schema::Axis> axes;
  std::vector<schema::GridPoint> grid;
  std::vector<v1::Scenario> scenarios;
  std::vector<CheckedPoint> checked;  // one per scenario, once the plan is valid
};

// `capacity` is how many jobs the queue can still take: a sweep of more
// points is refused (RESOURCE_EXHAUSTED) once its size is known, before any
// of its scenarios is built.
Status plan_sweep(const v1::SubmitSweepRequest& request, const Limits& limits, SweepPlan& plan,
                  std::size_t capacity = static_cast<std::size_t>(-1));

// The row's state and result columns from its job.
void fill_row(const v1::Job& job, v1::SweepRow& row);
// The row says what `job` ended with (its state and end time): filled from
// it, not from an earlier end of the same job (one that was not durable,
// before a restart ran the job again).
bool filled_from(const v1::SweepRow& row, const v1::Job& job);
// When the last of a sweep's rows ended (SweepRow.finished_at); now if a
// row has no end on record (a row written before rows kept it).
google::protobuf::Timestamp last_row_end(const v1::Sweep& sweep);

}  // namespace impactsim::server
