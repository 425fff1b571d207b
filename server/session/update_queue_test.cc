#include "server/session/update_queue.h"

#include <gtest/gtest.h>

#include <atomic>
#include <map>
#include <thread>

namespace rsp::server {
namespace {

core::LandmarkEstimate Landmark(int64_t id, double x) {
  core::LandmarkEstimate landmark;
  landmark.id = id;
  landmark.position = {x, 0.0};
  return landmark;
}

SessionUpdate Delta(double x, std::vector<core::LandmarkEstimate> landmarks = {},
                    std::vector<int64_t> removed = {}) {
  SessionUpdate update;
  update.robot_time = x;
  update.pose.pose.x = x;
  update.landmarks = std::move(landmarks);
  update.removed_landmarks = std::move(removed);
  return update;
}

// What a watcher reconstructs from the updates it receives.
void Apply(const SessionUpdate& update, std::map<int64_t, double>* map, double* pose_x) {
  if (update.snapshot) map->clear();
  for (const auto& landmark : update.landmarks) (*map)[landmark.id] = landmark.position.x();
  for (const int64_t id : update.removed_landmarks) map->erase(id);
  *pose_x = update.pose.pose.x;
}

TEST(UpdateQueueTest, KeepsOrderBelowCapacity) {
  UpdateQueue queue(4);
  for (int k = 0; k < 3; ++k) queue.Push(Delta(k));
  for (int k = 0; k < 3; ++k) EXPECT_EQ(queue.TryPop(false)->pose.pose.x, k);
  EXPECT_FALSE(queue.TryPop(false).has_value());
  EXPECT_EQ(queue.conflated(), 0u);
}

// A team's updates each carry one robot's pose: merged, the others stay in `robots` at their
// latest, and the poses kept for an every-pose watcher say whose they are.
TEST(UpdateQueueTest, ConflatedTeamUpdatesKeepEveryRobotsLatestPose) {
  UpdateQueue queue(1, /*keep_passed_poses=*/true);
  for (int k = 0; k < 5; ++k) {
    SessionUpdate update = Delta(k);
    update.robot_id = k % 2;
    update.own_frame = k == 3;
    queue.Push(update);
  }
  const auto update = queue.TryPop(false);
  ASSERT_TRUE(update.has_value());
  EXPECT_EQ(update->robot_id, 0);
  EXPECT_EQ(update->pose.pose.x, 4.0);
  ASSERT_EQ(update->robots.size(), 1u) << "the others: robot 0's pose is the update's";
  EXPECT_EQ(update->robots[0].robot_id, 1);
  EXPECT_EQ(update->robots[0].robot_time, 3.0);
  EXPECT_TRUE(update->robots[0].own_frame);
  ASSERT_EQ(update->passed_poses.size(), 4u);
  for (const TimedPose& passed : update->passed_poses) {
    EXPECT_EQ(passed.robot_id, static_cast<int>(passed.robot_time) % 2);
  }
}

TEST(UpdateQueueTest, FullQueueConflatesLatestPoseAndMergedLandmarks) {
  UpdateQueue queue(1);
  queue.Push(Delta(1.0, {Landmark(1, 1.0), Landmark(2, 2.0)}));
  queue.Push(Delta(2.0, {Landmark(1, 1.5), Landmark(3, 3.0)}, {2}));
  queue.Push(Delta(3.0, {}, {3, 9}));
  const auto update = queue.TryPop(false);
  ASSERT_TRUE(update.has_value());
  EXPECT_FALSE(queue.TryPop(false).has_value());
  EXPECT_EQ(update->pose.pose.x, 3.0);
  EXPECT_EQ(update->conflated_updates, 2u);
  std::map<int64_t, double> map;
  double pose_x = 0.0;
  Apply(*update, &map, &pose_x);
  EXPECT_EQ(map, (std::map<int64_t, double>{{1, 1.5}}));
}

// One published update's copies share its encoding; a merged one is its watcher's own.
TEST(UpdateQueueTest, AMergedUpdateDropsTheSharedEncoding) {
  UpdateQueue fast(4), slow(1);
  SessionUpdate first = Delta(1.0, {Landmark(1, 1.0)});
  first.encoded = std::make_shared<EncodedUpdate>();
  SessionUpdate second = Delta(2.0, {Landmark(1, 1.5)});
  second.encoded = std::make_shared<EncodedUpdate>();
  for (UpdateQueue* queue : {&fast, &slow}) {
    queue->Push(first);
    queue->Push(second);
  }
  const auto fast_first = fast.TryPop(false);
  ASSERT_TRUE(fast_first.has_value());
  EXPECT_EQ(fast_first->encoded, first.encoded);  // Shared: encoded once for both.
  const auto merged = slow.TryPop(false);
  ASSERT_TRUE(merged.has_value());
  EXPECT_EQ(merged->conflated_updates, 1u);
  EXPECT_EQ(merged->encoded, nullptr);
}

TEST(UpdateQueueTest, AQueueThatKeepsPassedPosesHandsOnEveryMergedPose) {
  // WatchRequest.every_pose: the merged updates' poses ride along, oldest first; a queue
  // without it keeps none.
  for (const bool keep : {false, true}) {
    UpdateQueue queue(1, keep);
    for (int k = 1; k <= 5; ++k)
      queue.Push(
          Delta(k, k == 3 ? std::vector{Landmark(1, 1.0)} : std::vector<core::LandmarkEstimate>{}));
    const auto update = queue.TryPop(false);
    ASSERT_TRUE(update.has_value());
    EXPECT_EQ(update->pose.pose.x, 5.0);
    EXPECT_EQ(update->conflated_updates, 4u);
    std::vector<double> times;
    for (const TimedPose& passed : update->passed_poses) {
      times.push_back(passed.robot_time);
      EXPECT_EQ(passed.pose.x, passed.robot_time);
    }
    EXPECT_EQ(times, keep ? std::vector<double>({1, 2, 3, 4}) : std::vector<double>{});
  }
}

// A paced watcher takes everything queued as one update: the same map and pose as taking them
// one by one, each merged one counted.
TEST(UpdateQueueTest, TakingEverythingMergedEndsWhereTakingOneByOneDoes) {
  UpdateQueue merged(8), one_by_one(8);
  const std::vector<SessionUpdate> updates = {Delta(1, {Landmark(1, 1.0), Landmark(2, 2.0)}),
                                              Delta(2, {Landmark(1, 1.5)}), Delta(3, {}, {2}),
                                              Delta(4, {Landmark(3, 3.0)}), Delta(5)};
  for (const auto& update : updates) {
    merged.Push(update);
    one_by_one.Push(update);
  }
  std::map<int64_t, double> merged_map, expected_map;
  double merged_x = 0.0, expected_x = 0.0;
  const auto update = merged.TryPopMerged(false);
  ASSERT_TRUE(update.has_value());
  Apply(*update, &merged_map, &merged_x);
  while (const auto next = one_by_one.TryPop(false)) Apply(*next, &expected_map, &expected_x);
  EXPECT_EQ(merged_map, expected_map);
  EXPECT_EQ(merged_x, expected_x);
  EXPECT_EQ(update->conflated_updates, 4u);
  EXPECT_EQ(merged.conflated(), 4u);
  EXPECT_FALSE(merged.TryPopMerged(false).has_value());
}

TEST(UpdateQueueTest, SnapshotStaysASnapshotWhenConflated) {
  UpdateQueue queue(1);
  SessionUpdate snapshot = Delta(0.0, {Landmark(1, 1.0), Landmark(2, 2.0)});
  snapshot.snapshot = true;
  queue.Push(snapshot);
  queue.Push(Delta(1.0, {Landmark(4, 4.0)}, {1}));
  const auto update = queue.TryPop(false);
  EXPECT_TRUE(update->snapshot);
  EXPECT_TRUE(update->removed_landmarks.empty());
  std::map<int64_t, double> map;
  double pose_x = 0.0;
  Apply(*update, &map, &pose_x);
  EXPECT_EQ(map, (std::map<int64_t, double>{{2, 2.0}, {4, 4.0}}));
}

TEST(UpdateQueueTest, ArmedConsumerIsWokenByTheNextPush) {
  UpdateQueue queue(2);
  int woken = 0;
  queue.set_listener([&] { ++woken; });
  EXPECT_FALSE(queue.Push(Delta(0.0)));  // Not armed: nobody waits.
  ASSERT_TRUE(queue.TryPop(true).has_value());
  EXPECT_FALSE(queue.TryPop(true).has_value());  // Empty: arms.
  EXPECT_TRUE(queue.Push(Delta(1.0)));
  queue.Wake();
  EXPECT_EQ(woken, 1);
  EXPECT_FALSE(queue.Push(Delta(2.0)));  // Wakes once per arming.
}

TEST(UpdateQueueTest, SlowConsumerOnAnotherThreadEndsWithTheProducersState) {
  UpdateQueue queue(8);
  std::map<int64_t, double> truth;
  std::atomic<bool> done{false};
  std::map<int64_t, double> seen;
  double pose_x = -1.0;
  std::thread consumer([&] {
    for (;;) {
      const bool finished = done.load();
      while (auto update = queue.TryPop(false)) Apply(*update, &seen, &pose_x);
      if (finished) break;
      std::this_thread::sleep_for(std::chrono::microseconds(50));
    }
  });
  for (int k = 1; k <= 20000; ++k) {
    std::vector<core::LandmarkEstimate> landmarks = {Landmark(k % 37, k)};
    std::vector<int64_t> removed;
    if (k % 5 == 0) removed.push_back((k * 7) % 37);
    for (const auto& l : landmarks) truth[l.id] = l.position.x();
    for (const int64_t id : removed) truth.erase(id);
    queue.Push(Delta(k, std::move(landmarks), std::move(removed)));
  }
  done = true;
  consumer.join();
  EXPECT_EQ(seen, truth);
  EXPECT_EQ(pose_x, 20000.0);
  std::printf("conflated %llu of 20000 updates\n",
              static_cast<unsigned long long>(queue.conflated()));
}

}  // namespace
}  // namespace rsp::server
