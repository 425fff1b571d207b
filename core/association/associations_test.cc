#include "core/association/associations.h"

#include <gtest/gtest.h>

#include <map>

#include "core/common/angle.h"

namespace rsp::core {
namespace {

// A map whose landmarks are given directly as predicted measurements.
class FakeMap : public LandmarkMapView {
 public:
  void Add(int64_t id, double range, double bearing, int64_t known_id = kNoKnownId) {
    LandmarkPrediction prediction;
    prediction.landmark_id = id;
    prediction.z_hat = {range, bearing};
    prediction.covariance = Eigen::Matrix2d::Identity() * 1e-4;
    predictions_[id] = prediction;
    if (known_id != kNoKnownId) known_[known_id] = id;
  }
  std::vector<int64_t> LandmarksNearSensor(double radius) const override {
    std::vector<int64_t> ids;
    for (const auto& [id, prediction] : predictions_) {
      if (prediction.z_hat.x() <= radius) ids.push_back(id);
    }
    return ids;
  }
  std::optional<int64_t> FindByKnownId(int64_t known_id) const override {
    const auto it = known_.find(known_id);
    if (it == known_.end()) return std::nullopt;
    return it->second;
  }
  LandmarkPrediction PredictObservation(int64_t id) const override { return predictions_.at(id); }

 private:
  std::map<int64_t, LandmarkPrediction> predictions_;
  std::map<int64_t, int64_t> known_;
};

RangeBearing Observation(double range, double bearing, int64_t known_id = kNoKnownId) {
  RangeBearing z;
  z.range = range;
  z.bearing = bearing;
  z.covariance = Eigen::Matrix2d::Identity() * 1e-4;
  z.known_id = known_id;
  return z;
}

TEST(NearestNeighbourAssociationTest, MatchesEachObservationToItsNearestLandmark) {
  FakeMap map;
  map.Add(1, 1.0, 0.0);
  map.Add(2, 1.0, 0.5);
  const NearestNeighbourAssociation association({});
  const Association result =
      association.Associate({Observation(1.0, 0.49), Observation(1.01, 0.01)}, map);
  ASSERT_EQ(result.matches.size(), 2u);
  std::map<int, int64_t> landmark_of;
  for (const auto& match : result.matches) landmark_of[match.observation] = match.landmark_id;
  EXPECT_EQ(landmark_of[0], 2);
  EXPECT_EQ(landmark_of[1], 1);
  EXPECT_TRUE(result.unmatched.empty());
}

TEST(NearestNeighbourAssociationTest, MutualExclusionGivesALandmarkToOneObservationOnly) {
  FakeMap map;
  map.Add(1, 1.0, 0.0);
  const NearestNeighbourAssociation association({});
  // Both within the gate of landmark 1; the closer one wins, the other is neither matched nor new.
  const Association result =
      association.Associate({Observation(1.02, 0.0), Observation(1.005, 0.0)}, map);
  ASSERT_EQ(result.matches.size(), 1u);
  EXPECT_EQ(result.matches[0].observation, 1);
  EXPECT_TRUE(result.unmatched.empty());
}

TEST(NearestNeighbourAssociationTest, FarObservationIsNewAndBorderlineIsDropped) {
  FakeMap map;
  map.Add(1, 1.0, 0.0);
  const NearestNeighbourAssociation association({});
  // sigma of the innovation is sqrt(2e-4) = 0.014 m: 0.045 m is beyond the 99 % gate (d2 = 10)
  // but inside the new-landmark distance (d2 = 40); 0.5 m is clearly new.
  const Association result =
      association.Associate({Observation(1.045, 0.0), Observation(1.5, 0.0)}, map);
  EXPECT_TRUE(result.matches.empty());
  ASSERT_EQ(result.unmatched.size(), 1u);
  EXPECT_EQ(result.unmatched[0], 1);
}

TEST(NearestNeighbourAssociationTest, BearingInnovationIsWrapped) {
  FakeMap map;
  map.Add(1, 1.0, kPi - 0.001);
  const NearestNeighbourAssociation association({});
  const Association result = association.Associate({Observation(1.0, -kPi + 0.001)}, map);
  ASSERT_EQ(result.matches.size(), 1u);
  EXPECT_LT(result.matches[0].distance2, 1.0);
}

TEST(KnownIdAssociationTest, MatchesByIdentityAndStartsUnknownOnes) {
  FakeMap map;
  map.Add(7, 1.0, 0.0, /*known_id=*/42);
  const KnownIdAssociation association;
  const Association result = association.Associate(
      {Observation(3.0, 1.0, 42), Observation(1.0, 0.0, 43), Observation(1.0, 0.0)}, map);
  ASSERT_EQ(result.matches.size(), 1u);
  EXPECT_EQ(result.matches[0].landmark_id, 7);
  EXPECT_EQ(result.matches[0].observation, 0);
  ASSERT_EQ(result.unmatched.size(), 1u);
  EXPECT_EQ(result.unmatched[0], 1);
}

TEST(KnownIdAssociationTest, AReadingFarOutsideTheGateIsAnOutlierNotANewLandmark) {
  FakeMap map;
  map.Add(7, 1.0, 0.0, /*known_id=*/42);
  const KnownIdAssociation association(/*gate_chi2=*/16.0);
  const Association result =
      association.Associate({Observation(1.3, 0.0, 42), Observation(1.01, 0.0, 42)}, map);
  EXPECT_TRUE(result.matches.empty()) << "30 cm off with 1 cm sigmas; the second is a repeat";
  EXPECT_TRUE(result.unmatched.empty());
  const Association good = association.Associate({Observation(1.01, 0.0, 42)}, map);
  ASSERT_EQ(good.matches.size(), 1u);
  EXPECT_EQ(good.matches[0].landmark_id, 7);
}

TEST(AssociationOptionsTest, ValidateNamesTheBadField) {
  AssociationOptions options;
  options.new_landmark_chi2 = 1.0;
  EXPECT_NE(options.Validate().message().find("association.new_landmark_chi2"), std::string::npos);
}

}  // namespace
}  // namespace rsp::core
