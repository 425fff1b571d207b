#include "core/map/map_maintenance.h"

#include <gtest/gtest.h>

#include "core/filter/ekf_slam.h"
#include "core/motion/motion_models.h"
#include "core/observation/range_bearing_model.h"

namespace rsp::core {
namespace {

class MapMaintenanceTest : public ::testing::Test {
 protected:
  MapMaintenanceTest()
      : ekf_({{0, 0, 0}, Eigen::Matrix3d::Identity() * 1e-6}, std::make_shared<OdometryModel>(),
             MotionNoiseOptions{}, sensor_) {
    options_.drop_confirmed_after_misses = 4;
  }

  RangeBearing See(const Eigen::Vector2d& l) const {
    RangeBearing z;
    const Eigen::Vector2d predicted = sensor_.Predict(ekf_.pose().pose, l, nullptr, nullptr);
    z.range = predicted.x();
    z.bearing = predicted.y();
    z.covariance = Eigen::Matrix2d::Identity() * 1e-4;
    return z;
  }

  // One scan in which every observation is new (nothing mapped is matched).
  void ScanOfNew(MapMaintenance* maintenance, const std::vector<Eigen::Vector2d>& landmarks) {
    std::vector<RangeBearing> observations;
    Association association;
    for (const auto& l : landmarks) {
      association.unmatched.push_back(static_cast<int>(observations.size()));
      observations.push_back(See(l));
    }
    maintenance->Maintain(observations, association, &ekf_);
  }

