// What the server benchmarks (load_bench, hostile_bench) share: a process's
// memory from /proc and the latency percentiles of a run.
#pragma once

#include <sys/types.h>

#include <algorithm>
#include <fstream>
#include <string>
#include <vector>

namespace impactsim::bench {

// A "Key:" line of /proc/PID/status in KiB (VmRSS: now, VmHWM: the peak); 0 if unknown.
inline long status_kib(pid_t pid, const std::string& key) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(key, 0) == 0) return std::stol(line.substr(key.size()));
  return 0;
}

// Every client's latencies, sorted, with their percentiles.
struct Latencies {
  explicit Latencies(const std::vector<std::vector<double>>& per_client) {
    for (const auto& l : per_client) all.insert(all.end(), l.begin(), l.end());
    std::sort(all.begin(), all.end());
  }
  double percentile(double p) const {
    return all.empty() ? 0.0 : all[std::min(all.size() - 1, static_cast<std::size_t>(p * all.size()))];
  }
  std::vector<double> all;
};

}  // namespace impactsim::bench
