#include "server/session/time_collator.h"

#include <gtest/gtest.h>

#include <limits>
#include <string>
#include <vector>

namespace rsp::server {
namespace {

using Collator = TimeCollator<std::string>;
using std::chrono::milliseconds;

constexpr milliseconds kStale{500};

std::vector<std::string> PopAll(Collator* collator, Collator::Clock::time_point now) {
  std::vector<std::string> out;
  while (auto item = collator->Pop(now)) out.push_back(*item);
  return out;
}

TEST(TimeCollatorTest, TwoRobotsStreamsComeOutInRobotTimeOrderEachInItsOwnOrder) {
  const auto now = Collator::Clock::now();
  Collator collator(2, kStale, 100, now);
  // Robot 0 runs ahead: nothing of it goes until robot 1 has sent something as late.
  collator.Push("a", 0, 1.0, "a1", now);
  collator.Push("a", 0, 2.0, "a2", now);
  EXPECT_TRUE(PopAll(&collator, now).empty()) << "robot 1 may still send something before 1 s";
  collator.Push("b", 1, 1.5, "b1", now);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"a1", "b1"}))
      << "a2 waits: robot 1 may still send something before 2 s";
  collator.Push("b", 1, 3.5, "b2", now);
  collator.Push("b", 1, 4.5, "b3", now);
  collator.Push("a", 0, 4.0, "a3", now);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"a2", "b2", "a3"}));
  EXPECT_EQ(collator.held(), 1u);  // b3 waits for robot 0.
  EXPECT_EQ(collator.reordered(), 1u) << "a2 arrived before b1 and went after it";
}

// Time the worker spent applying inputs is not silence: a robot is stale only after
// stale_after of the worker's waiting.
TEST(TimeCollatorTest, TimeSpentBusyIsNotARobotsSilence) {
  const auto start = Collator::Clock::now();
  Collator collator(2, kStale, 100, start);
  collator.Push("a", 0, 1.0, "a1", start);
  collator.Push("b", 1, 1.0, "b1", start);
  EXPECT_EQ(PopAll(&collator, start).size(), 2u);
  collator.Push("a", 0, 2.0, "a2", start);
  collator.Credit(milliseconds(800));  // Applying a1 and b1 took 0.8 s.
  EXPECT_TRUE(PopAll(&collator, start + milliseconds(900)).empty())
      << "robot 1 was silent for 0.1 s of waiting, not 0.9 s";
  EXPECT_EQ(PopAll(&collator, start + milliseconds(1400)), (std::vector<std::string>{"a2"}))
      << "0.6 s of waiting: robot 1 is stale";
}

// A robot outside the team (one joining: its join and first inputs come before it is in)
// waits for the others and is waited for by none; once added, it is waited for, and what of it
// was held already counts as its own.
TEST(TimeCollatorTest, ARobotAddedLaterIsWaitedForFromThenOn) {
  const auto now = Collator::Clock::now();
  Collator collator(1, kStale, 100, now);
  collator.Push("a", 0, 1.0, "a1", now);
  collator.Push("c", 1, 0.5, "join", now);
  collator.Push("c", 1, 3.0, "c1", now);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"join", "a1"}))
      << "c1 waits for robot 0 to reach 3 s";
  collator.AddRobot(now);
  EXPECT_EQ(collator.robots(), 2);
  collator.Push("a", 0, 4.0, "a2", now);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"c1"}))
      << "a2 waits: robot 1 may still send something before 4 s (c1, held, counted as its)";
  collator.Push("c", 1, 5.0, "c2", now);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"a2"}));
  EXPECT_EQ(collator.held(), 1u);
}

