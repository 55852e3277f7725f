#include "live_hub.hpp"

#include <algorithm>

#include "impactsim/schema/document.hpp"

namespace impactsim::server {

using schema::json_number;
using schema::json_string;

struct LiveHub::Queue {
  std::string job_id;  // whose states it wants; empty: none
  std::deque<std::pair<std::shared_ptr<const std::string>, bool>> events;  // (event, is a state)
  std::uint64_t dropped = 0;         // in all
  std::uint64_t dropped_unsent = 0;  // since the last read
  std::condition_variable ready;
};

std::string sse_event(const std::string& type, const std::string& json) {
  return "event: " + type + "\ndata: " + json + "\n\n";
}

namespace {

template <class Vec>
void append_array(std::string& out, const Vec& v) {
  out += '[';
  for (int i = 0; i < static_cast<int>(v.size()); ++i) {
    if (i) out += ',';
    out += json_number(v[i]);
  }
  out += ']';
}

}  // namespace

std::string state_json(const std::string& job_id, std::int64_t index, const core::Sample& sample,
                       double progress) {
  std::string out = "{\"job\":" + json_string(job_id) + ",\"index\":" + std::to_string(index) +
                    ",\"t\":" + json_number(sample.t) + ",\"theta\":";
  append_array(out, sample.theta);
  out += ",\"tau\":";
  append_array(out, sample.tau);
  out += ",\"x\":";
  append_array(out, sample.x);
  out += ",\"x_desired\":";
  append_array(out, sample.x_desired);
  out += ",\"h\":" + json_number(sample.h) + ",\"kappa\":" + json_number(sample.kappa) +
         ",\"terms\":" + std::to_string(sample.terms) + ",\"progress\":" + json_number(progress) + "}";
  return out;
}

std::string status_json(const dds::StatusRecord& s) {
  std::string out = "{\"job\":" + json_string(s.job_id) + ",\"state\":" + json_string(s.state_name) +
                    ",\"progress\":" + json_number(s.progress) + ",\"sim_time\":" + json_number(s.sim_time) +
                    ",\"error\":" + json_string(s.error) + ",\"finished\":" + (s.finished ? "true" : "false") +
                    ",\"end_reason\":" + json_string(s.end_reason) +
                    ",\"states_published\":" + std::to_string(s.states_published) + ",\"impacts\":[";
  for (std::size_t i = 0; i < s.impacts.size(); ++i) {
    const dds::ImpactRecord& r = s.impacts[i];
    out += (i ? ",{" : "{");
    out += "\"time\":" + json_number(r.time) + ",\"impulse\":" + json_number(r.impulse) +
           ",\"h\":" + json_number(r.h) + ",\"wall\":" + std::to_string(r.wall) + "}";
  }
  out += "]}";
  return out;
}

LiveHub::Subscription::~Subscription() { hub_.unsubscribe(queue_); }

bool LiveHub::Subscription::next(std::chrono::milliseconds timeout, std::string& out) {
  std::unique_lock<std::mutex> lock(hub_.mu_);
  Queue& q = *queue_;
  q.ready.wait_for(lock, timeout, [&] { return hub_.closed_ || !q.events.empty() || q.dropped_unsent > 0; });
  if (q.dropped_unsent > 0) {
    out += sse_event("dropped", "{\"count\":" + std::to_string(q.dropped_unsent) + "}");
    q.dropped_unsent = 0;
  }
  while (!q.events.empty()) {
    out += *q.events.front().first;
    q.events.pop_front();
  }
  return !hub_.closed_;
}

std::uint64_t LiveHub::Subscription::dropped() const {
  std::lock_guard<std::mutex> lock(hub_.mu_);
  return queue_->dropped;
}

std::unique_ptr<LiveHub::Subscription> LiveHub::subscribe(const std::string& job_id, std::string& error) {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_) {
    error = "the server is shutting down";
    return nullptr;
  }
  if (queues_.size() >= options_.max_subscribers) {
    error = "too many open event streams (--http-max-streams " + std::to_string(options_.max_subscribers) +
            "); close one and retry";
    return nullptr;
  }
  auto q = std::make_shared<Queue>();
  q->job_id = job_id;
  queues_.push_back(q);
  if (!job_id.empty()) state_subscribers_.fetch_add(1, std::memory_order_relaxed);
  return std::unique_ptr<Subscription>(new Subscription(*this, q));
}

void LiveHub::unsubscribe(const std::shared_ptr<Queue>& queue) {
  std::lock_guard<std::mutex> lock(mu_);
  const auto end = std::remove(queues_.begin(), queues_.end(), queue);
  if (end != queues_.end() && !queue->job_id.empty()) state_subscribers_.fetch_sub(1, std::memory_order_relaxed);
  queues_.erase(end, queues_.end());
}

void LiveHub::close() {
  std::lock_guard<std::mutex> lock(mu_);
  closed_ = true;
  for (const auto& q : queues_) q->ready.notify_all();
}

std::size_t LiveHub::subscribers() const {
  std::lock_guard<std::mutex> lock(mu_);
  return queues_.size();
}

void LiveHub::push(Queue& q, std::shared_ptr<const std::string> event, bool is_state) {
  if (q.events.size() >= options_.queue_depth) {
    auto victim = std::find_if(q.events.begin(), q.events.end(), [](const auto& e) { return e.second; });
    q.events.erase(victim == q.events.end() ? q.events.begin() : victim);
    ++q.dropped;
    ++q.dropped_unsent;
  }
  q.events.emplace_back(std::move(event), is_state);
  q.ready.notify_all();
}

void LiveHub::publish_state(const std::string& job_id, std::int64_t index, const core::Sample& sample,
                            double progress) {
  std::lock_guard<std::mutex> lock(mu_);
  std::shared_ptr<const std::string> event;  // formatted only if somebody wants it
  for (const auto& q : queues_) {
    if (q->job_id != job_id) continue;
    if (!event) event = std::make_shared<const std::string>(sse_event("state", state_json(job_id, index, sample, progress)));
    push(*q, event, true);
  }
}

void LiveHub::publish_status(const dds::StatusRecord& status) {
  std::lock_guard<std::mutex> lock(mu_);
  if (queues_.empty()) return;
  auto event = std::make_shared<const std::string>(sse_event("status", status_json(status)));
  for (const auto& q : queues_) push(*q, event, false);
}

}  // namespace impactsim::server
