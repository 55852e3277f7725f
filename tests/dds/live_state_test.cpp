// The DDS publisher and subscriber in one process, on a domain of their own.
#include "impactsim/dds/live_state.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <map>
#include <set>
#include <thread>

#include "support/dds_domain.hpp"

namespace impactsim::dds {
namespace {

using namespace std::chrono_literals;

using impactsim::testing::reserve_dds_domain;

core::Sample sample(double t, int n) {
  core::Sample s;
  s.t = t;
  s.theta = core::JointVec::Constant(n, t);
  s.theta_dot = core::JointVec::Constant(n, 2 * t);
  s.tau = core::JointVec::Constant(n, -t);
  s.x = core::Vec2(1, t);
  s.h = 0.5;
  s.kappa = 3;
  s.terms = core::term_bit(core::Term::torque) | core::term_bit(core::Term::damping);
  return s;
}

// Waits (bounded) until `pred` holds while draining the subscriber.
template <typename F>
bool eventually(F&& pred) {
  for (int i = 0; i < 300; ++i) {
    if (pred()) return true;
    std::this_thread::sleep_for(20ms);
  }
  return pred();
}

// What `take` brings in until there are at least `count` records (bounded
// by eventually()'s patience).
std::vector<StateRecord> take_at_least(std::size_t count, Subscriber& sub,
                                       std::vector<StateRecord> (Subscriber::*take)()) {
  std::vector<StateRecord> got;
  eventually([&] {
    sub.wait(10ms);
    for (auto& s : (sub.*take)()) got.push_back(std::move(s));
    return got.size() >= count;
  });
  return got;
}

TEST(LiveState, LoopbackConfigPinsLoopback) {
  const std::string xml = loopback_config();
  EXPECT_NE(xml.find("<NetworkInterface name=\"lo\"/>"), std::string::npos);
  EXPECT_NE(xml.find("<AllowMulticast>false</AllowMulticast>"), std::string::npos);
  EXPECT_NE(xml.find("<Peer Address=\"127.0.0.1\"/>"), std::string::npos);
  EXPECT_NE(xml.find("<ParticipantIndex>auto</ParticipantIndex>"), std::string::npos);
  EXPECT_NE(xml.find("MaxAutoParticipantIndex"), std::string::npos);
  // An ACK request with every write, or a busy KEEP_LAST writer is never acknowledged.
  EXPECT_NE(xml.find("<HeartbeatInterval>1 us</HeartbeatInterval>"), std::string::npos);
  if (std::getenv("CYCLONEDDS_URI") == nullptr) {
    EXPECT_NE(config_source().find("loopback"), std::string::npos);
  }
}

// The tests' domains (support/dds_domain.hpp): a domain is held by one
// claim at a time, in this process as in any other.
TEST(LiveState, EachTestDomainIsClaimedOnce) {
  std::set<int> claimed;
  for (int i = 0; i < 5; ++i) {
    const int d = reserve_dds_domain();
    EXPECT_GE(d, impactsim::testing::kFirstTestDomain);
    EXPECT_LE(d, impactsim::testing::kLastTestDomain);
    EXPECT_TRUE(claimed.insert(d).second) << "domain " << d << " claimed twice";
  }
}

TEST(LiveState, StatesStatusesAndRosStatesArriveReliablyInOrder) {
  Options o;
  o.domain = reserve_dds_domain();
  std::string error;
  o.ros_reader = true;
  auto pub = Publisher::create(o, error);
  ASSERT_TRUE(pub) << error;
  auto sub = Subscriber::create(o, error);
  ASSERT_TRUE(sub) << error;
  ASSERT_TRUE(eventually([&] { return sub->matched_publishers() > 0; }));
  std::this_thread::sleep_for(200ms);  // let the writer match the reader back
  for (int i = 0; i < 500; ++i) pub->publish_state(i % 2 ? "job-b" : "job-a", i / 2, sample(i * 1e-3, 3), 0.1);
  StatusRecord st;
  st.job_id = "job-a";
  st.state = 3;
  st.state_name = "succeeded";
  st.finished = true;
  st.impacts = {{1.18, 135.35, 0.034, 0}};
  pub->publish_status(st);

  std::vector<StateRecord> states, ros;
  std::vector<StatusRecord> statuses;
  ASSERT_TRUE(eventually([&] {
    sub->wait(10ms);
    for (auto& s : sub->take_states()) states.push_back(std::move(s));
    for (auto& s : sub->take_ros_states()) ros.push_back(std::move(s));
    for (auto& s : sub->take_statuses()) statuses.push_back(std::move(s));
    return states.size() == 500 && ros.size() == 500 && !statuses.empty();
  })) << states.size() << " states, " << ros.size() << " ROS states, " << statuses.size() << " statuses";
  // Per job: every index exactly once, in order; the keys keep them apart.
  std::int64_t next_a = 0, next_b = 0;
  for (const auto& s : states) {
    std::int64_t& next = s.job_id == "job-a" ? next_a : next_b;
    EXPECT_EQ(s.sample_index, next++);
    ASSERT_EQ(s.theta.size(), 3u);
    EXPECT_EQ(s.theta[0], s.sim_time);
    EXPECT_EQ(s.tau[2], -s.sim_time);
    EXPECT_EQ(s.terms, core::term_bit(core::Term::torque) | core::term_bit(core::Term::damping));
  }
  EXPECT_EQ(next_a, 250);
  EXPECT_EQ(next_b, 250);
  EXPECT_EQ(ros[0].names, (std::vector<std::string>{"joint1", "joint2", "joint3"}));
  EXPECT_TRUE(ros[0].job_id == "job-a" || ros[0].job_id == "job-b");  // header.frame_id
  EXPECT_EQ(statuses.back().state_name, "succeeded");
  ASSERT_EQ(statuses.back().impacts.size(), 1u);
  EXPECT_EQ(statuses.back().impacts[0].impulse, 135.35);
  // The term list travels with every status, in bit order.
  ASSERT_EQ(statuses.back().term_names.size(), static_cast<std::size_t>(core::kTermCount));
  for (const core::TermInfo& t : core::kTerms)
    EXPECT_EQ(statuses.back().term_names[static_cast<std::size_t>(t.term)], t.name);
}

TEST(LiveState, EachStateTopicIsWrittenOnlyWhileAReaderListens) {
  Options o;
  o.domain = reserve_dds_domain();
  std::string error;
  auto pub = Publisher::create(o, error);
  ASSERT_TRUE(pub) << error;
  EXPECT_EQ(pub->state_readers(), 0);
  EXPECT_EQ(pub->ros_readers(), 0);
  for (int i = 0; i < 10; ++i) pub->publish_state("job-x", i, sample(i * 1e-3, 3), 0.1);  // to no one
  EXPECT_EQ(pub->state_writes(), 0);
  EXPECT_EQ(pub->ros_writes(), 0);
  // A reader of the state topic alone: the mirror stays unwritten.
  auto sub = Subscriber::create(o, error);
  ASSERT_TRUE(sub) << error;
  ASSERT_TRUE(eventually([&] { return pub->state_readers() == 1; }));
  EXPECT_EQ(pub->ros_readers(), 0);
  for (int i = 0; i < 100; ++i) pub->publish_state("job-y", i, sample(i * 1e-3, 3), 0.2);
  const std::vector<StateRecord> states = take_at_least(100, *sub, &Subscriber::take_states);
  ASSERT_EQ(states.size(), 100u);
  EXPECT_EQ(states.front().job_id, "job-y");
  EXPECT_EQ(states.front().sample_index, 0);
  EXPECT_EQ(pub->state_writes(), 100);
  EXPECT_EQ(pub->ros_writes(), 0) << "no ROS 2 reader: the mirror is not written";
  // A ROS 2 reader joins: both topics are written.
  Options ro = o;
  ro.ros_reader = true;
  auto ros_sub = Subscriber::create(ro, error);
  ASSERT_TRUE(ros_sub) << error;
  ASSERT_TRUE(eventually([&] { return pub->ros_readers() == 1 && pub->state_readers() == 2; }));
  for (int i = 0; i < 50; ++i) pub->publish_state("job-z", i, sample(i * 1e-3, 3), 0.3);
  const std::vector<StateRecord> ros = take_at_least(50, *ros_sub, &Subscriber::take_ros_states);
  ASSERT_EQ(ros.size(), 50u);
  EXPECT_EQ(ros.front().job_id, "job-z");
  EXPECT_EQ(pub->state_writes(), 150);
  EXPECT_EQ(pub->ros_writes(), 50);
  // And the readers gone, the counts go back to 0.
  sub.reset();
  ros_sub.reset();
  EXPECT_TRUE(eventually([&] { return pub->state_readers() == 0 && pub->ros_readers() == 0; }));
}

TEST(LiveState, LateJoinerGetsTheLatestStatusOfEveryJob) {
  Options o;
  o.domain = reserve_dds_domain();
  std::string error;
  auto pub = Publisher::create(o, error);
  ASSERT_TRUE(pub) << error;
  for (const char* id : {"j1", "j2", "j3"}) {
    for (const char* state : {"queued", "running", "succeeded"}) {
      StatusRecord st;
      st.job_id = id;
      st.state_name = state;
      st.finished = std::string(state) == "succeeded";
      pub->publish_status(st);
    }
  }
  auto late = Subscriber::create(o, error);
  ASSERT_TRUE(late) << error;
  std::vector<StatusRecord> got;
  ASSERT_TRUE(eventually([&] {
    late->wait(10ms);
    for (auto& s : late->take_statuses()) got.push_back(std::move(s));
    return got.size() >= 3;
  }));
  std::this_thread::sleep_for(100ms);
  for (auto& s : late->take_statuses()) got.push_back(std::move(s));
  ASSERT_EQ(got.size(), 3u) << "one status per job: the latest";
  for (const auto& s : got) {
    EXPECT_EQ(s.state_name, "succeeded");
    EXPECT_TRUE(s.finished);
  }
}

// The status writer keeps every unfinished job's status and the last
// Options::finished_statuses finished ones: a late joiner sees exactly
// those, so the writer's history is bounded however many jobs have run.
TEST(LiveState, EndStatesUnregistersTheInstancesOfJobsThatWroteStatesAndNoOthers) {
  Options o;
  o.domain = reserve_dds_domain();
  std::string error;
  auto pub = Publisher::create(o, error);
  ASSERT_TRUE(pub) << error;
  pub->publish_state("unread", 0, sample(0, 3), 0.1);  // no reader: not written, no instance
  EXPECT_EQ(pub->state_instances(), 0u);
  auto sub = Subscriber::create(o, error);
  ASSERT_TRUE(sub) << error;
  ASSERT_TRUE(eventually([&] { return pub->state_readers() == 1; }));
  for (int i = 0; i < 3; ++i) pub->publish_state("a", i, sample(i * 1e-3, 3), 0.5);
  pub->publish_state("b", 0, sample(0, 3), 0.5);
  EXPECT_EQ(pub->state_instances(), 2u);
  pub->end_states("never-wrote");  // nothing to unregister
  pub->end_states("unread");
  EXPECT_EQ(pub->state_instances(), 2u);
  pub->end_states("a");
  EXPECT_EQ(pub->state_instances(), 1u);
  pub->end_states("a");  // twice: once
  EXPECT_EQ(pub->state_instances(), 1u);
  pub->end_states("b");
  EXPECT_EQ(pub->state_instances(), 0u);
  // The states written before their instance's end are still delivered.
  EXPECT_EQ(take_at_least(4, *sub, &Subscriber::take_states).size(), 4u);
}

TEST(LiveState, TheStatusWriterKeepsTheLastFinishedStatusesAndEveryUnfinishedOne) {
  Options o;
  o.domain = reserve_dds_domain();
  o.finished_statuses = 4;
  std::string error;
  auto pub = Publisher::create(o, error);
  ASSERT_TRUE(pub) << error;
  auto status = [&](const std::string& id, bool finished) {
    StatusRecord st;
    st.job_id = id;
    st.state_name = finished ? "succeeded" : "running";
    st.finished = finished;
    pub->publish_status(st);
  };
  status("running-1", false);
  for (int i = 1; i <= 10; ++i) {
    status("j" + std::to_string(i), false);
    status("j" + std::to_string(i), true);
    if (i == 9) status("j9", true);  // a finished status written twice counts once
  }
  status("running-2", false);
  EXPECT_EQ(pub->status_writes(), 0) << "no reader: the statuses are held, not written";
  auto late = Subscriber::create(o, error);
  ASSERT_TRUE(late) << error;
  std::set<std::string> got;
  ASSERT_TRUE(eventually([&] {
    late->wait(10ms);
    for (auto& s : late->take_statuses()) got.insert(s.job_id + ":" + s.state_name);
    return got.size() >= 6;
  }));
  std::this_thread::sleep_for(100ms);
  for (auto& s : late->take_statuses()) got.insert(s.job_id + ":" + s.state_name);
  EXPECT_EQ(got, (std::set<std::string>{"running-1:running", "running-2:running", "j7:succeeded", "j8:succeeded",
                                        "j9:succeeded", "j10:succeeded"}));
  EXPECT_EQ(pub->status_writes(), 6) << "written once a reader matched: the kept ones alone";
}

// Statuses written while a reader listens, then held while none does: the
// next joiner gets the latest kept status of each job, from the writer's
// history and from what was held, and not those of jobs that fell out of
// the finished window meanwhile (their instances unregistered).
TEST(LiveState, StatusesHeldWhileNoReaderListensReachTheNextJoiner) {
  Options o;
  o.domain = reserve_dds_domain();
  o.finished_statuses = 2;
  std::string error;
  auto pub = Publisher::create(o, error);
  ASSERT_TRUE(pub) << error;
  auto status = [&](const std::string& id, const char* state, bool finished) {
    StatusRecord st;
    st.job_id = id;
    st.state_name = state;
    st.finished = finished;
    pub->publish_status(st);
  };
  auto first = Subscriber::create(o, error);
  ASSERT_TRUE(first) << error;
  ASSERT_TRUE(eventually([&] { return pub->status_readers() == 1; }));
  status("a1", "succeeded", true);
  status("a2", "succeeded", true);
  status("r", "queued", false);
  EXPECT_EQ(pub->status_writes(), 3);
  std::size_t first_got = 0;
  ASSERT_TRUE(eventually([&] {
    first->wait(10ms);
    first_got += first->take_statuses().size();
    return first_got >= 3;
  }));
  first.reset();
  ASSERT_TRUE(eventually([&] { return pub->status_readers() == 0; }));
  status("r", "running", false);   // held: newer than the written one
  status("a3", "succeeded", true);  // a1 falls out of the window (written: unregistered)
  status("b", "running", false);
  status("b", "failed", true);      // a2 falls out
  EXPECT_EQ(pub->status_writes(), 3) << "no reader: held";
  auto next = Subscriber::create(o, error);
  ASSERT_TRUE(next) << error;
  std::map<std::string, std::string> latest;
  ASSERT_TRUE(eventually([&] {
    next->wait(10ms);
    for (auto& s : next->take_statuses()) latest[s.job_id] = s.state_name;
    return latest.size() >= 3 && latest["r"] == "running";
  }));
  std::this_thread::sleep_for(100ms);
  for (auto& s : next->take_statuses()) latest[s.job_id] = s.state_name;
  EXPECT_EQ(latest, (std::map<std::string, std::string>{{"r", "running"}, {"a3", "succeeded"}, {"b", "failed"}}));
  EXPECT_EQ(pub->status_writes(), 6) << "the three held statuses, written once";
  // With a reader matched, a status is written at once.
  status("c", "queued", false);
  EXPECT_EQ(pub->status_writes(), 7);
}

}  // namespace
}  // namespace impactsim::dds
