#include "impactsim/core/keyed_cache.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <vector>

namespace impactsim::core {
namespace {

TEST(KeyedCache, AHitIsTheValueStoredUnderTheSameKey) {
  KeyedCache<std::string, 4> c;
  EXPECT_FALSE(c.find({1.0, 2.0}));
  c.insert({1.0, 2.0}, "a");
  c.insert({1.0, 3.0}, "b");
  c.insert({1.0}, "c");
  ASSERT_TRUE(c.find({1.0, 2.0}));
  EXPECT_EQ(*c.find({1.0, 2.0}), "a");
  EXPECT_EQ(*c.find({1.0, 3.0}), "b");
  EXPECT_EQ(*c.find({1.0}), "c");
  EXPECT_FALSE(c.find({1.0, 2.0, 0.0}));  // a longer key is another key
  EXPECT_FALSE(c.find({}));
  c.insert({}, "empty");
  EXPECT_EQ(*c.find({}), "empty");
}

// Bit for bit: 0.0 and −0.0 are two keys (a pure function may tell them
// apart), and a NaN key finds its own NaN (== would never match it).
TEST(KeyedCache, KeysMatchBitForBit) {
  KeyedCache<int, 8> c;
  c.insert({0.0}, 1);
  EXPECT_FALSE(c.find({-0.0}));
  c.insert({-0.0}, 2);
  EXPECT_EQ(*c.find({0.0}), 1);
  EXPECT_EQ(*c.find({-0.0}), 2);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  c.insert({nan}, 3);
  ASSERT_TRUE(c.find({nan}));
  EXPECT_EQ(*c.find({nan}), 3);
  c.insert({1.0}, 4);
  EXPECT_FALSE(c.find({std::nextafter(1.0, 2.0)}));  // the next double is another key
  EXPECT_EQ(*c.find({1.0}), 4);
}

TEST(KeyedCache, HitsAreCounted) {
  KeyedCache<int, 2> c;
  EXPECT_EQ(c.hits(), 0u);
  EXPECT_FALSE(c.find({1.0}));
  c.insert({1.0}, 1);
  EXPECT_EQ(c.hits(), 0u);
  EXPECT_TRUE(c.find({1.0}));
  EXPECT_TRUE(c.find({1.0}));
  EXPECT_FALSE(c.find({2.0}));
  EXPECT_EQ(c.hits(), 2u);
}

TEST(KeyedCache, TheOldestEntryGoesPastTheCapacity) {
  KeyedCache<int, 3> c;
  for (int i = 0; i < 5; ++i) c.insert({static_cast<double>(i)}, i);
  EXPECT_EQ(c.size(), 3u);
  EXPECT_FALSE(c.find({0.0}));
  EXPECT_FALSE(c.find({1.0}));
  for (int i = 2; i < 5; ++i) EXPECT_EQ(*c.find({static_cast<double>(i)}), i);
  // A key inserted again is not a second entry (and keeps its first value).
  c.insert({4.0}, 40);
  EXPECT_EQ(c.size(), 3u);
  EXPECT_EQ(*c.find({4.0}), 4);
  EXPECT_TRUE(c.find({2.0}));
}

TEST(KeyedCache, ThreadsShareItSafely) {
  KeyedCache<int, 16> c;
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&c, t] {
      for (int i = 0; i < 2000; ++i) {
        const double k = static_cast<double>((i + t) % 32);
        if (const std::optional<int> v = c.find({k})) {
          if (*v != static_cast<int>(k)) std::abort();
        } else {
          c.insert({k}, static_cast<int>(k));
        }
      }
    });
  for (std::thread& t : threads) t.join();
  EXPECT_LE(c.size(), 16u);
}

}  // namespace
}  // namespace impactsim::core
