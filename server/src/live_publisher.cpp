#include "live_publisher.hpp"

#include <optional>

#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"

namespace impactsim::server {

dds::StatusRecord status_record(const v1::Job& job, const std::vector<dds::ImpactRecord>& impacts) {
  dds::StatusRecord s;
  s.job_id = job.job_id();
  s.state = job.state();
  s.state_name = schema::enum_short_name(*v1::JobState_descriptor()->FindValueByNumber(job.state()));
  s.progress = job.progress();
  s.sim_time = job.sim_time();
  s.error = job.error();
  s.impacts = impacts;
  s.finished = job.state() == v1::JOB_STATE_SUCCEEDED || job.state() == v1::JOB_STATE_FAILED ||
               job.state() == v1::JOB_STATE_CANCELLED;
  if (s.finished) {
    const v1::Summary& sum = job.summary();
    s.end_reason = schema::enum_short_name(*v1::EndReason_descriptor()->FindValueByNumber(sum.end_reason()));
    s.has_impact = sum.has_first_impact();
    s.impact_time = sum.first_impact().time();
    s.impulse = sum.first_impact().impulse();
    s.h_at_impact = sum.first_impact().h();
    s.peak_abs_tau.assign(sum.peak_abs_tau().begin(), sum.peak_abs_tau().end());
  }
  s.wall_time_ns = dds::now_ns();
  return s;
}


LivePublisher::LivePublisher(std::vector<std::shared_ptr<LiveSink>> sinks)
    : sinks_(std::move(sinks)), thread_([this] { loop(); }) {}

LivePublisher::~LivePublisher() {
  {
    std::lock_guard<std::mutex> lock(box_mu_);
    stop_ = true;
  }
  box_cv_.notify_all();
  thread_.join();
}

void LivePublisher::on_job(const v1::Job& job) {
  // Posted under mutex_: a job's statuses reach the box in the order they
  // were made here, whichever threads made them.
  std::lock_guard<std::mutex> lock(mutex_);
  if (ended_.count(job.job_id())) return;  // a stale status of a job that ended (see the header)
  auto it = live_.find(job.job_id());
  const std::vector<dds::ImpactRecord> impacts =
      it == live_.end() ? std::vector<dds::ImpactRecord>{} : it->second.impacts;
  dds::StatusRecord status = status_record(job, impacts);
  status.states_published = states_published(job.job_id(), status.finished);
  if (status.finished) {
    if (it != live_.end()) live_.erase(it);
    ended_.insert(job.job_id());
    ended_order_.push_back(job.job_id());
    if (ended_order_.size() > kEndedKept) {
      ended_.erase(ended_order_.front());
      ended_order_.pop_front();
    }
  } else {
    live_[job.job_id()] = status;
  }
  post(std::move(status));
}

void LivePublisher::on_sample(const std::string& job_id, const v1::Scenario& scenario,
                              std::int64_t sequence, const core::Sample& sample, double progress) {
  const v1::StreamOptions& stream = scenario.stream();
  if (stream.has_enabled() && !stream.enabled()) return;
  const std::int64_t every = stream.has_publish_every() ? stream.publish_every() : schema::kDefaultPublishEvery;
  if (sequence % every != 0) return;
  bool wanted = false;
  for (const auto& sink : sinks_) wanted = wanted || sink->wants_states();
  if (wanted) publish_state(job_id, sequence, sample, progress);
  // Not under mutex_, which a status holds while it is made: the workers
  // blocked there ~450 times in a 1000-point full-result sweep.
  std::lock_guard<std::mutex> lock(count_mu_);
  ++published_[job_id];
}

std::int64_t LivePublisher::states_published(const std::string& job_id, bool forget) {
  std::lock_guard<std::mutex> lock(count_mu_);
  const auto it = published_.find(job_id);
  if (it == published_.end()) return 0;
  const std::int64_t count = it->second;
  if (forget) published_.erase(it);
  return count;
}

void LivePublisher::publish_state(const std::string& job_id, std::int64_t sequence, const core::Sample& sample,
                                  double progress) {
  bool status_first = false;  // the job has a status waiting, or out with the thread
  {
    std::lock_guard<std::mutex> lock(box_mu_);
    status_first = waiting_.count(job_id) > 0 || publishing_ == job_id;
  }
  if (status_first) {
    // That status first (publish_mu_ waits for the thread's), then the state.
    std::lock_guard<std::mutex> publishing(publish_mu_);
    std::optional<dds::StatusRecord> before = take(&job_id);
    if (before) publish(*before);
    for (const auto& sink : sinks_) sink->publish_state(job_id, sequence, sample, progress);
  } else {
    // Every status of the job posted so far is out: no wait for the thread.
    for (const auto& sink : sinks_) sink->publish_state(job_id, sequence, sample, progress);
  }
}

void LivePublisher::on_impact(const std::string& job_id, const core::ImpactEvent& event) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (ended_.count(job_id)) return;
  dds::StatusRecord& s = live_[job_id];
  s.job_id = job_id;
  // The first impact and the latest ones: a status (DDS, the live view)
  // with every impact of a rebounding run grew with each, and the traffic
  // of all of them with their square (review: 143 MB to one browser tab
  // for 3,200 impacts). The result has them all.
  if (s.impacts.size() >= kStatusImpacts) s.impacts.erase(s.impacts.begin() + 1);
  s.impacts.push_back({event.time, event.impulse, event.h, event.wall});
  s.wall_time_ns = dds::now_ns();
  s.states_published = states_published(job_id, false);
  post(s);
}

