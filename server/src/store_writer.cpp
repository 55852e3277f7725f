#include "store_writer.hpp"

#include <chrono>
#include <unordered_map>
#include <vector>

namespace impactsim::server {

namespace {
// What a write is about, for the log: its job, or its sweep, or retention.
std::string what(const StoreWrite& w) {
  if (w.seq > 0) return "job " + w.job.job_id();
  if (w.sweep) return "sweep " + w.sweep->sweep_id();
  if (!w.evict.empty() || !w.evict_sweeps.empty()) return "retention";
  return "a flush";
}
}  // namespace

void StoreWriter::start() { thread_ = std::thread([this] { loop(); }); }

void StoreWriter::stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

std::future<bool> StoreWriter::queue(const std::shared_ptr<StoreWrite>& write) {
  std::future<bool> done = write->done.emplace().get_future();
  post(write);
  return done;
}

void StoreWriter::post(const std::shared_ptr<StoreWrite>& write) {
  bool wake;
  {
    std::lock_guard<std::mutex> lock(mu_);
    const bool now = write->timing == StoreWrite::Timing::now;
    wake = now || writes_.empty();  // a first deferred write sets the writer's deadline
    if (writes_.empty()) lazy_since_ = std::chrono::steady_clock::now();
    writes_.push_back(write);
    if (now) ++urgent_;
  }
  if (wake) cv_.notify_one();
}

bool StoreWriter::apply(const std::deque<std::shared_ptr<StoreWrite>>& writes) {
  // The last write of each job in this batch, for the lazy ones it replaces.
  std::unordered_map<std::int64_t, const StoreWrite*> last;
  for (const auto& w : writes)
    if (w->seq > 0) last[w->seq] = w.get();
  auto replaced = [&](const StoreWrite& w) {
    if (w.timing != StoreWrite::Timing::lazy || w.scenario) return false;
    const StoreWrite* later = last[w.seq];
    return later != &w && later->guard.claim == w.guard.claim && later->guard.may_miss == w.guard.may_miss;
  };
  JobStore::Transaction tx(store_);
  bool ok = true;
  for (const auto& w : writes) {
    if (w->sweep) ok = tx.put_sweep(*w->sweep) && ok;
    if (w->seq > 0 && !replaced(*w))
      ok = tx.put_job(w->seq, w->job, w->scenario ? &*w->scenario : nullptr, w->guard) && ok;
    if (w->result)
      ok = (w->result_bytes.empty() ? tx.put_result(w->job.job_id(), *w->result)
                                    : tx.put_result(w->job.job_id(), w->result_bytes)) &&
           ok;
    for (const auto& id : w->evict) ok = tx.delete_job(id) && ok;
    for (const auto& id : w->evict_sweeps) ok = tx.delete_sweep(id) && ok;
  }
  return ok && tx.commit();
}

void StoreWriter::loop() {
  while (true) {
    std::deque<std::shared_ptr<StoreWrite>> batch;
    {
      std::unique_lock<std::mutex> lock(mu_);
      while (!stop_ && urgent_ == 0) {
        if (writes_.empty()) {
          cv_.wait(lock);
        } else if (cv_.wait_until(lock, lazy_since_ + delay_) == std::cv_status::timeout &&
                   urgent_ == 0 && !writes_.empty()) {
          break;  // deferred writes alone, kLazyDelay old: a commit of their own
        }
      }
      if (writes_.empty() && stop_) return;
      batch.swap(writes_);
      urgent_ = 0;
    }
    std::vector<bool> written(batch.size(), true);
    bool ok = apply(batch);
    // The store's server is away (restarting): the batch waits for it,
    // kRetries times with a doubling pause (12.75 s in all), ...
    auto pause = std::chrono::milliseconds(50);
    for (int attempt = 0; !ok && attempt < kRetries && store_.unreachable(); ++attempt) {
      if (attempt == 0) log_.warn("the store is unreachable (" + store_.last_error() + "); retrying");
      std::this_thread::sleep_for(pause);
      pause *= 2;
      ok = apply(batch);
    }
    // ... and if it still fails, each write is tried alone: one bad write
    // fails only itself. A try that failed because the store held a
    // statement up (a statement timeout, a lock) fails the writes not tried
    // yet with it, instead of each waiting as long (review: behind a lock, a
    // batch's writes took one statement timeout each, and the submit went
    // past its client's deadline). Said by the store, not timed: a slow but
    // good write beside a bad one is no hold-up (review).
    if (!ok) {
      bool held_up = store_.held_up();
      for (std::size_t i = 0; i < batch.size(); ++i) {
        if (held_up) {
          written[i] = false;
          log_.error("store write for " + what(*batch[i]) + " failed: the store is held up (" +
                     store_.last_error() + ")");
          continue;
        }
        written[i] = apply({batch[i]});
        held_up = !written[i] && store_.held_up();
        // The store went away meanwhile: a few more tries (1.4 s).
        auto again = std::chrono::milliseconds(200);
        for (int attempt = 0; !written[i] && attempt < 3 && store_.unreachable(); ++attempt) {
          std::this_thread::sleep_for(again);
          again *= 2;
          written[i] = apply({batch[i]});
        }
        if (!written[i])
          log_.error("store write for " + what(*batch[i]) + " failed: " + store_.last_error());
      }
    }
    for (std::size_t i = 0; i < batch.size(); ++i) {
      if (batch[i]->after_write) batch[i]->after_write(written[i]);
      if (written[i] && batch[i]->after_commit) batch[i]->after_commit();
    }
    if (after_batch_) after_batch_();
    for (std::size_t i = 0; i < batch.size(); ++i)
      if (batch[i]->done) batch[i]->done->set_value(written[i]);
  }
}

}  // namespace impactsim::server
