#include "core/smoother/smoother_slam.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <boost/math/distributions/chi_squared.hpp>
#include <cassert>
#include <cstdio>
#include <iterator>
#include <string>

#include "core/common/angle.h"

namespace rsp::core {

namespace {

SolveScope FullScope(const SmootherOptions& options) {
  SolveScope scope;
  scope.max_iterations = options.full_iterations;
  scope.calibration_free = true;
  return scope;
}

double InverseOrZero(double sigma) { return sigma > 0.0 ? 1.0 / sigma : 0.0; }

// Covariances of a few 1e-12 keep an exactly known quantity invertible.
constexpr double kTiny = 1e-12;

}  // namespace

SmootherSlam::SmootherSlam(const PoseEstimate& initial,
                           std::shared_ptr<const MotionModel> motion_model,
                           const MotionNoiseOptions& noise, const ObservationModel& sensor,
                           const SmootherOptions& options, double grid_cell_m,
                           const CalibrationSetup& calibration)
    : SmootherSlam(std::vector<PoseEstimate>{initial}, std::move(motion_model), noise, sensor,
                   options, grid_cell_m, calibration) {
  StartChain(&robots_[0], 0);  // One robot's chain starts at its initial pose, as it always has.
}

SmootherSlam::SmootherSlam(const std::vector<PoseEstimate>& robots,
                           std::shared_ptr<const MotionModel> motion_model,
                           const MotionNoiseOptions& noise, const ObservationModel& sensor,
                           const SmootherOptions& options, double grid_cell_m,
                           const CalibrationSetup& calibration)
    : options_(options), calibration_(calibration), grid_(grid_cell_m) {
  assert(!robots.empty());
  const CalibrationOptions& c = calibration.options;
  if (c.odometry) {
    graph_.calibration_prior_weight << InverseOrZero(c.distance_scale_sigma),
        InverseOrZero(c.turn_scale_sigma), InverseOrZero(c.turn_bias_sigma);
  }
  if (c.range_bias) graph_.range_bias_prior_weight = InverseOrZero(c.range_bias_sigma);
  graph_.robots.clear();
  const std::shared_ptr<const ObservationModel> sensor_model = sensor.Clone();
  for (const PoseEstimate& initial : robots) {
    AppendRobot(initial, motion_model, noise, sensor_model);
  }
}

void SmootherSlam::AppendRobot(const PoseEstimate& initial,
                               std::shared_ptr<const MotionModel> motion_model,
                               const MotionNoiseOptions& noise,
                               std::shared_ptr<const ObservationModel> sensor) {
  RobotRun robot;
  robot.motion_model = std::move(motion_model);
  robot.noise = noise;
  robot.sensor = std::move(sensor);
  robot.initial = initial;
  robot.current = initial.pose;
  robot.keyframe_covariance = initial.covariance;
  robots_.push_back(robot);
  GraphRobot chain;
  chain.first_pose = -1;
  chain.first_pose_prior = initial.pose.vector();
  if (initial.covariance.diagonal().maxCoeff() > kTiny) {
    chain.first_pose_sqrt_information =
        SqrtInformation<3>(initial.covariance + kTiny * Eigen::Matrix3d::Identity());
  }
  graph_.robots.push_back(chain);
}

SmootherSlam::~SmootherSlam() {
  if (full_result_.valid()) full_result_.wait();
}

void SmootherSlam::SetRobotModels(int robot, std::shared_ptr<const MotionModel> motion_model,
                                  const MotionNoiseOptions& noise, const ObservationModel& sensor) {
  RobotRun& run = robots_[robot];
  run.motion_model = std::move(motion_model);
  run.noise = noise;
  run.sensor = sensor.Clone();
}

int SmootherSlam::AddRobot(const PoseEstimate& initial) {
  const RobotRun& first = robots_[0];  // Robot 0's models.
  AppendRobot(initial, first.motion_model, first.noise, first.sensor);
  return robot_count() - 1;
}

void SmootherSlam::StartChain(RobotRun* robot, int r) {
  const int k = static_cast<int>(graph_.poses.size());
  if (k > 0) {  // Into a chain's first pose: no odometry, a placeholder keeps the indices.
    OdometryFactor none;
    none.sqrt_information.setZero();
    graph_.odometry.push_back(none);
  }
  graph_.poses.push_back({robot->now(), robot->initial.pose.vector(), r, -1});
  graph_.sightings_of_pose.emplace_back();
  drift_.push_back(Eigen::Vector2d::Zero());
  graph_.robots[r].first_pose = k;
  robot->keyframe = k;
  robot->current = robot->initial.pose;
  robot->keyframe_covariance = robot->initial.covariance;
}

void SmootherSlam::SetTime(double time) {
  RobotRun& robot = active();
  if (!robot.time_known && robot.keyframe >= 0) {
    graph_.poses[graph_.robots[active_].first_pose].time = time - robot.elapsed;
  }
  robot.time_known = true;
  robot.time = time;
  StartActive();
}

void SmootherSlam::Predict(const Increment& increment, double dt) {
  StartActive();
  RobotRun& robot = active();
  Calibration c;
  c.set_odometry(graph_.robots[active_].odometry_calibration);
  Eigen::Matrix<double, 2, 3> G_c;
  const Increment calibrated = Calibrate(increment, dt, c, calibration_.turn_bias_per_second, &G_c);
  const MotionStep step = robot.motion_model->Apply(robot.run, calibrated);
  robot.run_covariance = step.J_pose * robot.run_covariance * step.J_pose.transpose() +
                         ProcessNoise(step, calibrated, dt, robot.noise);
  robot.run_J_c = step.J_pose * robot.run_J_c + step.J_increment * G_c;
  robot.run = step.pose;
  robot.run_moved = true;
  if (!robot.time_known) robot.elapsed += dt;
  if (robot.time_known) robot.time += dt;
  RefreshCurrent(&robot);
  // Summed steps fall a rounding short of the interval: 1e-9 s of slack.
  if (robot.now() - graph_.poses[newest()].time >= options_.keyframe_interval_s - 1e-9) {
    EnsureKeyframe();
  }
}

void SmootherSlam::RefreshCurrent(RobotRun* robot) {
  if (robot->keyframe >= 0) robot->current = Keyframe(robot->keyframe).Compose(robot->run);
}

void SmootherSlam::RefreshAll() {
  for (RobotRun& robot : robots_) RefreshCurrent(&robot);
}

Eigen::Matrix3d SmootherSlam::CurrentFromKeyframe(const RobotRun& robot) const {
  const double theta =
      robot.keyframe >= 0 ? graph_.poses[robot.keyframe].x.z() : robot.initial.pose.theta;
  const double c = std::cos(theta), s = std::sin(theta);
  Eigen::Matrix3d J = Eigen::Matrix3d::Identity();
  J(0, 2) = -s * robot.run.x - c * robot.run.y;
  J(1, 2) = c * robot.run.x - s * robot.run.y;
  return J;
}

GraphSensors SmootherSlam::Sensors() const {
  GraphSensors sensors;
  sensors.reserve(robots_.size());
  for (const RobotRun& robot : robots_) sensors.push_back(robot.sensor);
  return sensors;
}

PoseEstimate SmootherSlam::robot_pose(int r) const {
  const RobotRun& robot = robots_[r];
  if (robot.keyframe < 0) return robot.initial;
  const Eigen::Matrix3d J = CurrentFromKeyframe(robot);
  const double theta = graph_.poses[robot.keyframe].x.z();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  R.topLeftCorner<2, 2>() << std::cos(theta), -std::sin(theta), std::sin(theta), std::cos(theta);
  Eigen::Matrix3d covariance =
      J * robot.keyframe_covariance * J.transpose() + R * robot.run_covariance * R.transpose();
  return {robot.current, 0.5 * (covariance + covariance.transpose())};
}

void SmootherSlam::EnsureKeyframe() {
  StartActive();
  RobotRun& robot = active();
  if (!robot.run_moved) return;
  OdometryFactor factor;
  factor.delta = robot.run.vector();
  factor.J_c = robot.run_J_c;
  factor.c0 = graph_.robots[active_].odometry_calibration;
  factor.sqrt_information =
      SqrtInformation<3>(robot.run_covariance + kTiny * Eigen::Matrix3d::Identity());
  robot.keyframe_covariance = pose().covariance;
  const int previous = robot.keyframe;
  graph_.odometry.push_back(factor);
  graph_.poses.push_back({robot.now(), robot.current.vector(), active_, previous});
  graph_.sightings_of_pose.emplace_back();
  drift_.push_back(drift_[previous] +
                   Eigen::Vector2d(robot.run_covariance.topLeftCorner<2, 2>().trace(),
                                   robot.run_covariance(2, 2)));
  robot.keyframe = static_cast<int>(graph_.poses.size()) - 1;
  robot.run = Pose2();
  robot.run_covariance.setZero();
  robot.run_J_c.setZero();
  robot.run_moved = false;
}

Status SmootherSlam::Update(const std::vector<RangeBearing>& observations,
                            const std::vector<Match>& matches) {
  RSP_RETURN_IF_ERROR(
      CheckMatches(observations, matches, [&](int64_t id) { return slot_of_id_.count(id) != 0; }));
  if (matches.empty()) return Status::Ok();
  EnsureKeyframe();
  const int last = static_cast<int>(graph_.poses.size()) - 1;
  if (full_result_.valid() && last - full_started_at_ >= options_.merge_after_poses) MergeFull();
  const int n = newest();
  for (const Match& match : matches) {
    const RangeBearing& z = observations[match.observation];
    const int slot = slot_of_id_.at(match.landmark_id);
    LandmarkState& state = states_[slot];
    if (n - state.last_pose > options_.loop_closure_gap_poses) full_wanted_ = true;
    state.last_pose = n;
    ++state.sightings;
    graph_.AddSighting({n, slot, {z.range, z.bearing}, SqrtInformation<2>(z.covariance)});
  }
  SolveWindow();
  if (!full_result_.valid() &&
      (full_wanted_ || last - last_full_at_ >= options_.full_every_poses)) {
    LaunchFull();
  }
  return Status::Ok();
}

void SmootherSlam::SolveWindow() {
  const int n = newest();
  SolveScope scope;
  scope.first_free_pose =
      std::max(0, static_cast<int>(graph_.poses.size()) - options_.window_poses);
  scope.max_iterations = options_.window_iterations;
  scope.fixed_sightings_per_landmark = options_.window_fixed_sightings;
  scope.covariance = true;
  scope.covariance_pose = n;
  for (const RobotRun& robot : robots_) {  // The team's other robots: each newest keyframe.
    if (robot.keyframe >= scope.first_free_pose && robot.keyframe != n) {
      scope.other_poses.push_back(robot.keyframe);
    }
  }
  const SolveReport report = SolvePoseGraph(scope, options_, Sensors(), &graph_);
  if (report.covariance_ok) {
    active().keyframe_covariance = report.pose_covariance;
    for (const auto& [k, covariance] : report.other_pose_covariance) {
      robots_[graph_.poses[k].robot].keyframe_covariance = covariance;
    }
  }
  for (size_t k = 0; k < report.free_landmarks.size(); ++k) {
    const int slot = report.free_landmarks[k];
    const GraphLandmark& landmark = graph_.landmarks[slot];
    if (report.covariance_ok) {
      states_[slot].covariance = report.landmark_covariance[k];
      states_[slot].cross = report.cross_covariance[k];
      states_[slot].cross_pose = n;
    }
    grid_.Set(landmark.id, landmark.position);
    changes_.changed.push_back(landmark.id);
  }
  RefreshAll();
  ReviseFrom(scope.first_free_pose);
}

void SmootherSlam::ReviseFrom(int first_pose) {
  revised_from_ = std::min(revised_from_.value_or(first_pose), first_pose);
}

LandmarkPrediction SmootherSlam::PredictRobotObservation(int other) const {
  const RobotRun& observer = active();
  const PoseEstimate seen = robot_pose(other);
  Eigen::Matrix<double, 2, 3> H_r;
  Eigen::Matrix2d H_p;
  LandmarkPrediction prediction;
  prediction.landmark_id = 0;
  prediction.z_hat =
      observer.sensor->Predict(observer.current, seen.pose.translation(), &H_r, &H_p);
  prediction.z_hat.x() += graph_.robots[active_].range_bias;
  prediction.covariance = H_r * pose().covariance * H_r.transpose() +
                          H_p * seen.covariance.topLeftCorner<2, 2>() * H_p.transpose();
  return prediction;
}

Status SmootherSlam::ObserveRobot(int other, const RangeBearing& observation) {
  if (other < 0 || other >= robot_count() || other == active_) {
    return Status::InvalidArgument("robot " + std::to_string(active_) + " cannot sight robot " +
                                   std::to_string(other) + ": not another robot of the team");
  }
  StartActive();
  if (robots_[other].keyframe < 0) StartChain(&robots_[other], other);
  const RobotRun& observer = active();
  const RobotRun& seen = robots_[other];
  // The runs since the keyframes are held fixed in the factor: their variance is its noise's.
  Eigen::Matrix<double, 2, 3> H_r;
  Eigen::Matrix2d H_p;
  observer.sensor->Predict(observer.current, seen.current.translation(), &H_r, &H_p);
  const auto run_in_world = [&](const RobotRun& robot) {
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    R.topLeftCorner<2, 2>() =
        Eigen::Rotation2Dd(graph_.poses[robot.keyframe].x.z()).toRotationMatrix();
    return Eigen::Matrix3d(R * robot.run_covariance * R.transpose());
  };
  const Eigen::Matrix2d noise = observation.covariance +
                                H_r * run_in_world(observer) * H_r.transpose() +
                                H_p * run_in_world(seen).topLeftCorner<2, 2>() * H_p.transpose();
  graph_.robot_sightings.push_back({observer.keyframe,
                                    seen.keyframe,
                                    observer.run.vector(),
                                    seen.run.vector(),
                                    {observation.range, observation.bearing},
                                    SqrtInformation<2>(0.5 * (noise + noise.transpose()))});
  // Solved with the team's next scan (a solve per sighting doubled the cost): each window
  // solve moves every robot's keyframes in it and gives each robot's newest its marginal.
  return Status::Ok();
}

void SmootherSlam::LaunchFull() {
  full_input_ = std::make_shared<const PoseGraph>(graph_);
  full_started_at_ = static_cast<int>(graph_.poses.size()) - 1;
  last_full_at_ = full_started_at_;
  full_wanted_ = false;
  StartFull();
}

void SmootherSlam::StartFull() {
  full_result_ = std::async(std::launch::async,
                            [input = full_input_, options = options_, sensors = Sensors()] {
                              PoseGraph graph = *input;
                              SolvePoseGraph(FullScope(options), options, sensors, &graph);
                              return graph;
                            });
}

void SmootherSlam::MergeFull() {
  const PoseGraph result = full_result_.get();
  full_input_.reset();
  const int m = static_cast<int>(result.poses.size());
  // Keyframes added since the start follow their robot's newest optimized one rigidly.
  std::vector<Pose2> moved(robots_.size());
  for (int k = 0; k < m; ++k) {
    moved[result.poses[k].robot] =
        Pose2::FromVector(result.poses[k].x).Compose(Keyframe(k).Inverse());
  }
  for (int k = 0; k < static_cast<int>(graph_.poses.size()); ++k) {
    graph_.poses[k].x =
        k < m ? result.poses[k].x : moved[graph_.poses[k].robot].Compose(Keyframe(k)).vector();
  }
  for (size_t slot = 0; slot < graph_.landmarks.size(); ++slot) {
    GraphLandmark& landmark = graph_.landmarks[slot];
    if (slot < result.landmarks.size()) {
      landmark.position = result.landmarks[slot].position;
    } else if (!landmark.sightings.empty()) {  // With the robot that mapped it.
      const int robot = graph_.poses[graph_.sightings[landmark.sightings[0]].pose].robot;
      landmark.position = moved[robot].TransformPoint(landmark.position);
    }
  }
  for (size_t r = 0; r < result.robots.size(); ++r) {
    graph_.robots[r].odometry_calibration = result.robots[r].odometry_calibration;
    graph_.robots[r].range_bias = result.robots[r].range_bias;
  }
  ++full_optimizations_;
  AfterGlobalChange(0);
}

void SmootherSlam::AfterGlobalChange(int first_pose) {
  for (const GraphLandmark& landmark : graph_.landmarks) {
    if (!landmark.removed) grid_.Set(landmark.id, landmark.position);
  }
  changes_.all = true;
  RefreshAll();
  ReviseFrom(first_pose);
}

void SmootherSlam::Finish() {
  const int selected = active_;
  for (int r = 0; r < robot_count(); ++r) {  // Every robot's run since its newest keyframe.
    SelectRobot(r);
    if (newest() >= 0) EnsureKeyframe();
  }
  SelectRobot(selected);
  if (full_result_.valid()) MergeFull();
  SolvePoseGraph(FullScope(options_), options_, Sensors(), &graph_);
  last_full_at_ = static_cast<int>(graph_.poses.size()) - 1;
  full_wanted_ = false;
  ++full_optimizations_;
  AfterGlobalChange(0);
}

int64_t SmootherSlam::AddLandmark(const RangeBearing& observation) {
  EnsureKeyframe();
  const int n = newest();
  const RobotRun& robot = active();
  const Pose2 pose = Keyframe(n);
  Eigen::Matrix<double, 2, 3> J_robot;
  Eigen::Matrix2d J_z;
  const Eigen::Vector2d z(observation.range - graph_.robots[active_].range_bias,
                          observation.bearing);
  const int64_t id = next_id_++;
  const int slot = static_cast<int>(graph_.landmarks.size());
  GraphLandmark landmark;
  landmark.id = id;
  landmark.known_id = observation.known_id;
  landmark.position = robot.sensor->Invert(pose, z, &J_robot, &J_z);
  graph_.landmarks.push_back(landmark);
  LandmarkState state;
  state.covariance = J_robot * robot.keyframe_covariance * J_robot.transpose() +
                     J_z * observation.covariance * J_z.transpose();
  state.cross = robot.keyframe_covariance * J_robot.transpose();
  state.cross_pose = n;
  state.last_pose = n;
  state.sightings = 1;
  states_.push_back(state);
  graph_.AddSighting({n,
                      slot,
                      {observation.range, observation.bearing},
                      SqrtInformation<2>(observation.covariance)});
  slot_of_id_[id] = slot;
  if (observation.known_id != kNoKnownId) id_of_known_id_[observation.known_id] = id;
  grid_.Set(id, landmark.position);
  changes_.changed.push_back(id);
  return id;
}

void SmootherSlam::RemoveLandmark(int64_t landmark_id) {
  const auto it = slot_of_id_.find(landmark_id);
  if (it == slot_of_id_.end()) return;
  GraphLandmark& landmark = graph_.landmarks[it->second];
  landmark.removed = true;
  if (landmark.known_id != kNoKnownId) id_of_known_id_.erase(landmark.known_id);
  slot_of_id_.erase(it);
  grid_.Erase(landmark_id);
  changes_.removed.push_back(landmark_id);
}

Status SmootherSlam::MergeLandmarks(int64_t keep, int64_t drop) {
  const auto kept = slot_of_id_.find(keep), dropped = slot_of_id_.find(drop);
  if (keep == drop || kept == slot_of_id_.end() || dropped == slot_of_id_.end()) {
    return Status::InvalidArgument("cannot merge landmark " + std::to_string(drop) + " into " +
                                   std::to_string(keep) + ": both must be mapped, and distinct");
  }
  const int to = kept->second, from = dropped->second;
  const GraphSensors sensors = Sensors();
  PoseGraph merged = graph_;
  const std::vector<int> kept_sightings = merged.landmarks[to].sightings;
  const std::vector<int> dropped_sightings = merged.landmarks[from].sightings;
  RepointSightings(from, to, &merged);
  // Tried on a copy, fully optimized, against the same graph optimized without it.
  const double merged_cost =
      SolvePoseGraph(FullScope(options_), options_, sensors, &merged).final_cost;
  char why[200];
  for (const std::vector<int>* sightings : {&kept_sightings, &dropped_sightings}) {
    const auto [nis, bound] = RecentNis(merged, *sightings);
    if (nis > bound) {
      std::snprintf(why, sizeof why,
                    "landmark %lld merged into %lld would not fit the newest sightings of %lld: "
                    "NIS %.2f per degree of freedom, above its 99 %% bound %.2f",
                    static_cast<long long>(drop), static_cast<long long>(keep),
                    static_cast<long long>(sightings == &kept_sightings ? keep : drop), nis, bound);
      return Status::FailedPrecondition(why);
    }
  }
  PoseGraph apart = graph_;
  const double apart_cost =
      SolvePoseGraph(FullScope(options_), options_, sensors, &apart).final_cost;
  const double added_chi2 = 2.0 * (merged_cost - apart_cost);  // Ceres' cost is half of it.
  if (added_chi2 > options_.merge_max_added_chi2) {
    std::snprintf(why, sizeof why,
                  "landmark %lld merged into %lld would add %.1f to the graph's chi-square "
                  "(at most %.2f): two landmarks, not one",
                  static_cast<long long>(drop), static_cast<long long>(keep), added_chi2,
                  options_.merge_max_added_chi2);
    return Status::FailedPrecondition(why);
  }
  if (full_result_.valid()) {  // Its result predates the merge: the trial's replaces it.
    full_result_.wait();
    full_result_ = {};
    full_input_.reset();
  }
  graph_ = std::move(merged);
  LandmarkState& state = states_[to];
  const LandmarkState& other = states_[from];
  state.sightings += other.sightings;
  if (other.last_pose > state.last_pose) {
    state.last_pose = other.last_pose;
    state.covariance = other.covariance;  // The newer marginal, until the next solve.
    state.cross = other.cross;
    state.cross_pose = other.cross_pose;
  }
  RemoveLandmark(drop);
  last_full_at_ = static_cast<int>(graph_.poses.size()) - 1;
  ++full_optimizations_;
  AfterGlobalChange(0);
  return Status::Ok();
}

void SmootherSlam::RepointSightings(int from, int to, PoseGraph* graph) {
  std::vector<int>& into = graph->landmarks[to].sightings;
  std::vector<int>& moved = graph->landmarks[from].sightings;
  for (const int s : moved) graph->sightings[s].landmark = to;
  std::vector<int> merged;
  merged.reserve(into.size() + moved.size());
  std::merge(into.begin(), into.end(), moved.begin(), moved.end(), std::back_inserter(merged));
  into = std::move(merged);  // Factor indices grow with time: still in time order.
  moved.clear();
  graph->landmarks[from].removed = true;
}

std::pair<double, double> SmootherSlam::RecentNis(const PoseGraph& graph,
                                                  const std::vector<int>& sightings) const {
  const int count =
      std::min<int>(options_.merge_test_sightings, static_cast<int>(sightings.size()));
  if (count == 0) return {0.0, 0.0};
  const GraphSensors sensors = Sensors();
  double sum = 0.0;
  for (int k = 0; k < count; ++k) {
    sum += SightingChi2(graph, sensors, sightings[sightings.size() - 1 - k]);
  }
  const double dof = 2.0 * count;
  return {sum / dof, boost::math::quantile(boost::math::chi_squared(dof), 0.99) / dof};
}

std::vector<int64_t> SmootherSlam::LandmarksNearSensor(double radius) const {
  const RobotRun& robot = active();
  return grid_.Near(robot.current.TransformPoint(robot.sensor->robot_T_sensor().translation()),
                    radius);
}

std::optional<int64_t> SmootherSlam::FindByKnownId(int64_t known_id) const {
  const auto it = id_of_known_id_.find(known_id);
  if (it == id_of_known_id_.end()) return std::nullopt;
  return it->second;
}

LandmarkPrediction SmootherSlam::PredictObservation(int64_t landmark_id) const {
  const int slot = slot_of_id_.at(landmark_id);
  const LandmarkState& state = states_[slot];
  const RobotRun& robot = active();
  const Eigen::Vector2d& l = graph_.landmarks[slot].position;
  Eigen::Matrix<double, 2, 3> H_r;
  Eigen::Matrix2d H_l;
  LandmarkPrediction prediction;
  prediction.landmark_id = landmark_id;
  prediction.z_hat = robot.sensor->Predict(robot.current, l, &H_r, &H_l);
  prediction.z_hat.x() += graph_.robots[active_].range_bias;
  Eigen::Matrix2d P_ll = state.covariance;
  Eigen::Matrix<double, 3, 2> P_rl = Eigen::Matrix<double, 3, 2>::Zero();
  if (robot.keyframe >= 0 && state.cross_pose == robot.keyframe) {
    P_rl = CurrentFromKeyframe(robot) * state.cross;
  } else if (robot.keyframe >= 0) {
    // Outside the window: a share (drift_scale) of the odometry's variance since its last
    // sighting, position and heading (swept out to the landmark's distance). All of it would be
    // the drift of dead reckoning; landmarks seen on the way hold the pose far better, and a
    // gate that wide admits wrong matches that pull the graph apart (Victoria Park). In a team
    // the chains' sums differ: none below zero.
    const Eigen::Vector2d drift =
        (drift_[robot.keyframe] - drift_[state.last_pose]).cwiseMax(0.0) +
        Eigen::Vector2d(robot.run_covariance.topLeftCorner<2, 2>().trace(),
                        robot.run_covariance(2, 2));
    const double distance2 = (l - robot.current.translation()).squaredNorm();
    P_ll += options_.drift_scale * (0.5 * drift.x() + drift.y() * distance2) *
            Eigen::Matrix2d::Identity();
  }
  const Eigen::Matrix2d cross = H_r * P_rl * H_l.transpose();
  prediction.covariance = H_r * pose().covariance * H_r.transpose() + H_l * P_ll * H_l.transpose() +
                          cross + cross.transpose();
  return prediction;
}

std::vector<LandmarkEstimate> SmootherSlam::landmarks() const {
  std::vector<LandmarkEstimate> out;
  out.reserve(slot_of_id_.size());
  for (const GraphLandmark& landmark : graph_.landmarks) {  // Slots are in id order.
    if (!landmark.removed) out.push_back(*this->landmark(landmark.id));
  }
  return out;
}

std::optional<LandmarkEstimate> SmootherSlam::landmark(int64_t landmark_id) const {
  const auto it = slot_of_id_.find(landmark_id);
  if (it == slot_of_id_.end()) return std::nullopt;
  const GraphLandmark& landmark = graph_.landmarks[it->second];
  const LandmarkState& state = states_[it->second];
  return LandmarkEstimate{landmark.id,      landmark.known_id,          landmark.position,
                          state.covariance, LandmarkStatus::kConfirmed, state.sightings};
}

LandmarkChanges SmootherSlam::TakeLandmarkChanges() {
  LandmarkChanges changes;
  std::swap(changes, changes_);
  if (changes.all) {
    changes.changed.clear();
  } else {
    std::sort(changes.changed.begin(), changes.changed.end());
    changes.changed.erase(std::unique(changes.changed.begin(), changes.changed.end()),
                          changes.changed.end());
    // A landmark added and removed since the last call is only removed.
    changes.changed.erase(std::remove_if(changes.changed.begin(), changes.changed.end(),
                                         [&](int64_t id) { return slot_of_id_.count(id) == 0; }),
                          changes.changed.end());
  }
  return changes;
}

std::optional<TrajectoryRevision> SmootherSlam::TakeTrajectoryRevision() {
  if (!revised_from_) return std::nullopt;
  TrajectoryRevision revision;
  for (int k = *revised_from_; k < static_cast<int>(graph_.poses.size()); ++k) {
    const GraphPose& pose = graph_.poses[k];
    revision.poses.push_back({PoseKey{pose.robot, pose.time}, Keyframe(k)});
  }
  // A team's chains interleave in time order; a robot's first keyframe, stamped when its input
  // began, may sit behind others': the revision is in time order.
  std::stable_sort(revision.poses.begin(), revision.poses.end(),
                   [](const auto& a, const auto& b) { return a.first.time < b.first.time; });
  revision.from_time = revision.poses.empty() ? 0.0 : revision.poses.front().first.time;
  revised_from_.reset();
  return revision;
}

std::optional<CalibrationEstimate> SmootherSlam::calibration() const {
  if (!calibration_.options.any()) return std::nullopt;
  CalibrationEstimate estimate;  // The smoother computes no marginal for it: sigma stays 0.
  estimate.mean.set_odometry(graph_.robots[active_].odometry_calibration);
  estimate.mean.range_bias = graph_.robots[active_].range_bias;
  return estimate;
}

bool SmootherSlam::InflatePoseCovariance(const Eigen::Matrix3d& added) {
  // The run since the newest keyframe is less certain: its odometry factor weighs less.
  active().run_covariance += 0.5 * (added + added.transpose());
  return true;
}

size_t SmootherSlam::memory_bytes() const {
  size_t bytes = graph_.poses.capacity() * sizeof(GraphPose) +
                 graph_.odometry.capacity() * sizeof(OdometryFactor) +
                 graph_.sightings.capacity() * (sizeof(SightingFactor) + 2 * sizeof(int)) +
                 graph_.robot_sightings.capacity() * sizeof(RobotSightingFactor) +
                 graph_.sightings_of_pose.capacity() * sizeof(std::vector<int>) +
                 graph_.landmarks.capacity() * sizeof(GraphLandmark) +
                 states_.capacity() * sizeof(LandmarkState) +
                 drift_.capacity() * sizeof(Eigen::Vector2d) + slot_of_id_.size() * 48;
  if (full_input_) bytes *= 2;  // The background optimization's copy.
  return bytes;
}

bool SmootherSlam::SaveState(StateWriter* out) const {
  graph_.Save(out);
  for (const LandmarkState& state : states_) {
    out->PutMatrix(state.covariance);
    out->PutMatrix(state.cross);
    out->Put(state.cross_pose);
    out->Put(state.last_pose);
    out->Put(state.sightings);
  }
  for (const Eigen::Vector2d& drift : drift_) out->PutMatrix(drift);
  out->Put(next_id_);
  out->Put<uint64_t>(robots_.size());
  for (const RobotRun& robot : robots_) {
    out->Put(robot.keyframe);
    out->Put(robot.run);
    out->PutMatrix(robot.run_covariance);
    out->PutMatrix(robot.run_J_c);
    out->Put<uint8_t>(robot.run_moved);
    out->PutMatrix(robot.keyframe_covariance);
    out->Put(robot.time);
    out->Put(robot.elapsed);
    out->Put<uint8_t>(robot.time_known);
  }
  out->Put(active_);
  SaveChanges(changes_, out);
  out->PutOptional(revised_from_);
  out->Put<uint8_t>(full_input_ != nullptr);
  if (full_input_) {
    full_input_->Save(out);
    out->Put(full_started_at_);
  }
  out->Put<uint8_t>(full_wanted_);
  out->Put(last_full_at_);
  out->Put(full_optimizations_);
  return true;
}

Status SmootherSlam::LoadState(StateReader* in) {
  if (full_result_.valid()) full_result_.wait();
  full_result_ = {};
  full_input_.reset();
  uint8_t running = 0, wanted = 0;
  if (!graph_.Load(in) || graph_.robots.size() != robots_.size()) {
    return in->Error("smoother graph");
  }
  states_.assign(graph_.landmarks.size(), LandmarkState());
  for (LandmarkState& state : states_) {
    if (!in->GetMatrix(&state.covariance) || !in->GetMatrix(&state.cross) ||
        !in->Get(&state.cross_pose) || !in->Get(&state.last_pose) || !in->Get(&state.sightings)) {
      return in->Error("smoother landmarks");
    }
  }
  drift_.assign(graph_.poses.size(), Eigen::Vector2d::Zero());
  for (Eigen::Vector2d& drift : drift_) {
    if (!in->GetMatrix(&drift)) return in->Error("smoother drift");
  }
  if (!in->Get(&next_id_)) return in->Error("smoother run");
  const auto get_run = [&](RobotRun* robot) {
    uint8_t run_moved = 0, time_known = 0;
    if (!in->Get(&robot->run) || !in->GetMatrix(&robot->run_covariance) ||
        !in->GetMatrix(&robot->run_J_c) || !in->Get(&run_moved) ||
        !in->GetMatrix(&robot->keyframe_covariance) || !in->Get(&robot->time) ||
        !in->Get(&robot->elapsed) || !in->Get(&time_known)) {
      return false;
    }
    robot->run_moved = run_moved;
    robot->time_known = time_known;
    return true;
  };
  const int keyframes = static_cast<int>(graph_.poses.size());
  if (in->layout() >= 8) {
    uint64_t count = 0;
    if (!in->Get(&count) || count != robots_.size()) return in->Error("smoother robots");
    for (size_t r = 0; r < robots_.size(); ++r) {
      RobotRun& robot = robots_[r];
      if (!in->Get(&robot.keyframe) || !get_run(&robot) || robot.keyframe < -1 ||
          robot.keyframe >= keyframes ||
          (robot.keyframe >= 0 && graph_.poses[robot.keyframe].robot != static_cast<int>(r))) {
        return in->Error("smoother robots");
      }
    }
    if (!in->Get(&active_) || active_ < 0 || active_ >= robot_count()) {
      return in->Error("smoother robots");
    }
  } else {  // One robot, its newest keyframe the last.
    robots_[0].keyframe = keyframes - 1;
    if (!get_run(&robots_[0])) return in->Error("smoother run");
    active_ = 0;
  }
  if (!LoadChanges(in, &changes_) || !in->GetOptional(&revised_from_) || !in->Get(&running)) {
    return in->Error("smoother run");
  }
  if (graph_.poses.empty() ||
      (revised_from_ && (*revised_from_ < 0 || *revised_from_ >= keyframes))) {
    return in->Error("smoother graph");
  }
  for (const LandmarkState& state : states_) {  // Indices into the keyframes.
    if (state.last_pose < 0 || state.last_pose >= keyframes || state.cross_pose < -1 ||
        state.cross_pose >= keyframes) {
      return in->Error("smoother landmarks");
    }
  }
  if (running) {
    PoseGraph input;
    if (!input.Load(in) || !in->Get(&full_started_at_) || input.robots.size() > robots_.size()) {
      return in->Error("smoother optimization");
    }
    full_input_ = std::make_shared<const PoseGraph>(std::move(input));
  }
  if (!in->Get(&wanted) || !in->Get(&last_full_at_) || !in->Get(&full_optimizations_)) {
    return in->Error("smoother schedule");
  }
  full_wanted_ = wanted;
  slot_of_id_.clear();
  id_of_known_id_.clear();
  grid_ = LandmarkGrid(grid_.cell_size());
  for (size_t slot = 0; slot < graph_.landmarks.size(); ++slot) {
    const GraphLandmark& landmark = graph_.landmarks[slot];
    if (landmark.id <= 0 || landmark.id >= next_id_) return in->Error("smoother landmark ids");
    if (landmark.removed) continue;
    if (!slot_of_id_.emplace(landmark.id, static_cast<int>(slot)).second) {
      return in->Error("smoother landmark ids");
    }
    if (landmark.known_id != kNoKnownId) id_of_known_id_[landmark.known_id] = landmark.id;
    grid_.Set(landmark.id, landmark.position);
  }
  // Rerun from the same input: the same result as the saved one would have given.
  if (full_input_) StartFull();
  for (RobotRun& robot : robots_) {
    if (robot.keyframe < 0) robot.current = robot.initial.pose;
    RefreshCurrent(&robot);
  }
  return Status::Ok();
}

}  // namespace rsp::core
