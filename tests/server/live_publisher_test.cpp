#include "live_publisher.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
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

// Keeps what it is given, as text. With a gate closed, a status waits in
// publish_status (the publisher's thread stuck in a slow sink) until it
// opens.
class RecordingSink final : public LiveSink {
 public:
  void publish_state(const std::string& job_id, std::int64_t index, const core::Sample&, double) override {
    std::lock_guard<std::mutex> lock(mu_);
    records_.push_back("state " + job_id + " " + std::to_string(index));
  }
  void publish_status(const dds::StatusRecord& s) override {
    std::unique_lock<std::mutex> lock(mu_);
    ++entered_;
    cv_.notify_all();
    cv_.wait(lock, [&] { return open_; });
    records_.push_back("status " + s.job_id + " " + s.state_name + " " + std::to_string(s.states_published) +
                       " " + std::to_string(s.impacts.size()));
    impact_times_.clear();
    for (const dds::ImpactRecord& r : s.impacts) impact_times_.push_back(r.time);
  }
  void end_states(const std::string& job_id) override {
    std::lock_guard<std::mutex> lock(mu_);
    records_.push_back("end " + job_id);
  }
  bool wants_states() const override { return wants_.load(); }
  void set_wants_states(bool wants) { wants_ = wants; }
  void set_open(bool open) {
    std::lock_guard<std::mutex> lock(mu_);
    open_ = open;
    cv_.notify_all();
  }
  // Waits until `n` statuses in all came in (published or held at the gate).
  void wait_entered(int n) {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return entered_ >= n; });
  }
  std::vector<std::string> records() {
    std::lock_guard<std::mutex> lock(mu_);
    return records_;
  }
  // The times of the last status's impacts.
  std::vector<double> impact_times() {
    std::lock_guard<std::mutex> lock(mu_);
    return impact_times_;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool open_ = true;
  int entered_ = 0;
  std::atomic<bool> wants_{true};
  std::vector<std::string> records_;
  std::vector<double> impact_times_;
};

v1::Job job_in(const std::string& id, v1::JobState state) {
  v1::Job job;
  job.set_job_id(id);
  job.set_state(state);
  return job;
}

// A job's states go out after its status posted before them (here the
// worker, in on_sample, takes the status out of the box itself: the thread
// gathers for kGather first), 100 jobs in a row.
// Closes the sink's gate and posts the job's status: returns once the
// publisher's thread holds it at the gate (out of the box, not published).
void hold_the_thread(LivePublisher& publisher, RecordingSink& sink, const std::string& job_id, v1::JobState state) {
  sink.set_open(false);
  publisher.on_job(job_in(job_id, state));
  sink.wait_entered(1);
}

TEST(LivePublisher, EverySinkGetsTheSameRecordsInOrder) {
  auto dds_like = std::make_shared<RecordingSink>();
  auto web_like = std::make_shared<RecordingSink>();
  LivePublisher publisher({dds_like, web_like});
  v1::Scenario scenario;
  scenario.mutable_stream()->set_publish_every(5);
  std::vector<std::string> expected;
  for (int j = 0; j < 100; ++j) {
    const std::string id = "j-" + std::to_string(j);
    publisher.on_job(job_in(id, v1::JOB_STATE_RUNNING));
    for (int i = 0; i < 12; ++i) publisher.on_sample(id, scenario, i, core::Sample{}, i / 12.0);
    publisher.on_impact(id, core::ImpactEvent{});
    publisher.flush();
    publisher.on_job(job_in(id, v1::JOB_STATE_SUCCEEDED));
    publisher.flush();
    for (const char* r : {"status # running 0 0", "state # 0", "state # 5", "state # 10", "status # running 3 1",
                          "status # succeeded 3 1", "end #"}) {
      std::string line = r;
      line.replace(line.find('#'), 1, id);
      expected.push_back(line);
    }
  }
  EXPECT_EQ(dds_like->records(), expected);
  EXPECT_EQ(web_like->records(), expected);
  EXPECT_EQ(publisher.statuses_published(), 300);
  EXPECT_EQ(publisher.statuses_replaced(), 0);
}

// While the sink is slow, a job's statuses that come meanwhile replace one
// another: the latest goes out (with every impact so far), in the order the
// jobs came, and the job threads never wait for the sink.
TEST(LivePublisher, AJobsWaitingStatusIsReplacedByItsLatest) {
  auto sink = std::make_shared<RecordingSink>();
  LivePublisher publisher({sink});
  hold_the_thread(publisher, *sink, "a", v1::JOB_STATE_QUEUED);
  publisher.on_job(job_in("b", v1::JOB_STATE_QUEUED));
  publisher.on_job(job_in("a", v1::JOB_STATE_RUNNING));
  publisher.on_impact("a", core::ImpactEvent{});
  publisher.on_job(job_in("b", v1::JOB_STATE_RUNNING));
  publisher.on_job(job_in("a", v1::JOB_STATE_SUCCEEDED));
  EXPECT_EQ(publisher.statuses_replaced(), 3);
  sink->set_open(true);
  publisher.flush();
  const std::vector<std::string> expected = {"status a queued 0 0", "status b running 0 0",
                                             "status a succeeded 0 1", "end a"};
  EXPECT_EQ(sink->records(), expected);
  EXPECT_EQ(publisher.statuses_published(), 3);
}

