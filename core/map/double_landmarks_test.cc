#include "core/map/double_landmarks.h"

#include <gtest/gtest.h>

namespace rsp::core {
namespace {

// One landmark 1 m off its twin: each seen alone while the other is predicted in view and
// missed, never together: a suspect once both have enough exclusive sightings.
TEST(DoubleLandmarksTest, TwinsNeverSeenTogetherAreSuspectedAndNeighboursAreNot) {
  DoubleLandmarks doubles({});
  const Eigen::Vector2d twin_a(3.0, 0.0), twin_b(3.0, 0.33);   // About 1 m apart at 3 m.
  const Eigen::Vector2d near_a(2.0, -0.4), near_b(2.0, -0.1);  // Neighbours, 0.6 m apart.
  for (int scan = 0; scan < 10; ++scan) {
    const bool first = scan % 2 == 0;  // The object is matched to one twin or the other.
    doubles.Observe(
        {{1, twin_a, first}, {2, twin_b, !first}, {3, near_a, true}, {4, near_b, true}});
    if (scan < 5) {
      EXPECT_EQ(doubles.health().suspected_doubles, 0) << scan;
    }
  }
  EXPECT_EQ(doubles.health().suspected_doubles, 1);
  ASSERT_EQ(doubles.Suspects().size(), 1u);
  EXPECT_EQ(doubles.Suspects()[0], std::make_pair(int64_t{1}, int64_t{2}));
  EXPECT_NEAR(doubles.health().unseen_share, 0.25, 1e-12);  // One of four unseen each scan.

  // Seen together once: two objects after all.
  doubles.Observe({{1, twin_a, true}, {2, twin_b, true}});
  EXPECT_EQ(doubles.health().suspected_doubles, 0);
}

TEST(DoubleLandmarksTest, LandmarksWithDifferentIdentitiesAreNeverSuspects) {
  // With known association (MRCLAM's barcodes), a camera that sees one tube at a time on a map a
  // little off sees one where the other is predicted: the MPF's known-identity runs of D1 robots
  // 4 and 5 and D2 robot 4 reported "landmark pair(s) look mapped twice" with 15 tubes mapped
  // once each.
  for (const bool named : {false, true}) {
    DoubleLandmarks doubles({});
    const Eigen::Vector2d a(3.0, 0.0), b(3.0, 0.33);
    for (int scan = 0; scan < 10; ++scan) {
      const bool first = scan % 2 == 0;
      doubles.Observe(
          {{1, a, first, named ? 7 : kNoKnownId}, {2, b, !first, named ? 9 : kNoKnownId}});
    }
    EXPECT_EQ(doubles.health().suspected_doubles, named ? 0 : 1) << named;
  }
}

TEST(DoubleLandmarksTest, FarPairsAreNotWatchedAndForgottenLandmarksLeave) {
  DoubleLandmarks doubles({});
  for (int scan = 0; scan < 10; ++scan) {
    const bool first = scan % 2 == 0;
    doubles.Observe({{1, {3.0, 0.0}, first}, {2, {3.0, 1.0}, !first}});  // ~2.5 m apart.
  }
  EXPECT_EQ(doubles.health().watched_pairs, 0);
  for (int scan = 0; scan < 10; ++scan) {
    const bool first = scan % 2 == 0;
    doubles.Observe({{1, {3.0, 0.0}, first}, {5, {3.0, 0.2}, !first}});
  }
  EXPECT_EQ(doubles.health().suspected_doubles, 1);
  doubles.Forget(5);
  EXPECT_TRUE(doubles.Suspects().empty());
}

TEST(DoubleLandmarksTest, TheEvidenceSurvivesASnapshot) {
  DoubleLandmarks doubles({});
  for (int scan = 0; scan < 5; ++scan) {
    doubles.Observe({{1, {3.0, 0.0}, scan % 2 == 0}, {2, {3.0, 0.2}, scan % 2 == 1}});
  }
  StateWriter out;
  doubles.SaveState(&out);
  const std::string bytes = out.Take();
  StateReader in(bytes);
  DoubleLandmarks restored({});
  ASSERT_TRUE(restored.LoadState(&in));
  EXPECT_TRUE(in.done());
  for (auto* d : {&doubles, &restored}) d->Observe({{1, {3.0, 0.0}, false}, {2, {3.0, 0.2}, true}});
  EXPECT_EQ(restored.health().suspected_doubles, doubles.health().suspected_doubles);
  EXPECT_EQ(restored.health().suspected_doubles, 1);
  EXPECT_EQ(restored.Suspects(), doubles.Suspects());
}

// A merge the filter refused is not tried every scan: the pair stays a suspect (the health
// still says so) and is a merge candidate again once its exclusive sightings have doubled; the
// refusal survives a snapshot.
// A twin that replaced the other: the younger (id 2) seen while the older is predicted in view
// and missed, the older never seen alone since: suspected after double_replaced_sightings (10).
TEST(DoubleLandmarksTest, ATwinThatReplacedTheOtherIsSuspected) {
  DoubleLandmarks doubles({});
  for (int scan = 0; scan < 9; ++scan)
    doubles.Observe({{1, {3.0, 0.0}, false}, {2, {3.0, 0.2}, true}});
  EXPECT_EQ(doubles.health().suspected_doubles, 0);
  doubles.Observe({{1, {3.0, 0.0}, false}, {2, {3.0, 0.2}, true}});
  EXPECT_EQ(doubles.health().suspected_doubles, 1);
  // The older seen alone once: two landmarks taking turns, suspected only by the alternating rule.
  doubles.Observe({{1, {3.0, 0.0}, true}, {2, {3.0, 0.2}, false}});
  EXPECT_EQ(doubles.health().suspected_doubles, 0);
  DoubleLandmarkOptions off;
  off.replaced_sightings = 0;
  DoubleLandmarks unwatched(off);
  for (int scan = 0; scan < 20; ++scan)
    unwatched.Observe({{1, {3.0, 0.0}, false}, {2, {3.0, 0.2}, true}});
  EXPECT_EQ(unwatched.health().suspected_doubles, 0);
}

TEST(DoubleLandmarksTest, ARefusedMergeWaitsForTwiceTheEvidence) {
  DoubleLandmarks doubles({});  // 3 exclusive sightings each make a suspect.
  auto alternate = [&](DoubleLandmarks* d, int scans) {
    for (int scan = 0; scan < scans; ++scan) {
      d->Observe({{1, {3.0, 0.0}, scan % 2 == 0}, {2, {3.0, 0.2}, scan % 2 == 1}});
    }
  };
  alternate(&doubles, 6);
  ASSERT_EQ(doubles.MergeCandidates().size(), 1u);
  doubles.RefuseMerge({1, 2});  // At 6 exclusive sightings.
  EXPECT_TRUE(doubles.MergeCandidates().empty());
  EXPECT_EQ(doubles.health().suspected_doubles, 1);
  StateWriter out;
  doubles.SaveState(&out);
  const std::string bytes = out.Take();
  StateReader in(bytes);
  DoubleLandmarks restored({});
  ASSERT_TRUE(restored.LoadState(&in));
  for (auto* d : {&doubles, &restored}) {
    alternate(d, 5);
    EXPECT_TRUE(d->MergeCandidates().empty());  // 11 of the 12 needed.
    alternate(d, 1);
    EXPECT_EQ(d->MergeCandidates().size(), 1u);
  }
}

// Two landmarks 0.2 m apart (closer than min_separation_m, 0.3) are crowded whether or not
// either is seen; apart again, or one forgotten, they are not; the set survives a snapshot.
TEST(DoubleLandmarksTest, LandmarksCloserThanTheSeparationAreCrowded) {
  DoubleLandmarks doubles({});
  doubles.Observe({{1, {3.0, 0.0}, true}, {2, {3.0, 0.066}, false}, {3, {3.0, 0.5}, true}});
  EXPECT_EQ(doubles.health().crowded_pairs, 1);
  EXPECT_EQ(doubles.health().min_separation_m, 0.3);
  StateWriter out;
  doubles.SaveState(&out);
  const std::string bytes = out.Take();
  StateReader in(bytes);
  DoubleLandmarks restored({});
  ASSERT_TRUE(restored.LoadState(&in));
  EXPECT_EQ(restored.health().crowded_pairs, 1);
  doubles.Observe({{1, {3.0, 0.0}, false}, {2, {3.0, 0.2}, false}});  // 0.6 m apart now.
  EXPECT_EQ(doubles.health().crowded_pairs, 0);
  restored.Forget(2);
  EXPECT_EQ(restored.health().crowded_pairs, 0);
}

TEST(DoubleLandmarksTest, OptionsAreValidatedByName) {
  DoubleLandmarkOptions options;
  options.exclusive_sightings = 0;
  EXPECT_NE(options.Validate().message().find("maintenance.double_exclusive_sightings"),
            std::string::npos);
}

}  // namespace
}  // namespace rsp::core
