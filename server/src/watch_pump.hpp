// The open streams' pump: a small pool of threads that serves every open
// WatchJob and GetResult stream, so that a stream holds no thread of its own
// (gRPC's callback API). A stream is a Client, polled when its job changed
// (changed(), the job manager's hook), when it asks (wake(): its write is
// done) or at the deadline its last poll returned. No gRPC here.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

namespace impactsim::server {

class WatchPump {
 public:
  using Clock = std::chrono::steady_clock;
  class Client {
   public:
    virtual ~Client() = default;
    // On a pump thread; never two polls of one client at once. Returns when
    // to be polled again at the latest (Clock::time_point::max(): only when
    // woken). A client that ends itself in a poll (and may be deleted by
    // that) must not touch itself afterwards.
    virtual Clock::time_point poll() = 0;
  };

  explicit WatchPump(int threads = 4);
  ~WatchPump();
  WatchPump(const WatchPump&) = delete;
  WatchPump& operator=(const WatchPump&) = delete;

  // `c` is polled soon, then as it asks. `job_id` (may be empty: none) is
  // what changed() wakes it for.
  void add(Client* c, const std::string& job_id);
  // Once this returns `c` is not polled again: it waits for a poll of `c` in
  // progress on another thread (called from within that poll, it does not).
  void remove(Client* c);
  // `c` is polled soon (again, if a poll of it is in progress).
  void wake(Client* c);
  // The job changed: its clients are polled soon. An empty id: every job.
  // Cheap and never blocks on a poll: safe under the caller's own lock.
  void changed(const std::string& job_id);
  // Stops the threads (after the polls in progress). Clients are not
  // polled again.
  void stop();

  std::size_t clients() const;
  std::size_t threads() const { return threads_.size(); }

 private:
  struct Entry {
    std::string job_id;
    Clock::time_point due = Clock::time_point::min();
    bool ready = false;    // in ready_
    bool polling = false;  // being polled
    bool again = false;    // woken while being polled
    bool removing = false; // remove() waits for the poll in progress
    std::uint64_t serial = 0;
  };
  void loop();
  void make_ready(Client* c, Entry& e);  // mu_ held

  mutable std::mutex mu_;
  std::condition_variable work_, polled_;
  std::unordered_map<Client*, Entry> clients_;
  std::unordered_multimap<std::string, Client*> by_job_;
  std::deque<Client*> ready_;
  std::uint64_t serial_ = 0;
  Clock::time_point next_due_ = Clock::time_point::max();  // no deadline before it
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace impactsim::server
