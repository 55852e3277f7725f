// DDS throughput and latency of impactsim's joint-state topic (a benchmark,
// not a test): a publisher process writes N JointState samples (3 joints)
// as fast as it can; a subscriber process receives them and reports
// samples/s and publish→receive latency p50/p99. scripts/dds-bench.sh puts
// the numbers beside ddsperf's for the same payload size.
//   build/tests/dds_bench --samples 200000 --domain 42
#include <CLI/CLI.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <thread>

#include "impactsim/dds/live_state.hpp"

using namespace impactsim;

int main(int argc, char** argv) {
  CLI::App app{"impactsim DDS joint-state benchmark"};
  long long samples = 200000;
  int domain = 42;
  bool best_effort = false;
  app.add_option("--samples", samples, "Samples to publish (bounded)")->check(CLI::Range(1LL, 10000000LL))->capture_default_str();
  app.add_option("--domain", domain, "DDS domain id")->capture_default_str();
  app.add_flag("--best-effort", best_effort, "BEST_EFFORT instead of RELIABLE");
  bool no_ros = false, ros_reader = false;
  app.add_flag("--no-ros", no_ros, "Do not mirror the samples to the ROS 2 topic (one write per sample)");
  app.add_flag("--ros-reader", ros_reader,
               "The subscriber reads the ROS 2 mirror too (both topics carry every sample; without a ROS 2 "
               "reader the mirror is not written)");
  CLI11_PARSE(app, argc, argv);
  if (no_ros && ros_reader) {
    std::fprintf(stderr, "dds_bench: --ros-reader needs the mirror (drop --no-ros)\n");
    return 2;
  }
  dds::Options o;
  o.domain = domain;
  o.best_effort_state = best_effort;
  o.state_depth = 100000;
  o.ros_writer = !no_ros;

  int ready[2], done[2];
  if (pipe(ready) != 0 || pipe(done) != 0) return 1;
  const pid_t child = fork();  // before any DDS initialisation in this process
  if (child == 0) {
    std::string error;
    dds::Options so = o;
    so.ros_reader = ros_reader;
    auto sub = dds::Subscriber::create(so, error);
    if (!sub) {
      std::fprintf(stderr, "dds_bench: %s\n", error.c_str());
      _exit(1);
    }
    while (sub->matched_publishers() == 0) sub->wait(std::chrono::milliseconds(10));
    const char r = 'r';
    if (write(ready[1], &r, 1) != 1) _exit(1);
    std::vector<double> latency_us;
    latency_us.reserve(static_cast<std::size_t>(samples));
    long long got = 0, got_ros = 0;
    std::chrono::steady_clock::time_point first{}, last{};
    auto idle_since = std::chrono::steady_clock::now();
    while (got < samples || (ros_reader && got_ros < samples)) {
      if (sub->wait(std::chrono::milliseconds(100))) idle_since = std::chrono::steady_clock::now();
      for (const dds::StateRecord& s : sub->take_states()) {
        const auto now = std::chrono::steady_clock::now();
        if (got == 0) first = now;
        last = now;
        latency_us.push_back(static_cast<double>(dds::now_ns() - s.wall_time_ns) / 1000.0);
        ++got;
      }
      if (ros_reader) got_ros += static_cast<long long>(sub->take_ros_states().size());
      if (std::chrono::steady_clock::now() - idle_since > std::chrono::seconds(3)) break;  // stops by itself
    }
    std::sort(latency_us.begin(), latency_us.end());
    const double span = std::chrono::duration<double>(last - first).count();
    auto pct = [&](double p) {
      return latency_us.empty() ? 0.0 : latency_us[std::min(latency_us.size() - 1, static_cast<std::size_t>(p * latency_us.size()))];
    };
    const char* mirror = no_ros ? ", no ROS 2 mirror" : ros_reader ? ", with the ROS 2 mirror read too" : ", with the ROS 2 mirror";
    std::printf("dds_bench: %s%s, %lld of %lld samples received (%lld lost), %.1f kS/s, latency p50 %.1f us, p99 %.1f us",
                best_effort ? "best effort" : "reliable", mirror, got, samples, samples - got,
                span > 0 ? got / span / 1000.0 : 0.0, pct(0.5), pct(0.99));
    if (ros_reader) std::printf("; ROS 2 topic: %lld of %lld samples", got_ros, samples);
    std::printf("\n");
    std::fflush(stdout);
    const bool all = got == samples && (!ros_reader || got_ros == samples);
    _exit(all || best_effort ? 0 : 1);
  }
  std::string error;
  auto pub = dds::Publisher::create(o, error);
  if (!pub) {
    std::fprintf(stderr, "dds_bench: %s\n", error.c_str());
    return 1;
  }
  char r;
  if (read(ready[0], &r, 1) != 1) return 1;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the writer matches the reader back
  core::Sample s;
  s.theta = core::JointVec::Constant(3, 0.1);
  s.theta_dot = core::JointVec::Constant(3, 0.2);
  s.tau = core::JointVec::Constant(3, 10.0);
  const std::string job = "bench-00000001";
  for (long long i = 0; i < samples; ++i) {
    s.t = static_cast<double>(i) * 1e-3;
    pub->publish_state(job, i, s, static_cast<double>(i) / static_cast<double>(samples));
  }
  int status = 0;
  waitpid(child, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 1;
}
