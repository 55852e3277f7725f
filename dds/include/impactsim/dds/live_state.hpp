// Live state over Cyclone DDS: the topics, their QoS, and a publisher and a
// subscriber that speak plain C++ (no DDS types leak out of this library).
//
//   impactsim/joint_state      impactsim::dds::JointState   RELIABLE (or BEST_EFFORT),
//                                                           KEEP_LAST depth, keyed by job_id
//   impactsim/job_status       impactsim::dds::JobStatus    RELIABLE, TRANSIENT_LOCAL,
//                                                           KEEP_LAST 1 per job (every
//                                                           unfinished job and the last
//                                                           finished_statuses finished ones)
//   rt/impactsim/joint_states  sensor_msgs::msg::dds_::JointState_  (ROS 2), as joint_state
//
// Loopback only unless CYCLONEDDS_URI says otherwise: the participant is
// created with deploy/dds/cyclonedds-loopback.xml (compiled in).
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "impactsim/core/null_space_terms.hpp"
#include "impactsim/core/sample_table.hpp"

namespace impactsim::dds {

inline constexpr const char* kStateTopic = "impactsim/joint_state";
inline constexpr const char* kStatusTopic = "impactsim/job_status";
inline constexpr const char* kRosStateTopic = "rt/impactsim/joint_states";

struct Options {
  int domain = 0;
  bool best_effort_state = false;  // state topic BEST_EFFORT instead of RELIABLE
  int state_depth = 10000;         // KEEP_LAST depth of the state topic, per job
  bool ros_reader = false;         // Subscriber: also read the ROS 2 topic
  bool ros_writer = true;          // Publisher: mirror states to the ROS 2 topic (a second write each)
  // Publisher: the finished jobs whose last status the status writer keeps
  // for late joiners. Beyond it the oldest finished job's instance is
  // unregistered, which drops its status from the writer's history: the
  // history is bounded by the unfinished jobs plus this many, however long
  // the server runs (before, it kept one status per job ever run).
  int finished_statuses = 1024;
};

// The loopback configuration used when CYCLONEDDS_URI is unset.
const char* loopback_config();
// Where the configuration comes from, for logs: the loopback default or $CYCLONEDDS_URI.
std::string config_source();

struct StateRecord {
  std::string job_id;
  std::vector<std::string> names;  // ROS 2 samples only: joint1..jointN
  std::int64_t sample_index = 0;
  double sim_time = 0;
  std::int64_t wall_time_ns = 0;
  std::vector<double> theta, theta_dot, tau;
  double x[2] = {0, 0}, xdot[2] = {0, 0};
  double h = 0, kappa = 0, progress = 0;
  core::TermSet terms = 0;  // null-space terms added (core::kTerms bit order)
};

struct ImpactRecord {
  double time = 0, impulse = 0, h = 0;
  int wall = 0;
};

struct StatusRecord {
  std::string job_id;
  int state = 0;
  std::string state_name;
  double progress = 0, sim_time = 0;
  std::string error;
  std::vector<ImpactRecord> impacts;
  bool finished = false;
  std::string end_reason;
  bool has_impact = false;
  double impact_time = 0, impulse = 0, h_at_impact = 0;
  std::vector<double> peak_abs_tau;
  std::int64_t wall_time_ns = 0;
  // Joint states published for the job so far: a reliable subscriber that
  // sees `finished` waits until it has this many (statuses and states travel
  // on different topics, so the status may arrive first).
  std::int64_t states_published = 0;
  // The publisher's null-space terms in bit order (to decode StateRecord::terms).
  std::vector<std::string> term_names;
};

std::int64_t now_ns();

// One participant per process: writers for the three topics.
class Publisher {
 public:
  static std::unique_ptr<Publisher> create(const Options& options, std::string& error);
  ~Publisher();
  Publisher(const Publisher&) = delete;
  Publisher& operator=(const Publisher&) = delete;

  // Never blocks beyond Cyclone's own queueing (KEEP_LAST writers).
  void publish_state(const std::string& job_id, std::int64_t index, const core::Sample& sample,
                     double progress);
  // A finished status (`status.finished`) counts against
  // Options::finished_statuses. Written while the status writer has a
  // reader; while it has none, held (the latest of each job, within the same
  // bound) and written when one matches: a late joiner gets what the
  // writer's history would have given it, and a server nobody watches
  // writes no status.
  void publish_status(const StatusRecord& status);
  // A job's states are over: unregisters its JointState instance, so that
  // the writer's per-instance history (KEEP_LAST depth slots) is released.
  // Samples already written are still delivered. Called after the job's
  // last publish_state().
  void end_states(const std::string& job_id);
  // Jobs whose JointState instance is registered (a state of theirs was
  // written and end_states() has not come): the instances end_states()
  // unregisters. A job that wrote no state costs end_states() no lookup.
  std::size_t state_instances() const;
  // Readers matched with the state and the ROS 2 writers. Both topics are
  // VOLATILE, so a state is written to each only while it has a reader:
  // with nobody listening, publish_state costs nothing.
  int state_readers() const;
  int ros_readers() const;
  // Readers matched with the status writer.
  int status_readers() const;
  // States written so far to each topic, and statuses to theirs.
  std::int64_t state_writes() const;
  std::int64_t ros_writes() const;
  std::int64_t status_writes() const;

 private:
  Publisher() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class Subscriber {
 public:
  static std::unique_ptr<Subscriber> create(const Options& options, std::string& error);
  ~Subscriber();
  Subscriber(const Subscriber&) = delete;
  Subscriber& operator=(const Subscriber&) = delete;

  // Blocks until data arrives or `timeout` passes; true if there is data.
  bool wait(std::chrono::milliseconds timeout);
  // Takes (removes) what has arrived, in arrival order.
  std::vector<StateRecord> take_states();
  std::vector<StatusRecord> take_statuses();
  std::vector<StateRecord> take_ros_states();  // ROS 2 JointState_ (with Options::ros_reader)
  // Writers this subscriber's state reader has matched (server processes).
  int matched_publishers() const;

 private:
  Subscriber() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace impactsim::dds
