#include "live_hub.hpp"

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <thread>

namespace impactsim::server {
namespace {

using namespace std::chrono_literals;

core::Sample sample(double t) {
  core::Sample s;
  s.t = t;
  s.theta = core::JointVec::Constant(3, 0.5);
  s.tau = core::JointVec::Constant(3, -2.0);
  s.x = core::Vec2(1.0, 2.0);
  s.x_desired = core::Vec2(1.5, 2.5);
  s.h = 0.25;
  s.kappa = 1e4;
  s.terms = 0b101;
  return s;
}

dds::StatusRecord status(const std::string& job, const std::string& state, bool finished = false) {
  dds::StatusRecord s;
  s.job_id = job;
  s.state_name = state;
  s.finished = finished;
  s.error = "a \"quoted\" error\n";
  s.impacts.push_back({0.5, -3.25, 0.125, 1});
  return s;
}

std::string drain(LiveHub::Subscription& sub) {
  std::string out;
  sub.next(0ms, out);
  return out;
}

int count(const std::string& text, const std::string& what) {
  int n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST(LiveHub, EventsAreJsonThatSaysWhatTheRecordSays) {
  google::protobuf::Struct state, st;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(state_json("j-1", 40, sample(0.04), 0.5), &state).ok());
  EXPECT_EQ(state.fields().at("job").string_value(), "j-1");
  EXPECT_EQ(state.fields().at("index").number_value(), 40);
  EXPECT_EQ(state.fields().at("theta").list_value().values_size(), 3);
  EXPECT_EQ(state.fields().at("x_desired").list_value().values(1).number_value(), 2.5);
  EXPECT_EQ(state.fields().at("terms").number_value(), 5);
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(status_json(status("j-1", "running")), &st).ok());
  EXPECT_EQ(st.fields().at("error").string_value(), "a \"quoted\" error\n");
  EXPECT_EQ(st.fields().at("impacts").list_value().values(0).struct_value().fields().at("impulse").number_value(),
            -3.25);
  EXPECT_EQ(sse_event("status", "{}"), "event: status\ndata: {}\n\n");
}

TEST(LiveHub, StatusesGoToEveryoneStatesOnlyToThoseWhoFollowTheJob) {
  LiveHub hub;
  std::string error;
  auto all = hub.subscribe("", error);
  auto follows_a = hub.subscribe("a", error);
  auto follows_b = hub.subscribe("b", error);
  ASSERT_TRUE(all && follows_a && follows_b) << error;
  hub.publish_status(status("a", "running"));
  hub.publish_state("a", 10, sample(0.01), 0.1);
  hub.publish_state("a", 20, sample(0.02), 0.2);
  const std::string to_all = drain(*all), to_a = drain(*follows_a), to_b = drain(*follows_b);
  EXPECT_EQ(count(to_all, "event: status"), 1);
  EXPECT_EQ(count(to_all, "event: state"), 0);
  EXPECT_EQ(count(to_a, "event: state"), 2);
  EXPECT_LT(to_a.find("\"index\":10"), to_a.find("\"index\":20"));  // in order
  EXPECT_EQ(count(to_b, "event: state"), 0);
  EXPECT_EQ(count(to_b, "event: status"), 1);
  EXPECT_EQ(drain(*follows_a), "");  // taken
}

// States are wanted while some subscription follows a job: not for one
// that follows statuses only, and no more once the last follower is gone,
// also after the hub closed.
TEST(LiveHub, StatesAreWantedWhileSomebodyFollowsAJob) {
  LiveHub hub;
  std::string error;
  EXPECT_FALSE(hub.wants_states());
  auto all = hub.subscribe("", error);
  ASSERT_TRUE(all) << error;
  EXPECT_FALSE(hub.wants_states());
  auto follows_a = hub.subscribe("a", error);
  auto follows_b = hub.subscribe("b", error);
  ASSERT_TRUE(follows_a && follows_b) << error;
  EXPECT_TRUE(hub.wants_states());
  follows_a.reset();
  EXPECT_TRUE(hub.wants_states());
  hub.close();
  follows_b.reset();
  EXPECT_FALSE(hub.wants_states());
  all.reset();
  EXPECT_FALSE(hub.wants_states());
}

TEST(LiveHub, AReaderThatStopsCostsAtMostItsQueueAndIsToldWhatItMissed) {
  LiveHub hub({4, 16});
  std::string error;
  auto sub = hub.subscribe("a", error);
  ASSERT_TRUE(sub);
  hub.publish_status(status("a", "running"));
  for (int i = 0; i < 10000; ++i) hub.publish_state("a", i, sample(i * 1e-3), 0.0);
  hub.publish_status(status("a", "succeeded", true));
  EXPECT_EQ(sub->dropped(), 10000 + 2 - 16u);
  const std::string out = drain(*sub);
  EXPECT_EQ(count(out, "event: dropped"), 1);
  EXPECT_NE(out.find("{\"count\":" + std::to_string(10000 + 2 - 16) + "}"), std::string::npos);
  // The oldest states went first: both statuses and the newest 14 states are there.
  EXPECT_EQ(count(out, "event: status"), 2);
  EXPECT_EQ(count(out, "event: state"), 14);
  EXPECT_NE(out.find("\"index\":9999"), std::string::npos);
  EXPECT_EQ(out.find("\"index\":9985,"), std::string::npos);
}

TEST(LiveHub, MoreSubscribersThanTheCapAreRefusedNamingTheFlag) {
  LiveHub hub({2, 16});
  std::string error;
  auto a = hub.subscribe("", error), b = hub.subscribe("", error);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(hub.subscribe("", error), nullptr);
  EXPECT_NE(error.find("--http-max-streams 2"), std::string::npos) << error;
  b.reset();  // a closed stream frees its place
  auto c = hub.subscribe("", error);
  EXPECT_NE(c, nullptr);
  EXPECT_EQ(hub.subscribers(), 2u);
}

TEST(LiveHub, CloseWakesAWaitingReaderAndRefusesNewOnes) {
  LiveHub hub;
  std::string error;
  auto sub = hub.subscribe("", error);
  bool open = true;
  std::thread reader([&] {
    std::string out;
    open = sub->next(60s, out);  // returns at close, not after 60 s
  });
  std::this_thread::sleep_for(50ms);
  hub.close();
  reader.join();
  EXPECT_FALSE(open);
  EXPECT_EQ(hub.subscribe("", error), nullptr);
  EXPECT_NE(error.find("shutting down"), std::string::npos);
}

}  // namespace
}  // namespace impactsim::server