  RangeBearingModel sensor_;
  LaserOptions laser_;  // 1 m range, 180 degrees.
  MapMaintenanceOptions options_;
  EkfSlam ekf_;
};

TEST_F(MapMaintenanceTest, PromotesATentativeLandmarkAfterEnoughSightings) {
  MapMaintenance maintenance(options_, laser_, sensor_);
  for (int scan = 1; scan < options_.promote_after_sightings; ++scan) {
    ScanOfNew(&maintenance, {{0.5, 0.2}});
    EXPECT_EQ(ekf_.landmark_count(), 0);
    ASSERT_EQ(maintenance.tentative().size(), 1u);
    EXPECT_EQ(maintenance.tentative()[0].status, LandmarkStatus::kTentative);
  }
  ScanOfNew(&maintenance, {{0.5, 0.2}});
  EXPECT_EQ(ekf_.landmark_count(), 1);
  EXPECT_TRUE(maintenance.tentative().empty());
  EXPECT_LT((ekf_.landmarks()[0].position - Eigen::Vector2d(0.5, 0.2)).norm(), 1e-9);
  EXPECT_EQ(maintenance.counts().promoted, 1);
}

TEST_F(MapMaintenanceTest, AtTheLandmarkCapPromotionsAndNewCandidatesAreRefusedAndCounted) {
  options_.max_landmarks = 3;
  options_.promote_after_sightings = 2;
  MapMaintenance maintenance(options_, laser_, sensor_);
  std::vector<Eigen::Vector2d> posts;
  for (int k = 0; k < 8; ++k) {  // 0.2 m apart: farther than the tentative gate.
    posts.push_back(0.6 * Eigen::Vector2d(std::cos(-1.2 + 0.34 * k), std::sin(-1.2 + 0.34 * k)));
  }
  ScanOfNew(&maintenance, posts);  // 3 candidates started, 5 refused.
  EXPECT_EQ(maintenance.tentative().size(), 3u);
  EXPECT_EQ(maintenance.counts().refused_at_cap, 5);
  ScanOfNew(&maintenance, {posts[0], posts[1], posts[2]});  // Promoted: the filter is full.
  EXPECT_EQ(ekf_.landmark_count(), 3);
  ScanOfNew(&maintenance, {posts[3]});
  ScanOfNew(&maintenance, {posts[3]});  // Would be promoted: refused, dropped.
  EXPECT_EQ(ekf_.landmark_count(), 3);
  EXPECT_TRUE(maintenance.tentative().empty());
  EXPECT_EQ(maintenance.counts().promoted, 3);
  EXPECT_EQ(maintenance.counts().refused_at_cap, 6);
  options_.max_landmarks = MapMaintenanceOptions::kMaxLandmarks + 1;
  EXPECT_NE(options_.Validate().message().find("maintenance.max_landmarks must be in [1, 100000]"),
            std::string::npos);
}

TEST_F(MapMaintenanceTest, AKnownIdentityIsPromotedOnlyAfterSightingsThatAgree) {
  options_.promote_after_sightings = 2;
  options_.tentative_gate_m = 0.1;
  MapMaintenance maintenance(options_, laser_, sensor_);
  auto sight = [&](const Eigen::Vector2d& l) {
    RangeBearing z = See(l);
    z.known_id = 9;
    Association association;
    association.unmatched = {0};
    maintenance.Maintain({z}, association, &ekf_);
  };
  sight({0.5, 0.2});
  sight({0.8, -0.3});  // A misreading: the count starts again from it.
  EXPECT_EQ(ekf_.landmark_count(), 0);
  ASSERT_EQ(maintenance.tentative().size(), 1u);
  EXPECT_EQ(maintenance.tentative()[0].sightings, 1);
  sight({0.5, 0.2});  // Disagrees with the misreading: starts again.
  sight({0.51, 0.2});
  ASSERT_EQ(ekf_.landmark_count(), 1);
  EXPECT_LT((ekf_.landmarks()[0].position - Eigen::Vector2d(0.51, 0.2)).norm(), 1e-9);
}

TEST_F(MapMaintenanceTest, DropsASpuriousSightingThatIsNotSeenAgainWhileInView) {
  MapMaintenance maintenance(options_, laser_, sensor_);
  ScanOfNew(&maintenance, {{0.5, 0.2}});
  for (int scan = 0; scan < options_.drop_tentative_after_misses; ++scan) {
    ScanOfNew(&maintenance, {});
  }
  EXPECT_TRUE(maintenance.tentative().empty());
  EXPECT_EQ(maintenance.counts().dropped_tentative, 1);
  EXPECT_EQ(ekf_.landmark_count(), 0);
}

TEST_F(MapMaintenanceTest, KeepsATentativeLandmarkThatIsOutOfView) {
  MapMaintenance maintenance(options_, laser_, sensor_);
  ScanOfNew(&maintenance, {{0.5, 0.2}});
  ekf_.Predict({0.0, kPi}, 1.0);  // Turn around: it is now behind the laser.
  for (int scan = 0; scan < 10; ++scan) ScanOfNew(&maintenance, {});
  EXPECT_EQ(maintenance.tentative().size(), 1u);
}

TEST_F(MapMaintenanceTest, RemovesAMappedLandmarkUnseenInViewButKeepsOthers) {
  options_.promote_after_sightings = 1;
  MapMaintenance maintenance(options_, laser_, sensor_);
  ScanOfNew(&maintenance, {{0.5, 0.2}, {0.6, -0.3}});
  ASSERT_EQ(ekf_.landmark_count(), 2);
  const int64_t kept = ekf_.landmarks()[1].id;
  for (int scan = 0; scan < options_.drop_confirmed_after_misses; ++scan) {
    // Only the second landmark is seen.
    Association association;
    association.matches.push_back({0, kept, 0.0});
    maintenance.Maintain({See({0.6, -0.3})}, association, &ekf_);
  }
  ASSERT_EQ(ekf_.landmark_count(), 1);
  EXPECT_EQ(ekf_.landmarks()[0].id, kept);
  EXPECT_EQ(maintenance.counts().dropped_confirmed, 1);
}

// Two landmarks never seen together, each seen where the other was predicted and missed: one
// post mapped twice. With merge_doubles the younger is merged into the older (the EKF's exact
// merge); without, both stay and the pair is reported.
TEST_F(MapMaintenanceTest, MergesASuspectedDoubleIntoTheOlderLandmarkWhenAsked) {
  for (const bool merge : {false, true}) {
    SCOPED_TRACE(merge ? "merging" : "reporting only");
    EkfSlam ekf({{0, 0, 0}, Eigen::Matrix3d::Identity() * 1e-6}, std::make_shared<OdometryModel>(),
                MotionNoiseOptions{}, sensor_);
    ekf_ = ekf;
    options_.promote_after_sightings = 1;
    options_.drop_confirmed_after_misses = 0;
    options_.merge_doubles = merge;
    MapMaintenance maintenance(options_, laser_, sensor_);
    ScanOfNew(&maintenance, {{0.5, 0.2}});
    ScanOfNew(&maintenance, {{0.6, 0.35}});
    ASSERT_EQ(ekf_.landmark_count(), 2);
    const int64_t older = ekf_.landmarks()[0].id, younger = ekf_.landmarks()[1].id;
    for (int scan = 0; scan < 6; ++scan) {
      const bool first = scan < 3;
      Association association;
      association.matches.push_back({0, first ? older : younger, 0.0});
      maintenance.Maintain({See(first ? Eigen::Vector2d(0.5, 0.2) : Eigen::Vector2d(0.6, 0.35))},
                           association, &ekf_);
    }
    if (merge) {
      ASSERT_EQ(ekf_.landmark_count(), 1);
      EXPECT_EQ(ekf_.landmarks()[0].id, older);
      EXPECT_EQ(maintenance.counts().merged, 1);
      EXPECT_EQ(maintenance.health().suspected_doubles, 0);
    } else {
      EXPECT_EQ(ekf_.landmark_count(), 2);
      EXPECT_EQ(maintenance.counts().merged, 0);
      EXPECT_EQ(maintenance.health().suspected_doubles, 1);
    }
  }
}

}  // namespace
}  // namespace rsp::core
