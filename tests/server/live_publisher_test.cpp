#include "live_publisher.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace impactsim::server {
namespace {

TEST(LivePublisher, StatusRecordOfAJob) {
  v1::Job job;
  job.set_job_id("x-1");
  job.set_state(v1::JOB_STATE_SUCCEEDED);
  job.mutable_summary()->set_end_reason(v1::END_REASON_IMPACT);
  job.mutable_summary()->mutable_first_impact()->set_impulse(67.8);
  job.mutable_summary()->add_peak_abs_tau(1.0);
  const dds::StatusRecord s = status_record(job, {});
  EXPECT_EQ(s.state_name, "succeeded");
  EXPECT_TRUE(s.finished);
  EXPECT_EQ(s.end_reason, "impact");
  EXPECT_TRUE(s.has_impact);
  EXPECT_EQ(s.impulse, 67.8);
  job.set_state(v1::JOB_STATE_RUNNING);
  EXPECT_FALSE(status_record(job, {}).finished);
}

// Keeps what it is given, as text.
class RecordingSink final : public LiveSink {
 public:
  void publish_state(const std::string& job_id, std::int64_t index, const core::Sample&, double) override {
    records.push_back("state " + job_id + " " + std::to_string(index));
  }
  void publish_status(const dds::StatusRecord& s) override {
    records.push_back("status " + s.job_id + " " + s.state_name + " " + std::to_string(s.states_published) +
                      " " + std::to_string(s.impacts.size()));
  }
  void end_states(const std::string& job_id) override { records.push_back("end " + job_id); }
  std::vector<std::string> records;
};

TEST(LivePublisher, EverySinkGetsTheSameRecords) {
  auto dds_like = std::make_shared<RecordingSink>();
  auto web_like = std::make_shared<RecordingSink>();
  LivePublisher publisher({dds_like, web_like});
  v1::Scenario scenario;
  scenario.mutable_stream()->set_publish_every(5);
  v1::Job job;
  job.set_job_id("j-1");
  job.set_state(v1::JOB_STATE_RUNNING);
  publisher.on_job(job);
  for (int i = 0; i < 12; ++i) publisher.on_sample("j-1", scenario, i, core::Sample{}, i / 12.0);
  publisher.on_impact("j-1", core::ImpactEvent{});
  job.set_state(v1::JOB_STATE_SUCCEEDED);
  publisher.on_job(job);
  const std::vector<std::string> expected = {
      "status j-1 running 0 0", "state j-1 0", "state j-1 5", "state j-1 10", "status j-1 running 3 1",
      "status j-1 succeeded 3 1", "end j-1"};
  EXPECT_EQ(dds_like->records, expected);
  EXPECT_EQ(web_like->records, expected);
}

}  // namespace
}  // namespace impactsim::server
