// The job manager's live-state listener: decides what of a job is published
// live (every job's status, every `stream.publish_every`-th sample of a
// running job, its impacts) and hands the same records to every sink: DDS
// (see impactsim/dds/live_state.hpp) and the web view's hub (live_hub.hpp).
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "impactsim/dds/live_state.hpp"
#include "job_manager.hpp"

namespace impactsim::server {

// The DDS status of a job and the impacts seen so far.
dds::StatusRecord status_record(const v1::Job& job, const std::vector<dds::ImpactRecord>& impacts);

// Where live records go. Called on worker threads; must not block.
class LiveSink {
 public:
  virtual ~LiveSink() = default;
  virtual void publish_state(const std::string& job_id, std::int64_t index, const core::Sample& sample,
                             double progress) = 0;
  virtual void publish_status(const dds::StatusRecord& status) = 0;
  // The job's states are over (its finished status was published).
  virtual void end_states(const std::string& job_id) = 0;
};

// The DDS writers as a sink.
class DdsSink final : public LiveSink {
 public:
  explicit DdsSink(std::unique_ptr<dds::Publisher> publisher) : publisher_(std::move(publisher)) {}
  void publish_state(const std::string& job_id, std::int64_t index, const core::Sample& sample,
                     double progress) override {
    publisher_->publish_state(job_id, index, sample, progress);
  }
  void publish_status(const dds::StatusRecord& status) override { publisher_->publish_status(status); }
  void end_states(const std::string& job_id) override { publisher_->end_states(job_id); }

 private:
  std::unique_ptr<dds::Publisher> publisher_;
};

class LivePublisher final : public JobListener {
 public:
  explicit LivePublisher(std::vector<std::shared_ptr<LiveSink>> sinks) : sinks_(std::move(sinks)) {}

  void on_job(const v1::Job& job) override;
  void on_sample(const std::string& job_id, const v1::Scenario& scenario, std::int64_t sequence,
                 const core::Sample& sample, double progress) override;
  void on_impact(const std::string& job_id, const core::ImpactEvent& event) override;

 private:
  void publish_status(const dds::StatusRecord& status);

  std::vector<std::shared_ptr<LiveSink>> sinks_;
  std::mutex mutex_;
  // Impacts and the last status of jobs still running.
  std::map<std::string, dds::StatusRecord> live_;
  std::map<std::string, std::int64_t> published_;  // joint states per running job
};

}  // namespace impactsim::server