// A rebounding job's status carries its first impact and the latest ones,
// kStatusImpacts in all, not every one (review: its size grew with each
// impact, and the traffic to every reader with their square).
TEST(LivePublisher, AStatusCarriesTheFirstAndTheLatestImpactsOnly) {
  auto sink = std::make_shared<RecordingSink>();
  LivePublisher publisher({sink});
  publisher.on_job(job_in("r", v1::JOB_STATE_RUNNING));
  for (int i = 0; i < 100; ++i) {
    core::ImpactEvent ev;
    ev.time = i;
    publisher.on_impact("r", ev);
  }
  publisher.on_job(job_in("r", v1::JOB_STATE_SUCCEEDED));
  publisher.flush();
  std::vector<double> expected = {0.0};
  for (int i = 100 - static_cast<int>(kStatusImpacts) + 1; i < 100; ++i) expected.push_back(i);
  EXPECT_EQ(sink->impact_times(), expected);
}

// With no sink that wants states (nobody subscribed) none is handed on,
// and the count of states published, which a watcher waits for, is the same.
TEST(LivePublisher, StatesThatNobodyWantsAreCountedNotSent) {
  auto sink = std::make_shared<RecordingSink>();
  sink->set_wants_states(false);
  LivePublisher publisher({sink});
  v1::Scenario scenario;
  scenario.mutable_stream()->set_publish_every(5);
  publisher.on_job(job_in("j", v1::JOB_STATE_RUNNING));
  for (int i = 0; i < 12; ++i) publisher.on_sample("j", scenario, i, core::Sample{}, i / 12.0);
  publisher.on_job(job_in("j", v1::JOB_STATE_SUCCEEDED));
  publisher.flush();
  const std::vector<std::string> records = sink->records();
  ASSERT_GE(records.size(), 2u);  // the RUNNING status may have been replaced
  EXPECT_EQ(records[records.size() - 2], "status j succeeded 3 0");
  EXPECT_EQ(records.back(), "end j");
  for (const std::string& r : records) EXPECT_NE(r.rfind("state", 0), 0u) << r;
}

// A status that raced a job's end and lost (the QUEUED of a submission
// whose job a cancel ended first) neither replaces the finished status
// waiting for the sink nor follows it once it is out.
TEST(LivePublisher, AFinishedStatusIsTheJobsLast) {
  auto sink = std::make_shared<RecordingSink>();
  LivePublisher publisher({sink});
  hold_the_thread(publisher, *sink, "x", v1::JOB_STATE_RUNNING);
  publisher.on_job(job_in("a", v1::JOB_STATE_CANCELLED));
  publisher.on_job(job_in("a", v1::JOB_STATE_QUEUED));  // waits beside the CANCELLED: dropped
  sink->set_open(true);
  publisher.flush();
  publisher.on_job(job_in("a", v1::JOB_STATE_RUNNING));  // after it went out: dropped
  publisher.on_impact("a", core::ImpactEvent{});
  publisher.flush();
  const std::vector<std::string> expected = {"status x running 0 0", "status a cancelled 0 0", "end a"};
  EXPECT_EQ(sink->records(), expected);
}

// A job's state waits for the job's status that the thread has out (at a
// slow sink), not only for one still in the box.
TEST(LivePublisher, AStateWaitsForItsJobsStatusAtTheSink) {
  auto sink = std::make_shared<RecordingSink>();
  LivePublisher publisher({sink});
  v1::Scenario scenario;
  scenario.mutable_stream()->set_publish_every(1);
  hold_the_thread(publisher, *sink, "a", v1::JOB_STATE_RUNNING);
  std::thread worker([&] { publisher.on_sample("a", scenario, 0, core::Sample{}, 0.0); });
  // Time for the worker to reach the sink if it did not wait (then the
  // state is recorded first); if it is late, the test only loses its edge.
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_TRUE(sink->records().empty()) << sink->records().front();
  sink->set_open(true);
  worker.join();
  publisher.flush();
  const std::vector<std::string> expected = {"status a running 0 0", "state a 0"};
  EXPECT_EQ(sink->records(), expected);
}

// What is still waiting when the publisher goes is published first.
TEST(LivePublisher, PublishesWhatWaitsBeforeItEnds) {
  auto sink = std::make_shared<RecordingSink>();
  {
    LivePublisher publisher({sink});
    for (int i = 0; i < 50; ++i) publisher.on_job(job_in("j-" + std::to_string(i), v1::JOB_STATE_SUCCEEDED));
  }
  const std::vector<std::string> records = sink->records();
  ASSERT_EQ(records.size(), 100u);
  EXPECT_EQ(records.front(), "status j-0 succeeded 0 0");
  EXPECT_EQ(records.back(), "end j-49");
}

}  // namespace
}  // namespace impactsim::server
