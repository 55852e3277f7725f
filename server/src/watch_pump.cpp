#include "watch_pump.hpp"

#include <algorithm>

namespace impactsim::server {

namespace {
thread_local const WatchPump::Client* tl_polling = nullptr;  // the client this thread polls
}  // namespace

WatchPump::WatchPump(int threads) {
  for (int i = 0; i < std::max(1, threads); ++i) threads_.emplace_back([this] { loop(); });
}

WatchPump::~WatchPump() { stop(); }

void WatchPump::stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  work_.notify_all();
  for (std::thread& t : threads_)
    if (t.joinable()) t.join();
}

void WatchPump::make_ready(Client* c, Entry& e) {
  if (e.removing) return;
  if (e.polling) {
    e.again = true;
  } else if (!e.ready) {
    e.ready = true;
    ready_.push_back(c);
    work_.notify_one();
  }
}

void WatchPump::add(Client* c, const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  Entry& e = clients_[c];
  e.job_id = job_id;
  e.serial = ++serial_;
  if (!job_id.empty()) by_job_.emplace(job_id, c);
  make_ready(c, e);
}

void WatchPump::remove(Client* c) {
  std::unique_lock<std::mutex> lock(mu_);
  auto it = clients_.find(c);
  if (it == clients_.end()) return;
  it->second.removing = true;  // not polled again, even if due at once
  if (tl_polling != c) {
    const Entry& waited = it->second;  // a reference stays put when the map rehashes, an iterator not
    polled_.wait(lock, [&] { return !waited.polling; });
    it = clients_.find(c);
  }
  if (!it->second.job_id.empty()) {
    auto [b, e] = by_job_.equal_range(it->second.job_id);
    for (auto j = b; j != e; ++j)
      if (j->second == c) {
        by_job_.erase(j);
        break;
      }
  }
  // A stale entry in ready_ is skipped (it is not in clients_ any more).
  ready_.erase(std::remove(ready_.begin(), ready_.end(), c), ready_.end());
  clients_.erase(it);
}

void WatchPump::wake(Client* c) {
  std::lock_guard<std::mutex> lock(mu_);
  if (auto it = clients_.find(c); it != clients_.end()) make_ready(c, it->second);
}

void WatchPump::changed(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  if (job_id.empty()) {
    for (auto& [c, e] : clients_)
      if (!e.job_id.empty()) make_ready(c, e);
    return;
  }
  auto [b, e] = by_job_.equal_range(job_id);
  for (auto j = b; j != e; ++j) make_ready(j->second, clients_.at(j->second));
}

std::size_t WatchPump::clients() const {
  std::lock_guard<std::mutex> lock(mu_);
  return clients_.size();
}

void WatchPump::loop() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stopping_) {
    // The clients whose deadline passed join the ready ones (also while
    // others are ready: a busy job's watchers must not starve the rest);
    // next_due_ is the earliest deadline still ahead, or earlier.
    if (ready_.empty() || Clock::now() >= next_due_) {
      const auto now = Clock::now();
      auto next = Clock::time_point::max();
      for (auto& [c, e] : clients_) {
        if (e.ready || e.polling || e.removing) continue;
        if (e.due <= now)
          make_ready(c, e);
        else
          next = std::min(next, e.due);
      }
      next_due_ = next;
      if (ready_.empty()) {
        if (next == Clock::time_point::max())
          work_.wait(lock);
        else
          work_.wait_until(lock, next);
        continue;
      }
    }
    Client* c = ready_.front();
    ready_.pop_front();
    auto it = clients_.find(c);
    if (it == clients_.end() || it->second.polling || it->second.removing) continue;
    it->second.ready = false;
    it->second.polling = true;
    it->second.again = false;
    const std::uint64_t serial = it->second.serial;
    lock.unlock();
    tl_polling = c;
    const Clock::time_point due = c->poll();
    tl_polling = nullptr;
    lock.lock();
    // Removed from within its poll: gone, `c` may be dangling, and a new
    // client may have its address (another serial).
    it = clients_.find(c);
    if (it != clients_.end() && it->second.serial == serial) {
      Entry& e = it->second;
      e.polling = false;
      e.due = due;
      next_due_ = std::min(next_due_, due);
      if (e.again) make_ready(c, e);
    }
    polled_.notify_all();
  }
}

}  // namespace impactsim::server
