#include "core/filter/compressed_ekf.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <functional>
#include <map>
#include <random>
#include <tuple>

#include "core/eval/experiment.h"
#include "core/motion/motion_models.h"
#include "core/observation/range_bearing_model.h"
#include "core/pipeline/slam_pipeline.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace rsp::core {
namespace {

constexpr double kRangeM = 5.0;
constexpr double kRelative = 1e-9;  // The equality: relative to the largest entry.

double RelativeDifference(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return 1e300;
  return (a - b).cwiseAbs().maxCoeff() / std::max(1e-300, b.cwiseAbs().maxCoeff());
}

CalibrationSetup Calibrating() {
  CalibrationSetup setup;
  setup.options.odometry = true;
  setup.options.range_bias = true;
  setup.options.range_bias_var_per_s = 1e-6;
  return setup;
}

EkfOptions Compressed(double area_radius_m = 0.0) {
  EkfOptions options;
  options.compressed.enabled = true;
  options.compressed.area_radius_m = area_radius_m;
  options.compressed.background_pass_flops = 0;  // Every pass in the background, as at scale.
  return options;
}

// A robot driving twice round a 24 x 24 m square among posts on a 2 m grid (about 200 mapped,
// 10-20 in view), with noisy odometry and sightings, known identities: the same inputs for
// any filter, landmarks added when first seen.
class Drive {
 public:
  explicit Drive(uint64_t seed) : random_(seed) {
    for (int i = -2; i <= 14; ++i) {
      for (int j = -2; j <= 14; ++j) posts_.emplace_back(2.0 * i + 0.3 * (j % 3), 2.0 * j);
    }
  }

  // One scan period: ten odometry steps then a scan, into every filter.
  void Step(const std::vector<SlamFilter*>& filters) {
    const Eigen::Vector2d goal = kCorners[corner_];
    for (int k = 0; k < 10; ++k) {
      const Eigen::Vector2d to_goal = goal - Eigen::Vector2d(truth_.x, truth_.y);
      if (to_goal.norm() < 0.3) corner_ = (corner_ + 1) % 4;
      const double turn =
          std::clamp(WrapAngle(std::atan2(to_goal.y(), to_goal.x()) - truth_.theta), -0.05, 0.05);
      const Increment moved{0.06, turn};
      truth_ = OdometryModel().Apply(truth_, moved).pose;
      std::normal_distribution<double> noise(0.0, 1.0);
      const Increment measured{moved.distance * (1.0 + 0.02 * noise(random_)),
                               moved.dtheta + 0.003 * noise(random_)};
      for (SlamFilter* filter : filters) filter->Predict(measured, 0.01);
      if (after_input) after_input();
    }
    std::vector<RangeBearing> observations;
    std::vector<int> post_of;
    std::normal_distribution<double> noise(0.0, 1.0);
    for (size_t p = 0; p < posts_.size(); ++p) {
      const Eigen::Vector2d z = sensor_.Predict(truth_, posts_[p], nullptr, nullptr);
      if (z.x() > kRangeM || std::abs(z.y()) > 1.5) continue;
      RangeBearing observation;
      observation.range = z.x() + 0.02 * noise(random_);
      observation.bearing = z.y() + 0.01 * noise(random_);
      observation.covariance = Eigen::Vector2d(0.02 * 0.02, 0.01 * 0.01).asDiagonal();
      observation.known_id = static_cast<int64_t>(p);
      observations.push_back(observation);
      post_of.push_back(static_cast<int>(p));
    }
    std::vector<Match> matches;
    std::vector<int> fresh;
    for (size_t o = 0; o < observations.size(); ++o) {
      const auto it = id_of_post_.find(post_of[o]);
      if (it == id_of_post_.end()) {
        fresh.push_back(static_cast<int>(o));
      } else {
        matches.push_back({static_cast<int>(o), it->second});
      }
    }
    for (SlamFilter* filter : filters) ASSERT_TRUE(filter->Update(observations, matches).ok());
    if (after_input) after_input();
    for (const int o : fresh) {
      int64_t id = 0;
      for (SlamFilter* filter : filters) id = filter->AddLandmark(observations[o]);
      id_of_post_[post_of[o]] = id;
    }
  }

  // Called after each input has gone into every filter.
  std::function<void()> after_input;

  const Pose2& truth() const { return truth_; }
  const std::map<int, int64_t>& mapped() const { return id_of_post_; }

