// Sweep grids: a field path and its values per axis, and their cartesian
// product. Shared by impactctl's local sweeps and the server's SubmitSweep.
#pragma once

#include <string>
#include <vector>

namespace impactsim::schema {

// One sweep axis: a field path and its values (YAML scalars).
struct Axis {
  std::string path;
  std::vector<std::string> values;
};
// "PATH=v1,v2,..." or "PATH=start:stop:count" (count evenly spaced values,
// both ends included). Returns false and sets `error` if malformed.
bool parse_axis(const std::string& spec, Axis& axis, std::string& error);
// How many values linspace() would make (count), or 0 with `error` if it
// would refuse them; builds nothing.
std::size_t linspace_size(const std::string& path, double start, double stop, long long count,
                          std::string& error);
// start:stop:count as values; false with `error` if count is not in 1..100000.
bool linspace(const std::string& path, double start, double stop, long long count, Axis& axis,
              std::string& error);

// One point of a grid: a label per axis and the PATH=VALUE overrides.
struct GridPoint {
  std::vector<std::string> labels;
  std::vector<std::string> assignments;
};
// The cartesian product of the axes, first axis slowest.
std::vector<GridPoint> grid(const std::vector<Axis>& axes);

// "a,b,,c" split at `sep` ("a", "b", "", "c"); a trailing separator gives a
// trailing empty part.
std::vector<std::string> split(const std::string& s, char sep);

// The most points a client-side grid may have (sweep --local, and a sweep
// spread over several servers), as --random's kMaxTrials: each point is
// built before the first runs.
inline constexpr std::size_t kMaxGridPoints = 100000;

// Points in a grid of these axes, without building it (0 if none).
std::size_t grid_size(const std::vector<Axis>& axes);

}  // namespace impactsim::schema
