#include "live_publisher.hpp"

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


void LivePublisher::on_job(const v1::Job& job) {
  dds::StatusRecord status;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = live_.find(job.job_id());
    const std::vector<dds::ImpactRecord> impacts =
        it == live_.end() ? std::vector<dds::ImpactRecord>{} : it->second.impacts;
    status = status_record(job, impacts);
    status.states_published = published_[job.job_id()];
    if (status.finished) {
      if (it != live_.end()) live_.erase(it);
      published_.erase(job.job_id());
    } else {
      live_[job.job_id()] = status;
    }
  }
  publish_status(status);
  if (status.finished)
    for (const auto& sink : sinks_) sink->end_states(job.job_id());
}

void LivePublisher::publish_status(const dds::StatusRecord& status) {
  for (const auto& sink : sinks_) sink->publish_status(status);
}

void LivePublisher::on_sample(const std::string& job_id, const v1::Scenario& scenario,
                              std::int64_t sequence, const core::Sample& sample, double progress) {
  const v1::StreamOptions& stream = scenario.stream();
  if (stream.has_enabled() && !stream.enabled()) return;
  const std::int64_t every = stream.has_publish_every() ? stream.publish_every() : 10;
  if (sequence % every != 0) return;
  for (const auto& sink : sinks_) sink->publish_state(job_id, sequence, sample, progress);
  std::lock_guard<std::mutex> lock(mutex_);
  ++published_[job_id];
}

void LivePublisher::on_impact(const std::string& job_id, const core::ImpactEvent& event) {
  dds::StatusRecord status;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    dds::StatusRecord& s = live_[job_id];
    s.job_id = job_id;
    s.impacts.push_back({event.time, event.impulse, event.h, event.wall});
    s.wall_time_ns = dds::now_ns();
    s.states_published = published_[job_id];
    status = s;
  }
  publish_status(status);
}

}  // namespace impactsim::server