TEST(TimeCollatorTest, ARobotThatEndedOrWentQuietIsNotWaitedFor) {
  const auto now = Collator::Clock::now();
  Collator collator(3, kStale, 100, now);
  collator.Push("a", 0, 1.0, "a1", now);
  collator.Push("b", 1, 2.0, "b1", now);
  EXPECT_TRUE(PopAll(&collator, now).empty()) << "robot 2 has sent nothing yet";
  collator.Finish(2);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"a1"}));
  collator.Finish(0);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"b1"}));
  collator.Push("c", 2, 3.0, "c1", now);  // Back: waited for again.
  collator.Push("b", 1, 4.0, "b2", now);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"c1"}));
  EXPECT_TRUE(PopAll(&collator, now).empty()) << "b2 waits for robot 2";
  EXPECT_EQ(PopAll(&collator, now + kStale), (std::vector<std::string>{"b2"}))
      << "robot 2 sent nothing for the stale period";
}

TEST(TimeCollatorTest, ARobotNeverSeenIsWaitedForOnlyTheStalePeriod) {
  const auto now = Collator::Clock::now();
  Collator collator(2, kStale, 100, now);
  collator.Push("a", 0, 1.0, "a1", now);
  EXPECT_TRUE(PopAll(&collator, now + kStale / 2).empty());
  EXPECT_EQ(PopAll(&collator, now + kStale), (std::vector<std::string>{"a1"}));
}

TEST(TimeCollatorTest, OneStreamOfSeveralRobotsIsNeverHeldBehindItself) {
  const auto now = Collator::Clock::now();
  Collator collator(2, kStale, 100, now);
  collator.Push("both", 0, 1.0, "r0-1", now);
  collator.Push("both", 1, 1.0, "r1-1", now);
  collator.Push("both", 0, 2.0, "r0-2", now);
  collator.Push("both", 1, 2.0, "r1-2", now);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"r0-1", "r1-1", "r0-2", "r1-2"}));
  EXPECT_EQ(collator.reordered(), 0u);
}

// Full, it says which robots it waits for (the worker brings only theirs); past twice its
// capacity the earliest goes regardless.
TEST(TimeCollatorTest, FullItNamesWhatItAwaitsPastTwiceItsCapacityTheEarliestGoes) {
  const auto now = Collator::Clock::now();
  Collator collator(2, kStale, 2, now);
  collator.Push("a", 0, 1.0, "a1", now);
  EXPECT_FALSE(collator.full());
  collator.Push("a", 0, 2.0, "a2", now);
  EXPECT_TRUE(collator.full());
  EXPECT_EQ(collator.Awaited(now), std::vector<int>{1});
  collator.Push("a", 0, 3.0, "a3", now);
  collator.Push("a", 0, 4.0, "a4", now);
  EXPECT_TRUE(PopAll(&collator, now).empty()) << "four held: robot 1 is still waited for";
  collator.Push("a", 0, 5.0, "a5", now);  // Five, over twice the capacity of two.
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"a1"}));
  EXPECT_TRUE(collator.Awaited(now + 2 * kStale).empty()) << "robot 1 is stale by then";
  collator.Push("b", 1, 0.5, "b1", now);
  EXPECT_TRUE(collator.Awaited(now).empty()) << "robot 1 holds an item";
  std::vector<std::string> drained;
  while (auto item = collator.Pop(now, /*drain=*/true)) drained.push_back(*item);
  EXPECT_EQ(drained, (std::vector<std::string>{"b1", "a2", "a3", "a4", "a5"}));
}

TEST(TimeCollatorTest, AnInputWithoutATimeKeepsItsPlaceInItsStream) {
  const auto now = Collator::Clock::now();
  Collator collator(2, kStale, 100, now);
  collator.Push("a", 0, 1.0, "a1", now);
  collator.Push("b", 1, 2.0, "b1", now);
  collator.Push("a", 0, std::numeric_limits<double>::quiet_NaN(), "a-rejected", now);
  collator.Push("a", 0, 3.0, "a2", now);
  EXPECT_EQ(PopAll(&collator, now), (std::vector<std::string>{"a1", "a-rejected", "b1"}));
}

}  // namespace
}  // namespace rsp::server