void LivePublisher::post(dds::StatusRecord status) {
  bool wake = false;
  {
    std::lock_guard<std::mutex> lock(box_mu_);
    auto [it, fresh] = waiting_.try_emplace(status.job_id);
    if (fresh) {
      order_.push_back(status.job_id);
      wake = waiting_.size() == 1;  // else the thread is at work or woken already
    } else {
      ++replaced_count_;
      if (it->second.finished && !status.finished) return;  // never: on_job drops those first
    }
    it->second = std::move(status);
  }
  if (wake) box_cv_.notify_one();
}

std::optional<dds::StatusRecord> LivePublisher::take(const std::string* job_id) {
  std::lock_guard<std::mutex> lock(box_mu_);
  std::optional<dds::StatusRecord> out;
  if (job_id) {
    if (auto it = waiting_.find(*job_id); it != waiting_.end()) {
      out = std::move(it->second);
      waiting_.erase(it);
    }
  } else {
    while (!out && !order_.empty()) {
      if (auto it = waiting_.find(order_.front()); it != waiting_.end()) {
        out = std::move(it->second);
        waiting_.erase(it);
      }
      order_.pop_front();
    }
  }
  if (out) {
    ++out_;
    if (!job_id) publishing_ = out->job_id;
  }
  return out;
}

void LivePublisher::publish(const dds::StatusRecord& status) {
  for (const auto& sink : sinks_) sink->publish_status(status);
  if (status.finished)
    for (const auto& sink : sinks_) sink->end_states(status.job_id);
  {
    std::lock_guard<std::mutex> lock(box_mu_);
    ++published_count_;
    --out_;
    if (publishing_ == status.job_id) publishing_.clear();
    if (waiting_.empty()) {
      order_.clear();  // what is left are the ids of statuses taken out of turn
      if (out_ == 0) idle_cv_.notify_all();
    }
  }
}

void LivePublisher::loop() {
  while (true) {
    {
      std::unique_lock<std::mutex> lock(box_mu_);
      if (waiting_.empty()) {
        box_cv_.wait(lock, [&] { return stop_ || !waiting_.empty(); });
        if (waiting_.empty()) return;  // stopped, with nothing left to publish
        // Woken: what comes in the next kGather shares the wake-up, and a
        // job's states in it are one status (a sweep's point goes from
        // QUEUED to its end in less).
        box_cv_.wait_for(lock, kGather, [&] { return stop_; });
      }
    }
    // One status at a time, so that on_sample never waits long for publish_mu_.
    std::lock_guard<std::mutex> publishing(publish_mu_);
    if (std::optional<dds::StatusRecord> next = take(nullptr)) publish(*next);
  }
}

void LivePublisher::flush() {
  std::unique_lock<std::mutex> lock(box_mu_);
  idle_cv_.wait(lock, [&] { return waiting_.empty() && out_ == 0; });
}

std::int64_t LivePublisher::statuses_published() const {
  std::lock_guard<std::mutex> lock(box_mu_);
  return published_count_;
}

std::int64_t LivePublisher::statuses_replaced() const {
  std::lock_guard<std::mutex> lock(box_mu_);
  return replaced_count_;
}

}  // namespace impactsim::server
