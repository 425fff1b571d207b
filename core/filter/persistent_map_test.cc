#include "core/filter/persistent_map.h"

#include <gtest/gtest.h>

#include <map>
#include <random>
#include <unordered_set>

namespace rsp::core {
namespace {

TEST(PersistentMapTest, BehavesLikeAMapUnderRandomOperations) {
  PersistentMap<int> map;
  std::map<uint64_t, int> reference;
  std::mt19937_64 random(5);
  for (int op = 0; op < 20000; ++op) {
    const uint64_t key = random() % 5000;
    if (random() % 4 == 0) {
      map.Erase(key);
      reference.erase(key);
    } else {
      map.Set(key, op);
      reference[key] = op;
    }
  }
  ASSERT_EQ(map.size(), reference.size());
  for (uint64_t key = 0; key < 5100; ++key) {
    const int* found = map.Find(key);
    const auto it = reference.find(key);
    ASSERT_EQ(found != nullptr, it != reference.end()) << key;
    if (found) {
      EXPECT_EQ(*found, it->second);
    }
  }
  std::vector<uint64_t> keys;
  map.ForEach([&](uint64_t key, int) { keys.push_back(key); });
  ASSERT_EQ(keys.size(), reference.size());
  EXPECT_TRUE(std::is_sorted(keys.begin(), keys.end()));
}

TEST(PersistentMapTest, WritesToACopyLeaveTheOriginalUntouched) {
  PersistentMap<int> original;
  for (uint64_t key = 0; key < 1000; ++key) original.Set(key, static_cast<int>(key));
  PersistentMap<int> copy = original;
  copy.Set(10, -1);
  *copy.FindMutable(500) = -2;
  copy.Erase(999);
  copy.Set(70000, 7);  // Grows the copy's tree by a level.
  EXPECT_EQ(*original.Find(10), 10);
  EXPECT_EQ(*original.Find(500), 500);
  EXPECT_EQ(*original.Find(999), 999);
  EXPECT_EQ(original.Find(70000), nullptr);
  EXPECT_EQ(original.size(), 1000u);
  EXPECT_EQ(*copy.Find(10), -1);
  EXPECT_EQ(*copy.Find(500), -2);
  EXPECT_EQ(copy.Find(999), nullptr);
  EXPECT_EQ(*copy.Find(70000), 7);
  EXPECT_EQ(copy.FindMutable(123456), nullptr);
}

TEST(PersistentMapTest, CopiesShareEverythingButTheWrittenPaths) {
  // 100 copies of a 10,000-entry map, each then writing 10 keys: memory is the original plus
  // O(copies x writes x depth) nodes, not copies x size.
  PersistentMap<double> original;
  for (uint64_t key = 1; key <= 10000; ++key) original.Set(key, 1.0);
  std::unordered_set<const void*> alone;
  original.CollectNodes(&alone);
  const size_t base = alone.size();
  std::vector<PersistentMap<double>> copies(100, original);
  std::mt19937_64 random(9);
  for (auto& copy : copies) {
    for (int write = 0; write < 10; ++write) *copy.FindMutable(1 + random() % 10000) = 2.0;
  }
  std::unordered_set<const void*> all;
  for (const auto& copy : copies) copy.CollectNodes(&all);
  const size_t depth = 4;  // 16^4 = 65536 > 10,000: root, two branch levels, one leaf level.
  EXPECT_LE(all.size(), base + copies.size() * 10 * depth);
  EXPECT_LT(all.size(), copies.size() * base / 10);
  // Writing twice to one key of an unshared map copies nothing more.
  PersistentMap<double> solo = original;
  *solo.FindMutable(5) = 3.0;
  std::unordered_set<const void*> before, after;
  solo.CollectNodes(&before);
  *solo.FindMutable(5) = 4.0;
  solo.CollectNodes(&after);
  EXPECT_EQ(before, after);
}

}  // namespace
}  // namespace rsp::core
