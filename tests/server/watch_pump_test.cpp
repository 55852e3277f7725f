// The streams' pump: who is polled when, one poll of a client at a time,
// and removal that waits for a poll in progress.
#include "watch_pump.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace impactsim::server {
namespace {

using namespace std::chrono_literals;
using Clock = WatchPump::Clock;

// Counts its polls; `body` (optional) runs in each and says when next.
class Counter : public WatchPump::Client {
 public:
  explicit Counter(std::function<Clock::time_point()> body = nullptr) : body_(std::move(body)) {}
  Clock::time_point poll() override {
    const Clock::time_point due = body_ ? body_() : Clock::time_point::max();
    {
      std::lock_guard<std::mutex> lock(mu_);
      ++polls_;
    }
    cv_.notify_all();
    return due;
  }
  int polls() const {
    std::lock_guard<std::mutex> lock(mu_);
    return polls_;
  }
  // Waits (at most 30 s, so that a failure ends) for at least n polls.
  bool wait_for(int n) const {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, 30s, [&] { return polls_ >= n; });
  }

 private:
  std::function<Clock::time_point()> body_;
  mutable std::mutex mu_;
  mutable std::condition_variable cv_;
  int polls_ = 0;
};

// A gate a poll waits at until it is opened.
class Gate {
 public:
  void wait() {
    std::unique_lock<std::mutex> lock(mu_);
    arrived_ = true;
    cv_.notify_all();
    cv_.wait(lock, [&] { return open_; });
  }
  void wait_arrived() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return arrived_; });
  }
  void open() {
    std::lock_guard<std::mutex> lock(mu_);
    open_ = true;
    cv_.notify_all();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool arrived_ = false, open_ = false;
};

TEST(WatchPump, AClientIsPolledWhenAddedAndAgainAtTheDeadlineItAskedFor) {
  WatchPump pump(1);
  Counter c([] { return Clock::now() + 5ms; });
  pump.add(&c, "1");
  ASSERT_TRUE(c.wait_for(1));
  ASSERT_TRUE(c.wait_for(3)) << "polled again at its deadlines, with nobody waking it";
  pump.remove(&c);
}

TEST(WatchPump, AChangeWakesThatJobsClientsOnly) {
  WatchPump pump(1);  // one thread: polls in the order they were asked for
  Counter a, b, none, sentinel;
  pump.add(&a, "1");
  pump.add(&b, "2");
  pump.add(&none, "");
  pump.add(&sentinel, "");
  for (Counter* c : {&a, &b, &none, &sentinel}) ASSERT_TRUE(c->wait_for(1));
  pump.changed("1");
  pump.wake(&sentinel);
  ASSERT_TRUE(sentinel.wait_for(2));
  EXPECT_EQ(a.polls(), 2);
  EXPECT_EQ(b.polls(), 1) << "another job's change";
  // An empty id: every client that follows a job, not the others.
  pump.changed("");
  pump.wake(&sentinel);
  ASSERT_TRUE(sentinel.wait_for(3));
  EXPECT_EQ(a.polls(), 3);
  EXPECT_EQ(b.polls(), 2);
  EXPECT_EQ(none.polls(), 1);
  // A change nobody follows polls nobody.
  pump.changed("3");
  pump.wake(&sentinel);
  ASSERT_TRUE(sentinel.wait_for(4));
  EXPECT_EQ(a.polls() + b.polls() + none.polls(), 6);
  for (Counter* c : {&a, &b, &none, &sentinel}) pump.remove(c);
  EXPECT_EQ(pump.clients(), 0u);
}

TEST(WatchPump, AClientWokenWithoutPauseDoesNotStarveTheDeadlinesOfOthers) {
  WatchPump pump(1);
  // Wakes itself in every poll: with one thread, the ready queue is never
  // empty again.
  Counter* self = nullptr;
  std::atomic<bool> stop{false};
  Counter busy([&] {
    if (!stop) pump.wake(self);
    return Clock::time_point::max();
  });
  self = &busy;
  Counter timed([] { return Clock::now() + 2ms; });
  pump.add(&timed, "2");
  ASSERT_TRUE(timed.wait_for(1));
  pump.add(&busy, "1");
  EXPECT_TRUE(timed.wait_for(5)) << "polled " << timed.polls() << " times at its deadlines beside " << busy.polls()
                                 << " polls of the busy one";
  stop = true;
  pump.remove(&busy);
  pump.remove(&timed);
}

