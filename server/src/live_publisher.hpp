// The job manager's live-state listener: decides what of a job is published
// live (every job's status, every `stream.publish_every`-th sample of a
// running job, its impacts) and hands the same records to every sink: DDS
// (see impactsim/dds/live_state.hpp) and the web view's hub (live_hub.hpp).
//
// Statuses go out from a thread of the publisher's own, the latest of each
// job: a status posted while an older one of the same job still waits
// replaces it (its impacts are the job's so far, so nothing but the
// intermediate state is lost). The job's threads (the submitting RPC, the
// worker, the store writer) thus never wait for the one status writer,
// which they took turns at before (a 1000-point sweep's workers blocked in
// it about 250 times), and a busy server writes fewer statuses than a job
// goes through states, as a KEEP_LAST 1 reader would see them anyway. A
// job's statuses stay in order (the order on_job and on_impact made them,
// under one lock), and in order with its joint states: a state is
// published only after the job's status posted before it. Once a job's
// finished status is posted, a later status of the job (one that raced it:
// the QUEUED of a submission whose job a cancel ended first) is dropped,
// for the last kEndedKept jobs that ended.
//
// Only while nobody follows states (no DDS state reader, no browser
// following a job) do the job threads never wait: with a state reader, a
// worker publishes its job's waiting status itself, before the state.
#pragma once

#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "impactsim/dds/live_state.hpp"
#include "job_manager.hpp"

namespace impactsim::server {

// The DDS status of a job and the impacts seen so far.
dds::StatusRecord status_record(const v1::Job& job, const std::vector<dds::ImpactRecord>& impacts);

// Where live records go. Called on the publisher's thread (statuses) and on
// worker threads (states, and the status a state waits for); must not block.
class LiveSink {
 public:
  virtual ~LiveSink() = default;
  virtual void publish_state(const std::string& job_id, std::int64_t index, const core::Sample& sample,
                             double progress) = 0;
  virtual void publish_status(const dds::StatusRecord& status) = 0;
  // The job's states are over (its finished status was published).
  virtual void end_states(const std::string& job_id) = 0;
  // Whether a state would reach anyone now (a cheap check, no lock).
  virtual bool wants_states() const = 0;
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
  bool wants_states() const override { return publisher_->state_readers() > 0 || publisher_->ros_readers() > 0; }

 private:
  std::unique_ptr<dds::Publisher> publisher_;
};

// A job's status carries its first impact and at most this many in all
// (the first and the latest), however many it has.
inline constexpr std::size_t kStatusImpacts = 16;

class LivePublisher final : public JobListener {
 public:
  // How long the thread, woken by a status, gathers more before it
  // publishes: the most a status waits on an idle server.
  static constexpr std::chrono::milliseconds kGather{2};
  // Jobs that ended whose later statuses are dropped (the last ones).
  static constexpr std::size_t kEndedKept = 4096;

  explicit LivePublisher(std::vector<std::shared_ptr<LiveSink>> sinks);
  // Publishes the statuses still waiting, then ends its thread.
  ~LivePublisher() override;
  LivePublisher(const LivePublisher&) = delete;
  LivePublisher& operator=(const LivePublisher&) = delete;

  void on_job(const v1::Job& job) override;
  void on_sample(const std::string& job_id, const v1::Scenario& scenario, std::int64_t sequence,
                 const core::Sample& sample, double progress) override;
  void on_impact(const std::string& job_id, const core::ImpactEvent& event) override;

  // Returns once no status waits to be published (every one posted before
  // the call is out, or replaced by a later one that is).
  void flush();
  // Statuses published, and statuses replaced before they were (counters).
  std::int64_t statuses_published() const;
  std::int64_t statuses_replaced() const;

 private:
  // Queues the status for the thread (replacing the job's waiting one;
  // mutex_ held).
  void post(dds::StatusRecord status);
  // Out of the box: the job's waiting status, or with null the next one
  // in turn (none: nothing waits). publish_mu_ held; publish() what it gives.
  std::optional<dds::StatusRecord> take(const std::string* job_id);
  // A state to every sink, after the job's status posted before it.
  void publish_state(const std::string& job_id, std::int64_t sequence, const core::Sample& sample,
                     double progress);
  // To every sink; a finished status ends the job's states (publish_mu_ held).
  void publish(const dds::StatusRecord& status);
  // The joint states published so far for the job; `forget`: it ended.
  std::int64_t states_published(const std::string& job_id, bool forget);
  void loop();

  std::vector<std::shared_ptr<LiveSink>> sinks_;
  std::mutex mutex_;
  // Impacts and the last status of jobs still running.
  std::map<std::string, dds::StatusRecord> live_;
  // Joint states per running job (count_mu_, taken after mutex_ if both are).
  std::mutex count_mu_;
  std::unordered_map<std::string, std::int64_t> published_;
  std::unordered_set<std::string> ended_;  // the last kEndedKept jobs that ended, and in order:
  std::deque<std::string> ended_order_;

  // Held while a record goes to the sinks, taken before box_mu_: a job's
  // status taken from the box is out before any later state of the job.
  std::mutex publish_mu_;
  mutable std::mutex box_mu_;
  std::condition_variable box_cv_, idle_cv_;
  // The waiting statuses, one per job, and the jobs in the order they
  // came; a job taken out of turn (on_sample) leaves its id behind, which
  // the thread skips.
  std::unordered_map<std::string, dds::StatusRecord> waiting_;
  std::deque<std::string> order_;
  int out_ = 0;  // statuses taken out of the box, not yet published
  std::string publishing_;  // the job whose status the thread has out
  bool stop_ = false;
  std::int64_t published_count_ = 0, replaced_count_ = 0;
  std::thread thread_;
};

}  // namespace impactsim::server
