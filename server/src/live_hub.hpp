// The web view's side of live state: a LiveSink that fans the publisher's
// records out to Server-Sent-Event subscribers (web_server.hpp), each with a
// bounded queue, so that a browser tab that stops reading costs at most
// `queue_depth` events and never slows the jobs down.
//
// A subscriber gets every job's status and, if it names a job, that job's
// states. When its queue is full the oldest state is dropped (the oldest
// status if it holds no state); the next read starts with a `dropped` event
// that counts them, and the page re-reads what it shows.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "live_publisher.hpp"

namespace impactsim::server {

struct LiveHubOptions {
  std::size_t max_subscribers = 16;  // open event streams; more are refused
  std::size_t queue_depth = 512;     // events waiting per subscriber
};

// One SSE event: "event: <type>\ndata: <json>\n\n".
std::string sse_event(const std::string& type, const std::string& json);
// The JSON the hub sends for a state and for a status.
std::string state_json(const std::string& job_id, std::int64_t index, const core::Sample& sample,
                       double progress);
std::string status_json(const dds::StatusRecord& status);

class LiveHub final : public LiveSink {
  struct Queue;

 public:
  explicit LiveHub(LiveHubOptions options = {}) : options_(options) {}
  ~LiveHub() override { close(); }
  LiveHub(const LiveHub&) = delete;
  LiveHub& operator=(const LiveHub&) = delete;

  class Subscription {
   public:
    ~Subscription();
    Subscription(const Subscription&) = delete;
    Subscription& operator=(const Subscription&) = delete;
    // Waits up to `timeout` for events and appends them, as SSE text, to
    // `out` (nothing on a timeout). False once the hub is closed.
    bool next(std::chrono::milliseconds timeout, std::string& out);
    std::uint64_t dropped() const;  // events dropped so far

   private:
    friend class LiveHub;
    Subscription(LiveHub& hub, std::shared_ptr<Queue> queue) : hub_(hub), queue_(std::move(queue)) {}
    LiveHub& hub_;
    std::shared_ptr<Queue> queue_;
  };

  // A subscription to every status and, if `job_id` is not empty, that
  // job's states. nullptr (and `error`) when max_subscribers are open.
  std::unique_ptr<Subscription> subscribe(const std::string& job_id, std::string& error);
  // Ends every subscription (next() returns false) and refuses new ones.
  void close();
  std::size_t subscribers() const;
  const LiveHubOptions& options() const { return options_; }

  void publish_state(const std::string& job_id, std::int64_t index, const core::Sample& sample,
                     double progress) override;
  void publish_status(const dds::StatusRecord& status) override;
  void end_states(const std::string& /*job_id*/) override {}
  bool wants_states() const override { return state_subscribers_.load(std::memory_order_relaxed) > 0; }

 private:
  void push(Queue& q, std::shared_ptr<const std::string> event, bool is_state);  // mu_ held
  void unsubscribe(const std::shared_ptr<Queue>& queue);

  const LiveHubOptions options_;
  mutable std::mutex mu_;
  std::vector<std::shared_ptr<Queue>> queues_;
  std::atomic<int> state_subscribers_{0};  // queues_ that follow a job's states
  bool closed_ = false;
};

}  // namespace impactsim::server