 private:
  const std::array<Eigen::Vector2d, 4> kCorners = {Eigen::Vector2d(24, 0), Eigen::Vector2d(24, 24),
                                                   Eigen::Vector2d(0, 24), Eigen::Vector2d(0, 0)};
  std::mt19937_64 random_;
  std::vector<Eigen::Vector2d> posts_;
  RangeBearingModel sensor_{{0.1, 0.0, 0.0}};
  Pose2 truth_{0.0, 0.0, 0.0};
  int corner_ = 0;
  std::map<int, int64_t> id_of_post_;
};

struct Filters {
  explicit Filters(const EkfOptions& options = Compressed(9.0))
      : full(Initial(), std::make_shared<OdometryModel>(), MotionNoiseOptions{}, sensor,
             Calibrating()),
        compressed(Initial(), std::make_shared<OdometryModel>(), MotionNoiseOptions{}, sensor,
                   Calibrating(), options, kRangeM) {}
  static PoseEstimate Initial() { return {{0.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-6}; }
  std::vector<SlamFilter*> both() { return {&full, &compressed}; }

  RangeBearingModel sensor{{0.1, 0.0, 0.0}};
  EkfSlam full;
  CompressedEkf compressed;
};

// The larger relative difference of state and covariance, expected within kRelative.
double ExpectWholeEqualsFull(const CompressedEkf& compressed, const EkfSlam& full) {
  const double state = RelativeDifference(compressed.whole().state(), full.state());
  const double covariance = RelativeDifference(compressed.whole().covariance(), full.covariance());
  EXPECT_LT(state, kRelative);
  EXPECT_LT(covariance, kRelative);
  return std::max(state, covariance);
}

// The equality: after every global update the whole state and covariance equal the
// full EKF's on the same input (odometry and range-bias calibration on, so the robot block is
// the full seven states), and between them every read (the map, a landmark outside the area,
// its prediction, a joint prediction across the area's edge) equals the full EKF's too.
TEST(CompressedEkfTest, EqualsTheFullEkfAfterEveryGlobalUpdateAndReadsExactlyBetween) {
  Drive drive(7);
  Filters f;
  int64_t updates_seen = 0, outside_reads = 0;
  double largest = 0.0;
  drive.after_input = [&] {
    if (f.compressed.global_updates() == updates_seen) return;
    updates_seen = f.compressed.global_updates();
    f.compressed.WaitForGlobalUpdate();  // Its pass, in the background.
    largest = std::max(largest, ExpectWholeEqualsFull(f.compressed, f.full));
  };
  for (int scan = 0; scan < 1000; ++scan) {
    drive.Step(f.both());
    if (scan % 97 != 0) continue;
    const std::vector<LandmarkEstimate> a = f.compressed.landmarks(), b = f.full.landmarks();
    ASSERT_EQ(a.size(), b.size());
    for (size_t k = 0; k < a.size(); ++k) {
      ASSERT_EQ(a[k].id, b[k].id);
      EXPECT_LT((a[k].position - b[k].position).cwiseAbs().maxCoeff(), 1e-9);
      EXPECT_LT(RelativeDifference(a[k].covariance, b[k].covariance), kRelative);
    }
    // The landmarks near the sensor at any radius (the exact means outside the area, where
    // their bound lets them be near).
    for (const double radius : {3.0, 8.0, 20.0}) {
      std::vector<int64_t> u = f.compressed.LandmarksNearSensor(radius);
      std::vector<int64_t> v = f.full.LandmarksNearSensor(radius);
      std::sort(u.begin(), u.end());
      std::sort(v.begin(), v.end());
      EXPECT_EQ(u, v) << radius;
    }
    // A landmark far outside the area and one in view, predicted alone and jointly.
    int64_t far = 0;
    double farthest = 0.0;
    for (const LandmarkEstimate& l : b) {
      const double d = (l.position - f.full.pose().pose.translation()).norm();
      if (d > farthest) std::tie(far, farthest) = std::make_pair(l.id, d);
    }
    const std::vector<int64_t> in_view = f.compressed.LandmarksNearSensor(3.0);
    if (farthest > 12.0 && !in_view.empty()) {
      const int64_t near = in_view[0];
      ++outside_reads;
      const LandmarkPrediction p = f.compressed.PredictObservation(far);
      const LandmarkPrediction q = f.full.PredictObservation(far);
      EXPECT_LT((p.z_hat - q.z_hat).cwiseAbs().maxCoeff(), 1e-9);
      EXPECT_LT(RelativeDifference(p.covariance, q.covariance), kRelative);
      const JointPrediction j = f.compressed.PredictJointObservation({near, far});
      const JointPrediction k = f.full.PredictJointObservation({near, far});
      EXPECT_LT((j.z_hat - k.z_hat).cwiseAbs().maxCoeff(), 1e-9);
      EXPECT_LT(RelativeDifference(j.covariance, k.covariance), kRelative);
    }
  }
  EXPECT_GT(updates_seen, 15);  // Two laps of 96 m, a new area every 2 m or so.
  EXPECT_GT(outside_reads, 3);
  EXPECT_LT(f.compressed.area_landmark_count(), f.compressed.landmark_count() / 4);
  f.compressed.Synchronize();
  largest = std::max(largest, ExpectWholeEqualsFull(f.compressed, f.full));
  EXPECT_EQ(f.compressed.landmark_count(), f.full.landmark_count());
  std::printf(
      "%lld global updates, %d landmarks (%d in the last area), largest relative "
      "difference %.2e\n",
      static_cast<long long>(updates_seen), f.full.landmark_count(),
      f.compressed.area_landmark_count(), largest);
}

// Updates that reach outside the area, removals on both sides of its edge, a merge of a double
// and a pose measurement: each as the full EKF applies it.
TEST(CompressedEkfTest, CorrectionsAcrossTheAreasEdgeEqualTheFullEkf) {
  Drive drive(11);
  Filters f;
  for (int scan = 0; scan < 300; ++scan) drive.Step(f.both());
  const auto far_from_robot = [&](int64_t id) {
    return (f.full.landmark(id)->position - f.full.pose().pose.translation()).norm() > 12.0;
  };
  std::vector<int64_t> far;
  for (const auto& [post, id] : drive.mapped()) {
    if (far_from_robot(id)) far.push_back(id);
  }
  ASSERT_GE(far.size(), 3u);
  // A long-range sighting of a landmark of B (the revisit recogniser's kind): a new area.
  const int64_t before = f.compressed.global_updates();
  const LandmarkPrediction seen = f.full.PredictObservation(far[0]);
  RangeBearing observation;
  observation.range = seen.z_hat.x() + 0.05;
  observation.bearing = seen.z_hat.y() - 0.01;
  observation.covariance = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  for (SlamFilter* filter : f.both())
    ASSERT_TRUE(filter->Update({observation}, {{0, far[0]}}).ok());
  EXPECT_GT(f.compressed.global_updates(), before);
  // Removed outside the area and inside it.
  const int64_t in_view = f.compressed.LandmarksNearSensor(3.0).at(0);
  for (SlamFilter* filter : f.both()) {
    filter->RemoveLandmark(far[1]);
    filter->RemoveLandmark(in_view);
  }
  EXPECT_FALSE(f.compressed.landmark(far[1]).has_value());
  // A double of a landmark in view, merged into a landmark of B; a pose measurement.
  const int64_t twin = f.compressed.LandmarksNearSensor(3.0).at(0);
  const LandmarkPrediction twin_seen = f.full.PredictObservation(twin);
  RangeBearing again;
  again.range = twin_seen.z_hat.x();
  again.bearing = twin_seen.z_hat.y();
  again.covariance = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  int64_t double_id = 0;
  for (SlamFilter* filter : f.both()) double_id = filter->AddLandmark(again);
  for (SlamFilter* filter : f.both()) ASSERT_TRUE(filter->MergeLandmarks(far[2], double_id).ok());
  PoseEstimate measured = f.full.pose();
  measured.pose.x += 0.1;
  measured.covariance = Eigen::Matrix3d::Identity() * 1e-3;
  for (SlamFilter* filter : f.both()) ASSERT_TRUE(filter->ObservePose(measured).ok());
  for (int scan = 0; scan < 100; ++scan) drive.Step(f.both());
  f.compressed.Synchronize();
  ExpectWholeEqualsFull(f.compressed, f.full);
  EXPECT_EQ(f.compressed.landmark_count(), f.full.landmark_count());
  EXPECT_FALSE(f.compressed.MergeLandmarks(far[1], far[2]).ok());  // far[1] is gone.
}

// A global update's pass runs in the background; once it is done, the next changes give every
// landmark of the rest with the whole map's estimate (watchers get it without a read of each), and
// only once.
TEST(CompressedEkfTest, TheRestIsGivenOnceItsBackgroundPassIsDone) {
  Drive drive(3);
  Filters f;
  int64_t before = 0;
  for (int scan = 0; scan < 1000 && f.compressed.global_updates() < 30; ++scan) {
    before = f.compressed.global_updates();
    drive.Step({&f.compressed});
  }
  ASSERT_GT(f.compressed.global_updates(), before);
  f.compressed.WaitForGlobalUpdate();
  const LandmarkChanges changes = f.compressed.TakeLandmarkChanges();
  EXPECT_FALSE(changes.all);
  const int rest = f.compressed.landmark_count() - f.compressed.area_landmark_count();
  ASSERT_GT(rest, 20);
  ASSERT_EQ(static_cast<int>(changes.given.size()), rest);
  for (const LandmarkEstimate& given : changes.given) {
    const std::optional<LandmarkEstimate> whole = f.compressed.whole().landmark(given.id);
    ASSERT_TRUE(whole.has_value());
    EXPECT_EQ(given.position, whole->position);
    EXPECT_EQ(given.covariance, whole->covariance);
    EXPECT_FALSE(f.compressed.area_landmark_count() > 0 &&
                 std::count(changes.changed.begin(), changes.changed.end(), given.id) > 0);
  }
  EXPECT_TRUE(f.compressed.TakeLandmarkChanges().given.empty());
}

// The ledger's changed columns (ekf_slam.h AreaLedger::changed): the robot's and those of the
// landmarks seen in the area, no others; every other column exactly as extracted; the same after
// a removal and after the ledger is saved and read back. What lets the global update skip them.
TEST(CompressedEkfTest, OnlyTheRobotAndTheLandmarksSeenInTheAreaChangeItsLedger) {
  Drive drive(3);
  Filters f;
  for (int scan = 0; scan < 120; ++scan) drive.Step({&f.full});
  const std::vector<int64_t> ids = f.full.landmark_ids();
  Eigen::MatrixXd outside;
  std::unique_ptr<EkfSlam> area = f.full.ExtractArea(ids, &outside);
  std::map<int64_t, int> sightings;
  for (const LandmarkEstimate& l : area->landmarks()) sightings[l.id] = l.sightings;
  for (int scan = 0; scan < 15; ++scan) drive.Step({area.get()});
  area->SettleMotion();
  std::vector<int> seen;  // The extracted columns of the landmarks sighted since.
  for (int k = 0; k < EkfSlam::kRobot; ++k) seen.push_back(k);
  for (size_t j = 0; j < ids.size(); ++j) {
    if (area->landmark(ids[j])->sightings > sightings[ids[j]]) {
      seen.push_back(EkfSlam::kRobot + 2 * static_cast<int>(j));
      seen.push_back(EkfSlam::kRobot + 2 * static_cast<int>(j) + 1);
    }
  }
  const EkfSlam::AreaLedger& ledger = area->area_ledger();
  EXPECT_EQ(ledger.changed, seen);
  EXPECT_GT(seen.size(), EkfSlam::kRobot + 4);
  EXPECT_LT(seen.size(), ledger.phi.cols() / 2);  // Most of the area was not seen.
  auto expect_unchanged_as_extracted = [](const EkfSlam::AreaLedger& ledger) {
    for (int j = 0; j < ledger.phi.cols(); ++j) {
      if (std::binary_search(ledger.changed.begin(), ledger.changed.end(), j)) continue;
      EXPECT_EQ(ledger.theta(j), 0.0) << j;
      EXPECT_TRUE(ledger.psi.col(j).isZero(0.0)) << j;
      EXPECT_LE((ledger.phi.col(j).array() != 0.0).count(), 1) << j;
      EXPECT_TRUE(ledger.phi.col(j).isZero(0.0) || ledger.phi.col(j).sum() == 1.0) << j;
    }
  };
  expect_unchanged_as_extracted(ledger);
  // An unseen landmark removed: its column is zero, still unchanged; the others as they were.
  const auto unseen = std::find_if(ids.begin(), ids.end(), [&](int64_t id) {
    return area->landmark(id)->sightings == sightings[id];
  });
  ASSERT_NE(unseen, ids.end());
  area->RemoveLandmark(*unseen);
  EXPECT_EQ(area->area_ledger().changed, seen);
  expect_unchanged_as_extracted(area->area_ledger());
  StateWriter out;
  ASSERT_TRUE(area->SaveState(&out));
  area->SaveArea(&out);
  std::unique_ptr<EkfSlam> loaded = f.full.ExtractArea(ids, &outside);
  StateReader in(out.bytes());
  ASSERT_TRUE(loaded->LoadState(&in).ok());
  ASSERT_TRUE(loaded->LoadArea(&in));
  EXPECT_EQ(loaded->area_ledger().changed, seen);
}

// Saved within an area and loaded into a new filter, both go on bit for bit alike: saved right
// after a global update (its pass still running) and long after one.
TEST(CompressedEkfTest, ASavedFilterGoesOnBitForBit) {
  for (const bool just_after : {true, false}) {
    Drive drive(5);
    Filters f;
    int scan = 0;
    for (int64_t before = 0; scan < 250 || (just_after && f.compressed.global_updates() == before);
         ++scan) {
      if (scan == 250) before = f.compressed.global_updates();
      drive.Step({&f.compressed});
    }
    Drive replay = drive;  // The same inputs from here on.
    StateWriter saved;
    ASSERT_TRUE(f.compressed.SaveState(&saved));
    Filters loaded;
    StateReader reader(saved.bytes());
    ASSERT_TRUE(loaded.compressed.LoadState(&reader).ok());
    for (int more = 0; more < 250; ++more) {
      drive.Step({&f.compressed});
      replay.Step({&loaded.compressed});
    }
    StateWriter a, b;
    ASSERT_TRUE(loaded.compressed.SaveState(&a));
    ASSERT_TRUE(f.compressed.SaveState(&b));
    EXPECT_EQ(a.bytes(), b.bytes()) << just_after;
    EXPECT_GT(f.compressed.global_updates(), 5);
  }
}

// Case Study One through the whole pipeline (extraction, association, map maintenance): the
// compressed EKF with areas far smaller than the loop (a new one every 0.5 m) ends with the full
// EKF's estimate.
TEST(CompressedEkfTest, CaseStudyOneThroughThePipelineEndsWithTheFullEkfsEstimate) {
  const Scenario scenario = CaseStudyOne();
  PipelineOptions full = DefaultPipelineOptions(scenario);
  full.calibration.range_bias = true;
  PipelineOptions compressed = full;
  compressed.ekf.compressed.enabled = true;
  compressed.ekf.compressed.area_radius_m = scenario.laser.max_range_m + 0.7;
  std::unique_ptr<SlamPipeline> a, b;
  const PoseEstimate start{scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8};
  ASSERT_TRUE(SlamPipeline::Create(full, start, &a).ok());
  ASSERT_TRUE(SlamPipeline::Create(compressed, start, &b).ok());
  Simulator simulator(scenario, {}, 3);
  SimulationStep step;
  while (simulator.Next(&step)) {
    for (SlamPipeline* pipeline : {a.get(), b.get()}) {
      if (step.scan) {
        ASSERT_TRUE(pipeline->AddScan(*step.scan).ok());
      }
      ASSERT_TRUE(pipeline->AddOdometry(step.odometry).ok());
    }
  }
  a->Finish();
  b->Finish();
  const auto& filter = dynamic_cast<const CompressedEkf&>(b->filter());
  EXPECT_GT(filter.global_updates(), 100);
  const SlamEstimate x = a->Estimate(), y = b->Estimate();
  EXPECT_LT(RelativeDifference(y.pose.pose.vector(), x.pose.pose.vector()), kRelative);
  EXPECT_LT(RelativeDifference(y.pose.covariance, x.pose.covariance), kRelative);
  ASSERT_EQ(y.landmarks.size(), x.landmarks.size());
  for (size_t k = 0; k < x.landmarks.size(); ++k) {
    EXPECT_EQ(y.landmarks[k].id, x.landmarks[k].id);
    EXPECT_LT((y.landmarks[k].position - x.landmarks[k].position).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT(RelativeDifference(y.landmarks[k].covariance, x.landmarks[k].covariance), kRelative);
  }
  ExpectWholeEqualsFull(filter, dynamic_cast<const EkfSlam&>(a->filter()));
}

TEST(CompressedEkfTest, OptionsThatCannotWorkAreRefused) {
  EkfOptions options = Compressed();
  EXPECT_TRUE(options.Validate().ok());
  options.observability_constraint_heading_sigma_rad = 0.2;
  EXPECT_NE(options.Validate().message().find("observability_constraint"), std::string::npos);
  options = Compressed();
  options.compressed.view_margin_m = -1.0;
  EXPECT_FALSE(options.Validate().ok());
  PipelineOptions pipeline;
  pipeline.ekf = Compressed(pipeline.laser.max_range_m);
  const Status small = pipeline.Validate();
  EXPECT_NE(small.message().find("would hold less than the laser sees"), std::string::npos)
      << small.message();
}

}  // namespace
}  // namespace rsp::core
