// RSP's EKF against MRPT's mrpt::slam::CRangeBearingKFSLAM2D in the same run, on the same
// simulated range-bearing stream with known landmark ids (~10 observations per 10 Hz step).
// Each run first maps all N landmarks from the start pose, then times `--steps` steps of a
// robot driving a circle among them. Prints time per step and accuracy for RSP's EKF, MRPT's
// kfEKFAlaDavison and kfEKFNaive, and the ratios.
//
//   mrpt_compare_bench [--sizes 100,200,400,800,1000] [--steps 50] [--naive-max-n 1000]
// MRPT is an optional dependency of this benchmark only (Debian: libmrpt-slam-dev).
#include <mrpt/obs/CActionCollection.h>
#include <mrpt/obs/CActionRobotMovement2D.h>
#include <mrpt/obs/CObservationBearingRange.h>
#include <mrpt/obs/CSensoryFrame.h>
#include <mrpt/poses/CPose2D.h>
#include <mrpt/poses/CPosePDFGaussian.h>
#include <mrpt/slam/CRangeBearingKFSLAM2D.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "common/command_line.h"
#include "core/pipeline/slam_pipeline.h"

namespace {

using namespace rsp::core;
using Clock = std::chrono::steady_clock;

constexpr double kRangeSigma = 0.01;
constexpr double kBearingSigma = 0.5 * kPi / 180.0;
constexpr double kViewRange = 5.0;
constexpr int kOdometryPerStep = 10;  // 100 Hz odometry, 10 Hz observations.
constexpr double kHeadingSigma =
    0.01 * kPi /
    180.0;  // Per odometry sample.  // With posts every 2 m and a 180 deg view: ~10 in view.

struct Sighting {
  double range, bearing;
  int id;
};

struct Step {
  Pose2 truth;
  Pose2 odometry;  // The dead-reckoned pose (noisy odometry), as Player position2d reports it.
  std::vector<Sighting> sightings;
  std::vector<Pose2> odometry_after;  // The 100 Hz odometry on the way to the next step.
};

struct Stream {
  std::vector<Eigen::Vector2d> landmarks;
  std::vector<Step> steps;  // steps[0]: at the start, sees every landmark (the initial map).
};

Stream MakeStream(int n, int steps, uint64_t seed) {
  Stream stream;
  std::mt19937_64 random(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> jitter(-0.5, 0.5);
  const int columns = static_cast<int>(std::ceil(std::sqrt(n)));
  for (int k = 0; k < n; ++k) {
    stream.landmarks.emplace_back(2.0 * (k % columns) + 1.0 + jitter(random),
                                  2.0 * (k / columns) + 1.0 + jitter(random));
  }
  const Eigen::Vector2d center(columns, columns);         // Mid-world, between the rows.
  const double radius = 3.0, step_angle = 0.05 / radius;  // 0.5 m/s at 10 Hz.
  Pose2 truth{center.x() + radius, center.y(), kPi / 2};
  Pose2 odometry = truth;
  for (int s = 0; s <= steps; ++s) {
    Step step;
    step.truth = truth;
    step.odometry = odometry;
    for (int k = 0; k < n; ++k) {
      const Eigen::Vector2d d = stream.landmarks[k] - truth.translation();
      const double bearing = WrapAngle(std::atan2(d.y(), d.x()) - truth.theta);
      if (s > 0 && (d.norm() > kViewRange || std::abs(bearing) > kPi / 2)) continue;
      step.sightings.push_back({d.norm() + kRangeSigma * normal(random),
                                WrapAngle(bearing + kBearingSigma * normal(random)), k});
    }
    stream.steps.push_back(step);
    // Truth moves along the circle; odometry (100 Hz, ten samples per step) sees each arc's
    // chord with 1 % distance and 0.01 deg heading noise.
    const double angle = step_angle / kOdometryPerStep;
    const double chord = 2.0 * radius * std::sin(angle / 2);
    const Pose2 arc{chord * std::cos(angle / 2), chord * std::sin(angle / 2), angle};
    for (int k = 0; k < kOdometryPerStep; ++k) {
      truth = truth.Compose(arc);
      odometry = odometry.Compose({arc.x * (1.0 + 0.01 * normal(random)), arc.y,
                                   arc.theta + kHeadingSigma * normal(random)});
      stream.steps.back().odometry_after.push_back(odometry);
    }
  }
  return stream;
}

struct Result {
  double ms_per_step = 0.0;
  double mean_position_error_m = 0.0;
  double landmark_rmse_m = 0.0;
  bool ran = false;
};

Result RunRsp(const Stream& stream) {
  PipelineOptions options;
  options.association.mode = AssociationMode::kKnownId;
  options.maintenance.promote_after_sightings = 1;  // Like MRPT: a new id joins at once.
  options.maintenance.drop_confirmed_after_misses = 0;
  options.laser.max_range_m = 1000.0;           // The first step sees the whole world.
  options.laser.field_of_view_rad = 2.0 * kPi;  // Only the view test uses these here.
  options.laser.angular_resolution_rad =
      options.laser.field_of_view_rad / (options.laser.beam_count - 1);
  options.laser.robot_T_sensor = {};
  options.max_observation_lag_s = 1.0;
  // The stream's own odometry noise: 1 % of distance, kHeadingSigma per 5 mm sample.
  options.motion.noise.distance_var_per_m = 1e-4 * 0.005;
  options.motion.noise.dtheta_var_per_m = kHeadingSigma * kHeadingSigma / 0.005;
  options.motion.noise.dtheta_var_per_rad = 0.0;
  PoseEstimate initial{stream.steps[0].truth, Eigen::Matrix3d::Identity() * 1e-8};
  std::unique_ptr<SlamPipeline> pipeline;
  if (const Status status = SlamPipeline::Create(options, initial, &pipeline); !status.ok()) {
    std::fprintf(stderr, "rsp pipeline: %s\n", status.message().c_str());
    std::exit(1);
  }
  // The odometry frame starts at the true start pose: the pipeline uses increments only.
  Result result;
  Clock::duration timed{};
  for (size_t s = 0; s < stream.steps.size(); ++s) {
    const Step& step = stream.steps[s];
    const double time = 0.1 * static_cast<double>(s);
    ObservationSet set;
    set.time = time;
    for (const Sighting& sighting : step.sightings) {
      RangeBearing z;
      z.range = sighting.range;
      z.bearing = sighting.bearing;
      z.covariance =
          Eigen::Vector2d(kRangeSigma * kRangeSigma, kBearingSigma * kBearingSigma).asDiagonal();
      z.known_id = sighting.id;
      set.observations.push_back(z);
    }
    auto check = [](const Status& status) {
      if (!status.ok()) {
        std::fprintf(stderr, "rsp pipeline: %s\n", status.message().c_str());
        std::exit(1);
      }
    };
    const auto start = Clock::now();
    if (s == 0) {
      check(pipeline->AddOdometry({time, step.odometry}));
    } else {
      const auto& odometry = stream.steps[s - 1].odometry_after;
      for (int k = 0; k < kOdometryPerStep; ++k) {
        check(pipeline->AddOdometry({time - 0.1 + 0.1 * (k + 1) / kOdometryPerStep, odometry[k]}));
      }
    }
    check(pipeline->AddObservations(set));
    if (s > 0) timed += Clock::now() - start;
    if (s > 0) {
      result.mean_position_error_m +=
          (pipeline->pose().pose.translation() - step.truth.translation()).norm();
    }
  }
  const double steps = static_cast<double>(stream.steps.size() - 1);
  result.ms_per_step = std::chrono::duration<double, std::milli>(timed).count() / steps;
  result.mean_position_error_m /= steps;
  double sum2 = 0.0;
  const auto landmarks = pipeline->Estimate().landmarks;
  for (const auto& landmark : landmarks) {
    sum2 += (landmark.position - stream.landmarks[landmark.known_id]).squaredNorm();
  }
  result.landmark_rmse_m = std::sqrt(sum2 / static_cast<double>(landmarks.size()));
  result.ran = true;
  return result;
}

Result RunMrpt(const Stream& stream, mrpt::bayes::TKFMethod method) {
  mrpt::slam::CRangeBearingKFSLAM2D slam;
  slam.KF_options.method = method;
  slam.options.std_sensor_range = static_cast<float>(kRangeSigma);
  slam.options.std_sensor_yaw = static_cast<float>(kBearingSigma);
  mrpt::obs::CActionRobotMovement2D::TMotionModelOptions motion;
  motion.modelSelection = mrpt::obs::CActionRobotMovement2D::mmGaussian;
  motion.gaussianModel = {0.01, 0.0, 0.0, 0.01, 0.001, kHeadingSigma * std::sqrt(kOdometryPerStep)};
  // MRPT starts at the origin: its estimates are in the frame of the start pose.
  Result result;
  Clock::duration timed{};
  for (size_t s = 0; s < stream.steps.size(); ++s) {
    const Step& step = stream.steps[s];
    auto action = mrpt::obs::CActionCollection::Create();
    mrpt::obs::CActionRobotMovement2D movement;
    Pose2 increment{};
    if (s > 0) increment = stream.steps[s - 1].odometry.Inverse().Compose(step.odometry);
    movement.computeFromOdometry(mrpt::poses::CPose2D(increment.x, increment.y, increment.theta),
                                 motion);
    action->insert(movement);
    auto frame = mrpt::obs::CSensoryFrame::Create();
    auto observation = mrpt::obs::CObservationBearingRange::Create();
    observation->minSensorDistance = 0.0f;
    observation->maxSensorDistance = 1000.0f;
    observation->fieldOfView_yaw = static_cast<float>(2.0 * kPi);
    observation->sensor_std_range = static_cast<float>(kRangeSigma);
    observation->sensor_std_yaw = static_cast<float>(kBearingSigma);
    for (const Sighting& sighting : step.sightings) {
      mrpt::obs::CObservationBearingRange::TMeasurement m;
      m.range = static_cast<float>(sighting.range);
      m.yaw = static_cast<float>(sighting.bearing);
      m.pitch = 0.0f;
      m.landmarkID = sighting.id;
      observation->sensedData.push_back(m);
    }
    frame->insert(observation);
    const auto start = Clock::now();
    slam.processActionObservation(action, frame);
    if (s > 0) timed += Clock::now() - start;
    if (s > 0) {
      mrpt::poses::CPosePDFGaussian pose;
      slam.getCurrentRobotPose(pose);
      const Pose2 world =
          stream.steps[0].truth.Compose({pose.mean.x(), pose.mean.y(), pose.mean.phi()});
      result.mean_position_error_m += (world.translation() - step.truth.translation()).norm();
    }
  }
  const double steps = static_cast<double>(stream.steps.size() - 1);
  result.ms_per_step = std::chrono::duration<double, std::milli>(timed).count() / steps;
  result.mean_position_error_m /= steps;
  mrpt::poses::CPosePDFGaussian pose;
  std::vector<mrpt::math::TPoint2D> positions;
  std::map<unsigned int, mrpt::maps::CLandmark::TLandmarkID> ids;
  mrpt::math::CVectorDouble state;
  mrpt::math::CMatrixDouble covariance;
  slam.getCurrentState(pose, positions, ids, state, covariance);
  double sum2 = 0.0;
  for (size_t k = 0; k < positions.size(); ++k) {
    const Eigen::Vector2d p =
        stream.steps[0].truth.TransformPoint(Eigen::Vector2d(positions[k].x, positions[k].y));
    sum2 += (p - stream.landmarks[ids.at(static_cast<unsigned int>(k))]).squaredNorm();
  }
  result.landmark_rmse_m = std::sqrt(sum2 / static_cast<double>(positions.size()));
  result.ran = true;
  return result;
}

std::vector<int> ParseSizes(const std::string& list) {
  std::vector<int> sizes;
  std::stringstream stream(list);
  for (std::string item; std::getline(stream, item, ',');) sizes.push_back(std::stoi(item));
  return sizes;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> sizes = {100, 200, 400, 800, 1000};
  int steps = 50, naive_max_n = 1000;
  std::string sizes_list = "100,200,400,800,1000";
  CLI::App app("RSP's EKF side by side with MRPT's range-bearing EKF SLAM.", "mrpt_compare_bench");
  app.add_option("--sizes", sizes_list, "comma-separated N")->capture_default_str();
  app.add_option("--steps", steps, "steps per size")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--naive-max-n", naive_max_n, "largest N MRPT's naive EKF runs")
      ->capture_default_str();
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  sizes = ParseSizes(sizes_list);
  std::printf("%6s %5s | %10s %10s %10s | %10s %10s %10s | %9s %9s\n", "N", "obs", "rsp_ms",
              "davison_ms", "naive_ms", "rsp_err_m", "dav_err_m", "naive_err", "x_davison",
              "x_naive");
  for (const int n : sizes) {
    const Stream stream = MakeStream(n, steps, 17);
    double observations = 0.0;
    for (size_t s = 1; s < stream.steps.size(); ++s)
      observations += stream.steps[s].sightings.size();
    observations /= static_cast<double>(steps);
    const Result rsp = RunRsp(stream);
    const Result davison = RunMrpt(stream, mrpt::bayes::kfEKFAlaDavison);
    const Result naive = n <= naive_max_n ? RunMrpt(stream, mrpt::bayes::kfEKFNaive) : Result{};
    std::printf(
        "%6d %5.1f | %10.3f %10.3f %10s | %10.4f %10.4f %10s | %9.1f %9s\n", n, observations,
        rsp.ms_per_step, davison.ms_per_step,
        naive.ran ? std::to_string(naive.ms_per_step).substr(0, 8).c_str() : "-",
        rsp.mean_position_error_m, davison.mean_position_error_m,
        naive.ran ? std::to_string(naive.mean_position_error_m).substr(0, 6).c_str() : "-",
        davison.ms_per_step / rsp.ms_per_step,
        naive.ran ? std::to_string(naive.ms_per_step / rsp.ms_per_step).substr(0, 6).c_str() : "-");
    std::printf(
        "%6s %5s   landmark rmse: rsp %.4f m, davison %.4f m%s\n", "", "", rsp.landmark_rmse_m,
        davison.landmark_rmse_m,
        naive.ran ? (", naive " + std::to_string(naive.landmark_rmse_m) + " m").c_str() : "");
    std::fflush(stdout);
  }
  return 0;
}
