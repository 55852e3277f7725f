// A small cache of a pure function's results, keyed by its inputs as
// doubles: what a sweep computes once for all of its points (the impulse
// floor of an arm and a contact point, the planned path of a trajectory and
// its walls). Keys match bit for bit, so a hit is exactly what the function
// would return again (0.0 and −0.0 are different keys; a NaN key matches the
// same NaN). The oldest entry goes first past Capacity. Thread-safe.
#pragma once

#include <cstdint>
#include <cstring>
#include <deque>
#include <mutex>
#include <optional>
#include <utility>
#include <vector>

namespace impactsim::core {

template <typename Value, std::size_t Capacity>
class KeyedCache {
 public:
  using Key = std::vector<double>;

  std::optional<Value> find(const Key& key) const {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& [k, v] : entries_) {
      if (same(k, key)) {
        ++hits_;
        return v;
      }
    }
    return std::nullopt;
  }

  void insert(Key key, Value value) {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& e : entries_)
      if (same(e.first, key)) return;  // another thread's, the same value
    entries_.emplace_back(std::move(key), std::move(value));
    if (entries_.size() > Capacity) entries_.pop_front();
  }

  std::size_t size() const {
    std::lock_guard<std::mutex> lock(mu_);
    return entries_.size();
  }
  // Lookups that found their key, ever (what tests tell a hit from an
  // equal recomputation by).
  std::uint64_t hits() const {
    std::lock_guard<std::mutex> lock(mu_);
    return hits_;
  }

 private:
  static bool same(const Key& a, const Key& b) {
    return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
  }

  mutable std::mutex mu_;
  std::deque<std::pair<Key, Value>> entries_;
  mutable std::uint64_t hits_ = 0;
};

}  // namespace impactsim::core
