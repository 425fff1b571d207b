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
  LandmarkPrediction PredictObservation(int64_t id) const override {
    LandmarkPrediction prediction = predictions_.at(id);
    prediction.covariance(1, 1) += shared_heading_variance_;
    return prediction;
  }
  // A robot heading variance in every predicted bearing. Shared (the truth: one heading), the
  // bearings move together; not shared, the joint prediction is the default block diagonal.
  void set_heading_variance(double variance, bool shared = true) {
    shared_heading_variance_ = variance;
    shared_ = shared;
  }
  JointPrediction PredictJointObservation(const std::vector<int64_t>& ids) const override {
    JointPrediction joint = LandmarkMapView::PredictJointObservation(ids);
    for (size_t a = 0; a < ids.size(); ++a) {
      for (size_t b = 0; b < ids.size(); ++b) {
        if (a != b && shared_) joint.covariance(2 * a + 1, 2 * b + 1) += shared_heading_variance_;
      }
    }
    return joint;
  }

 private:
  double shared_heading_variance_ = 0.0;
  bool shared_ = true;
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

// Two trees 0.2 rad apart seen after an unmodelled 0.2 rad turn: each observation lands at the
// other tree's predicted bearing. Individually the nearest tree is the wrong one; jointly, one
// shared heading error explains both observations with their own trees.
class RotatedRobotTest : public ::testing::Test {
 protected:
  void SetUp() override {
    map_.Add(1, 10.0, 0.1);
    map_.Add(2, 10.0, -0.1);
    map_.set_heading_variance(0.01);  // Heading sigma 0.1 rad, shared by both.
  }
  std::vector<RangeBearing> Seen() const {
    return {Observation(10.0, 0.1 - 0.2), Observation(10.0, -0.1 - 0.2)};
  }
  AssociationOptions Options() const {
    AssociationOptions options;
    options.search_radius_m = 20.0;
    return options;
  }
  FakeMap map_;
};

std::map<int, int64_t> LandmarkOf(const Association& result) {
  std::map<int, int64_t> landmark_of;
  for (const auto& match : result.matches) landmark_of[match.observation] = match.landmark_id;
  return landmark_of;
}

TEST_F(RotatedRobotTest, JointCompatibilityPairsEachObservationWithItsOwnLandmark) {
  const JointCompatibilityAssociation association(Options());
  const Association result = association.Associate(Seen(), map_);
  EXPECT_EQ(LandmarkOf(result), (std::map<int, int64_t>{{0, 1}, {1, 2}}));
  EXPECT_TRUE(result.unmatched.empty());
}

TEST_F(RotatedRobotTest, NearestNeighbourTakesTheWrongLandmark) {
  const NearestNeighbourAssociation association(Options());
  const Association result = association.Associate(Seen(), map_);
  // Observation 0 sits on landmark 2's prediction and takes it; observation 1 is left over.
  EXPECT_EQ(LandmarkOf(result), (std::map<int, int64_t>{{0, 2}}));
}

TEST_F(RotatedRobotTest, ObservationsThatNoSingleTurnExplainsAreNotBothPaired) {
  // Each is 0.15 rad off its own landmark, in opposite directions: individually compatible,
  // jointly not (the shared heading moves both bearings the same way). Without the
  // correlation the two pairs would pass: 2.2 + 2.2 is far below the gate.
  const std::vector<RangeBearing> seen = {Observation(10.0, 0.1 + 0.15),
                                          Observation(10.0, -0.1 - 0.15)};
  const JointCompatibilityAssociation association(Options());
  EXPECT_EQ(association.Associate(seen, map_).matches.size(), 1u);
  map_.set_heading_variance(0.01, /*shared=*/false);
  EXPECT_EQ(association.Associate(seen, map_).matches.size(), 2u);
}

TEST(JointCompatibilityTest, JointGateFollowsTheChiSquareQuantiles) {
  AssociationOptions options;
  options.gate_chi2 = 9.21;  // 99 % at 2 dof.
  const JointCompatibilityAssociation association(options);
  EXPECT_DOUBLE_EQ(association.JointGate(1), 9.21);
  // Tabulated 99 % quantiles at 4, 6, 10 and 200 dof (9.21 is 98.999 % at 2 dof).
  EXPECT_NEAR(association.JointGate(2), 13.277, 1e-3);
  EXPECT_NEAR(association.JointGate(3), 16.812, 1e-3);
  EXPECT_NEAR(association.JointGate(5), 23.209, 1e-3);
  EXPECT_NEAR(association.JointGate(100), 249.445, 0.05);  // Past the table.
}

TEST(JointCompatibilityTest, FarObservationsStartLandmarksAndAnEmptyMapStartsAll) {
  FakeMap map;
  map.Add(1, 1.0, 0.0);
  AssociationOptions options;
  const JointCompatibilityAssociation association(options);
  const Association result =
      association.Associate({Observation(1.0, 0.001), Observation(1.5, 1.0)}, map);
  EXPECT_EQ(LandmarkOf(result), (std::map<int, int64_t>{{0, 1}}));
  EXPECT_EQ(result.unmatched, std::vector<int>{1});
  const Association empty = association.Associate({Observation(1.0, 0.0)}, FakeMap());
  EXPECT_TRUE(empty.matches.empty());
  EXPECT_EQ(empty.unmatched, std::vector<int>{0});
}

TEST(JointCompatibilityTest, ABudgetOfOneNodeStillPairsByTheFirstDescent) {
  FakeMap map;
  for (int k = 0; k < 6; ++k) map.Add(k, 1.0, 0.1 * k);
  AssociationOptions options;
  options.joint_max_nodes = 1;
  const JointCompatibilityAssociation association(options);
  std::vector<RangeBearing> seen;
  for (int k = 0; k < 6; ++k) seen.push_back(Observation(1.0, 0.1 * k));
  const Association result = association.Associate(seen, map);
  std::map<int, int64_t> expected;
  for (int k = 0; k < 6; ++k) expected[k] = k;
  EXPECT_EQ(LandmarkOf(result), expected);  // Each observation's nearest, jointly compatible.
}

}  // namespace
}  // namespace rsp::core
