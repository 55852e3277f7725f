#include "sweep_planner.hpp"

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <string>
#include <thread>

#include "impactsim/schema/document.hpp"
#include "impactsim/schema/random_trials.hpp"
#include "impactsim/core/number_format.hpp"
#include "timestamp.hpp"

namespace impactsim::server {

using core::fmt;

namespace {
// The longest value schema::linspace writes ("%.15g").
constexpr std::size_t kLinspaceValueBytes = 24;
// The values a whole sweep's rows carry (GetSweep sends them in one reply).
constexpr double kMaxSweepLabelBytes = 4.0 * 1048576;


// One point checked: its scenario, its problems, and what its job records.
struct PointCheck {
  v1::Scenario scenario;
  std::vector<schema::Issue> issues;
  CheckedPoint checked;
};

// Checks points [begin, end) into `out` (sized for every point), in order,
// and stops once its points have kMaxSweepIssues problems: the points after
// that are never read (check_points stops listing there at the latest).
void check_range(const v1::Scenario& base, const Limits& limits, const std::vector<schema::GridPoint>& grid,
                 std::size_t begin, std::size_t end, std::vector<PointCheck>& out) {
  std::size_t found = 0;
  for (std::size_t p = begin; p < end && found < kMaxSweepIssues; ++p) {
    PointCheck& c = out[p];
    c.scenario = base;
    for (const std::string& a : grid[p].assignments)
      for (auto& i : schema::apply_assignment(c.scenario, a)) c.issues.push_back(i);
    core::Scenario converted;
    if (c.issues.empty()) c.issues = check_scenario(c.scenario, limits, converted).issues;
    if (c.issues.empty()) c.checked = {scenario_hash(converted, c.scenario.stream()), converted.name};
    found += c.issues.size();
  }
}

// Points per thread below which a sweep is checked on the caller's alone.
constexpr std::size_t kPointsPerThread = 128;
// Helper threads of all the sweeps being checked at once: at most one per
// core, whatever the number of SubmitSweep calls (a call that finds none
// free checks its points alone).
std::atomic<int> helpers_running{0};

// The scenarios of a set of points, each checked as a submission; at most
// kMaxSweepIssues problems, each naming its point and labels. A big grid is
// checked on helper threads beside the caller's (a grid that comes alone
// finds the workers idle until its points are queued): the same scenarios
// and the same problems, listed in point order.
Status check_points(const v1::Scenario& base, const Limits& limits, SweepPlan& plan) {
  const std::vector<schema::GridPoint>& grid = plan.grid;
  const std::size_t n = grid.size();
  std::vector<PointCheck> checks(n);
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const std::size_t parts = std::min<std::size_t>({static_cast<std::size_t>(cores), 4,
                                                   std::max<std::size_t>(1, n / kPointsPerThread)});
  // What a helper or this thread throws (no memory for a point), rethrown
  // once every helper is joined: as the caller's own would be.
  std::vector<std::exception_ptr> thrown(parts);
  {
    std::vector<std::thread> helpers;
    struct Join {  // every helper, on every path out of this block
      std::vector<std::thread>& threads;
      ~Join() {
        for (std::thread& t : threads) t.join();
      }
    } join{helpers};
    helpers.reserve(parts);
    std::size_t begin = 0;
    for (std::size_t part = 0; part + 1 < parts; ++part) {
      if (helpers_running.fetch_add(1) >= cores) {
        helpers_running.fetch_sub(1);
        break;  // the server's helpers are all at work: the rest on this thread
      }
      const std::size_t end = n * (part + 1) / parts;
      try {
        helpers.emplace_back([&, begin, end, part] {
          try {
            check_range(base, limits, grid, begin, end, checks);
          } catch (...) {
            thrown[part] = std::current_exception();
          }
          helpers_running.fetch_sub(1);
        });
      } catch (...) {
        helpers_running.fetch_sub(1);
        break;  // no thread to be had: the rest on this one
      }
      begin = end;
    }
    try {
      check_range(base, limits, grid, begin, n, checks);
    } catch (...) {
      thrown.back() = std::current_exception();
    }
  }
  for (const std::exception_ptr& e : thrown)
    if (e) std::rethrow_exception(e);
  std::vector<schema::Issue> issues;
  for (std::size_t p = 0; p < n; ++p) {
    if (issues.size() >= kMaxSweepIssues) {
      issues.push_back({"axes", "more problems at later points are not listed (the first " +
                                    std::to_string(kMaxSweepIssues) + " are)"});
      break;
    }
    PointCheck& c = checks[p];
    if (c.issues.empty() && issues.empty()) plan.checked.push_back(std::move(c.checked));
    if (!c.issues.empty()) {
      std::string where = "point " + std::to_string(p) + " (";
      for (std::size_t l = 0; l < grid[p].labels.size(); ++l)
        where += (l ? ", " : "") + plan.axes[l].path + "=" + grid[p].labels[l];
      where += "): ";
      for (auto& i : c.issues) issues.push_back({where + i.path, i.message});
    }
    plan.scenarios.push_back(std::move(c.scenario));
  }
  if (!issues.empty()) return {Code::invalid_argument, "invalid sweep", std::move(issues)};
  return {};
}

Status plan_random(const v1::SubmitSweepRequest& request, const Limits& limits, SweepPlan& plan,
                   std::size_t capacity) {
  const v1::RandomTrials& r = request.random();
  std::vector<schema::Issue> issues;
  if (request.axes_size() > 0) issues.push_back({"axes", "give axes or random, not both"});
  if (r.trials() < 1) issues.push_back({"random.trials", "must be >= 1, got " + std::to_string(r.trials())});
  if (r.perturb_size() > schema::kMaxPerturbations)
    issues.push_back({"random.perturb", std::to_string(r.perturb_size()) + " perturbations, more than the limit of " +
                                            std::to_string(schema::kMaxPerturbations)});
  std::vector<schema::Perturbation> perturbations;
  for (int i = 0; i < r.perturb_size() && i < schema::kMaxPerturbations; ++i) {
    const std::string path = "random.perturb[" + std::to_string(i) + "]";
    if (r.perturb(i).size() > limits.max_name_bytes) {
      issues.push_back({path, "is " + std::to_string(r.perturb(i).size()) + " bytes, more than the limit of " +
                                  std::to_string(limits.max_name_bytes)});
      continue;
    }
    schema::Perturbation p;
    std::string error;
    if (!schema::parse_perturbation(r.perturb(i), p, error)) issues.push_back({path, error});
    perturbations.push_back(p);
  }
  if (!issues.empty()) return {Code::invalid_argument, "invalid sweep", std::move(issues)};
  const std::size_t points = static_cast<std::size_t>(r.trials());
  if (points > limits.max_sweep_points)
    return {Code::invalid_argument, "over a server limit",
            {{"random.trials", std::to_string(points) + " trials, more than this server's limit of " +
                                   std::to_string(limits.max_sweep_points) + " points per sweep"}}};
  if (points > capacity)
    return Status::error(Code::resource_exhausted,
                         "the sweep's " + std::to_string(points) + " jobs do not fit in the queue (room for " +
                             std::to_string(capacity) + " more, --queue-capacity); retry later");
  const std::string& key = request.idempotency_key();
  const std::size_t suffix = 1 + std::to_string(points - 1).size();
  if (!key.empty() && key.size() + suffix > kMaxIdempotencyKey)
    return {Code::invalid_argument, "invalid sweep",
            {{"idempotency_key", "must be at most " + std::to_string(kMaxIdempotencyKey - suffix) +
                                     " characters for a sweep of " + std::to_string(points) + " points"}}};
  schema::TrialPlan trials;
  // One trial first: what one costs (its numbers drawn) bounds them all, so
  // that a request of a few bytes cannot make the server build gigabytes.
  for (const long long n : {1LL, static_cast<long long>(r.trials())}) {
    issues = schema::random_trials(request.scenario(), perturbations, n, r.seed(), trials);
    if (!issues.empty()) {
      for (auto& i : issues)
        i.path = i.path.rfind("perturb", 0) == 0 ? "random." + i.path
                 : i.path == "random"            ? std::string("random.trials")
                                                 : "scenario." + i.path;
      return {Code::invalid_argument, "invalid sweep", capped(std::move(issues), limits.max_issues)};
    }
    if (n == 1) {
      const std::size_t drawn = trials.label_names.size() - 1;  // values, lists counted below
      std::size_t numbers = 0;
      for (const std::string& a : trials.points[0].assignments)
        numbers += static_cast<std::size_t>(std::count(a.begin(), a.end(), ',')) + 1;
      const std::size_t total = std::max(drawn, numbers) * points;
      if (total > kMaxDrawnNumbers)
        return {Code::invalid_argument, "over a server limit",
                {{"random", std::to_string(points) + " trials of " + std::to_string(std::max(drawn, numbers)) +
                                " numbers each are " + std::to_string(total) + " numbers, more than the limit of " +
                                std::to_string(kMaxDrawnNumbers) + " per sweep"}}};
    }
  }
  for (const std::string& name : trials.label_names) plan.axes.push_back({name, {}});
  plan.grid = std::move(trials.points);
  return check_points(trials.canonical, limits, plan);
}

}  // namespace

Status plan_sweep(const v1::SubmitSweepRequest& request, const Limits& limits, SweepPlan& plan,
                  std::size_t capacity) {
  if (Status st = check_scenario_size(request.scenario(), limits); !st.ok()) {
    for (auto& i : st.issues) i.path = i.path.empty() ? "scenario" : "scenario." + i.path;
    return st;
  }
  std::vector<schema::Axis>& axes = plan.axes;
  std::vector<schema::Issue> issues;
  // The axes' sizes first and their values only once the grid is known to be
  // within the limit: a start/stop/count axis may have 100000 values, and a
  // few bytes per axis must not make the server build millions of them.
  if (request.axes_size() > kMaxSweepAxes)
    return {Code::invalid_argument, "invalid sweep",
            {{"axes", std::to_string(request.axes_size()) + " axes, more than the limit of " +
                          std::to_string(kMaxSweepAxes) + " per sweep"}}};
  std::size_t points = 1;       // as schema::grid_size counts: at most 2^40
  std::size_t point_bytes = 0;  // of one point's PATH=VALUE assignments, at most
  std::size_t label_bytes = 0;  // of one row's values, at most
  for (int i = 0; i < request.axes_size(); ++i) {
    const v1::SweepAxis& a = request.axes(i);
    const std::string path = "axes[" + std::to_string(i) + "]";
    if (a.path().empty()) issues.push_back({path + ".path", "is required"});
    if (a.path().size() > limits.max_name_bytes)
      issues.push_back({path + ".path", "is " + std::to_string(a.path().size()) + " bytes, more than the limit of " +
                                            std::to_string(limits.max_name_bytes)});
    std::size_t size = 0;
    if (a.values_size() > 0 && a.count() > 0) {
      issues.push_back({path, "give values or start/stop/count, not both"});
    } else if (a.values_size() > 0) {
      size = static_cast<std::size_t>(a.values_size());
      std::size_t longest = 0;
      for (int j = 0; j < a.values_size(); ++j) {
        const std::string& v = a.values(j);
        longest = std::max(longest, v.size());
        // A value is its row's label too (GetSweep's rows carry it).
        if (v.size() > limits.max_name_bytes && issues.size() < limits.max_issues)
          issues.push_back({path + ".values[" + std::to_string(j) + "]",
                            "is " + std::to_string(v.size()) + " bytes, more than the limit of " +
                                std::to_string(limits.max_name_bytes) + " (--max-name-bytes)"});
      }
      point_bytes += a.path().size() + 1 + longest;
      label_bytes += longest;
    } else {
      std::string error;
      size = schema::linspace_size(a.path(), a.start(), a.stop(), a.count(), error);
      if (size == 0) issues.push_back({path, error});
      point_bytes += a.path().size() + 1 + kLinspaceValueBytes;
      label_bytes += kLinspaceValueBytes;
    }
    if (size > 0) points = points > (std::size_t{1} << 40) / size ? std::size_t{1} << 40 : points * size;
  }
  if (request.has_random()) return plan_random(request, limits, plan, capacity);
  if (request.axes_size() == 0) issues.push_back({"axes", "is required: at least one axis (or random)"});
  if (!issues.empty()) return {Code::invalid_argument, "invalid sweep", std::move(issues)};
  if (points > limits.max_sweep_points)
    return {Code::invalid_argument, "over a server limit",
            {{"axes", "the grid has " + std::to_string(points) + " points, more than this server's "
                      "limit of " + std::to_string(limits.max_sweep_points)}}};
  if (points > capacity)
    return Status::error(Code::resource_exhausted,
                         "the sweep's " + std::to_string(points) + " jobs do not fit in the queue (room for " +
                             std::to_string(capacity) + " more, --queue-capacity); retry later");
  // The rows' values, every one a GetSweep reply carries: they fit in one
  // message with room to spare.
  if (static_cast<double>(label_bytes) * static_cast<double>(points) > kMaxSweepLabelBytes)
    return {Code::invalid_argument, "over a server limit",
            {{"axes", "the sweep's rows would carry up to " +
                          fmt(static_cast<double>(label_bytes) * static_cast<double>(points) / 1048576.0) +
                          " MiB of values (" + std::to_string(points) + " points of up to " +
                          std::to_string(label_bytes) + " bytes), more than this server's limit of " +
                          fmt(kMaxSweepLabelBytes / 1048576.0) + " MiB: fewer points or shorter values"}}};
  // Every point parses all of its assignments: no more of them than a
  // whole scenario may have.
  if (static_cast<double>(point_bytes) > limits.max_scenario_bytes)
    return {Code::invalid_argument, "over a server limit",
            {{"axes", "one point's assignments (PATH=VALUE for every axis) are up to " +
                          std::to_string(point_bytes) + " bytes, more than this server's limit of " +
                          fmt(limits.max_scenario_bytes) + " bytes for a scenario"}}};
  // Point p's job gets the key KEY/p, which enqueue() holds to the same
  // length rule as any key: refused here, before any point is queued.
  const std::string& key = request.idempotency_key();
  const std::size_t suffix = 1 + std::to_string(points - 1).size();
  if (!key.empty() && key.size() + suffix > kMaxIdempotencyKey)
    return {Code::invalid_argument, "invalid sweep",
            {{"idempotency_key",
              "must be at most " + std::to_string(kMaxIdempotencyKey - suffix) + " characters for a sweep of " +
                  std::to_string(points) + " points (point p's job gets KEY/p, at most " +
                  std::to_string(kMaxIdempotencyKey) + " characters), got " + std::to_string(key.size())}}};
  for (const v1::SweepAxis& a : request.axes()) {
    schema::Axis axis;
    axis.path = a.path();
    std::string error;
    if (a.values_size() > 0) {
      axis.values.assign(a.values().begin(), a.values().end());
    } else {
      schema::linspace(a.path(), a.start(), a.stop(), a.count(), axis, error);  // checked above
    }
    axes.push_back(std::move(axis));
  }
  // Every point must be a valid scenario before any is queued.
  plan.grid = schema::grid(axes);
  return check_points(request.scenario(), limits, plan);
}

bool filled_from(const v1::SweepRow& row, const v1::Job& job) {
  return row.state() == job.state() && row.finished_at().seconds() == job.finished_at().seconds() &&
         row.finished_at().nanos() == job.finished_at().nanos();
}

google::protobuf::Timestamp last_row_end(const v1::Sweep& sweep) {
  const auto& rows = sweep.rows();
  if (rows.empty() || !std::all_of(rows.begin(), rows.end(), [](const v1::SweepRow& r) { return r.has_finished_at(); }))
    return now_timestamp();
  google::protobuf::Timestamp last = rows.begin()->finished_at();
  for (const v1::SweepRow& r : rows)
    if (r.finished_at() > last) last = r.finished_at();
  return last;
}

void fill_row(const v1::Job& job, v1::SweepRow& row) {
  row.set_state(job.state());
  const v1::Summary& s = job.summary();
  row.set_end_reason(s.end_reason());
  row.set_has_impact(s.has_first_impact());
  if (s.has_first_impact()) {
    row.set_impact_time(s.first_impact().time());
    row.set_impulse(s.first_impact().impulse());
    row.set_h_at_impact(s.first_impact().h());
  }
  *row.mutable_peak_abs_tau() = s.peak_abs_tau();
  if (job.has_finished_at()) *row.mutable_finished_at() = job.finished_at();
}

}  // namespace impactsim::server