TEST(WatchPump, AWakeDuringAPollPollsAgainAfterIt) {
  WatchPump pump(2);
  Gate gate;
  std::atomic<int> n{0};
  Counter c([&] {
    if (n++ == 0) gate.wait();
    return Clock::time_point::max();
  });
  pump.add(&c, "1");
  gate.wait_arrived();
  pump.wake(&c);
  pump.changed("1");  // twice while polled: once more after it
  gate.open();
  ASSERT_TRUE(c.wait_for(2));
  pump.remove(&c);
  EXPECT_EQ(c.polls(), 2);
}

TEST(WatchPump, RemoveWaitsForAPollInProgressOnAnotherThread) {
  WatchPump pump(2);
  Gate gate;
  std::atomic<bool> removed{false}, polled_after_removal{false};
  Counter c([&] {
    if (removed) polled_after_removal = true;
    gate.wait();
    return Clock::now();  // would be polled again at once
  });
  pump.add(&c, "1");
  gate.wait_arrived();
  std::thread remover([&] {
    pump.remove(&c);
    removed = true;
  });
  std::this_thread::sleep_for(50ms);  // a chance to return too early; never a bound
  EXPECT_FALSE(removed) << "remove() returned while the client was being polled";
  gate.open();
  remover.join();
  EXPECT_TRUE(removed);
  EXPECT_FALSE(polled_after_removal);
  EXPECT_EQ(pump.clients(), 0u);
}

// A stream that ends in its own poll takes itself off the pump and is
// deleted there (gRPC may call OnDone() at once).
class SelfRemoving : public WatchPump::Client {
 public:
  SelfRemoving(WatchPump& pump, std::atomic<int>& deleted) : pump_(pump), deleted_(deleted) {}
  ~SelfRemoving() override { ++deleted_; }
  Clock::time_point poll() override {
    pump_.remove(this);
    delete this;
    return Clock::now();
  }

 private:
  WatchPump& pump_;
  std::atomic<int>& deleted_;
};

TEST(WatchPump, AClientMayRemoveAndDeleteItselfInItsPoll) {
  WatchPump pump(2);
  std::atomic<int> deleted{0};
  for (int i = 0; i < 100; ++i) pump.add(new SelfRemoving(pump, deleted), std::to_string(i % 3));
  for (int i = 0; i < 100 && deleted < 100; ++i) {
    pump.changed("");
    std::this_thread::sleep_for(10ms);
  }
  EXPECT_EQ(deleted, 100);
  EXPECT_EQ(pump.clients(), 0u);
}

TEST(WatchPump, OneClientIsNeverPolledOnTwoThreadsAtOnce) {
  WatchPump pump(4);
  std::atomic<int> inside{0}, most{0};
  Counter c([&] {
    const int now = ++inside;
    int seen = most.load();
    while (now > seen && !most.compare_exchange_weak(seen, now)) {
    }
    std::this_thread::yield();
    --inside;
    return Clock::time_point::max();
  });
  Counter others[8];
  pump.add(&c, "1");
  for (Counter& o : others) pump.add(&o, "1");
  // Polled once (its add) before the wakers start; a pump whose threads got
  // no CPU while the wakers ran would take all their wakes for that one
  // pending poll (review of a failure under load: 1 poll in 30 s).
  ASSERT_TRUE(c.wait_for(1));
  std::vector<std::thread> wakers;
  for (int t = 0; t < 3; ++t)
    wakers.emplace_back([&] {
      for (int i = 0; i < 2000; ++i) {
        pump.wake(&c);
        pump.changed("1");
      }
    });
  for (std::thread& t : wakers) t.join();
  pump.wake(&c);  // once more after them: a poll after the first, whatever the scheduling
  ASSERT_TRUE(c.wait_for(2));
  pump.remove(&c);
  for (Counter& o : others) pump.remove(&o);
  EXPECT_EQ(most, 1);
}

TEST(WatchPump, NothingIsPolledAfterStop) {
  Counter c([] { return Clock::now() + 1ms; });
  {
    WatchPump pump(2);
    pump.add(&c, "1");
    ASSERT_TRUE(c.wait_for(1));
    pump.stop();
    const int polls = c.polls();
    pump.changed("1");
    pump.wake(&c);
    std::this_thread::sleep_for(20ms);
    EXPECT_EQ(c.polls(), polls);
    pump.remove(&c);
  }
}

}  // namespace
}  // namespace impactsim::server
