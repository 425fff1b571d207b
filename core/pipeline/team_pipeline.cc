#include "core/pipeline/team_pipeline.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_map>
#include <utility>

#include "core/common/rigid_fit.h"
#include "core/filter/team_member.h"
#include "core/map/constellation.h"
#include "core/observation/range_bearing_model.h"
#include "core/pipeline/pipeline_stages.h"
#include "core/smoother/smoother_slam.h"

namespace rsp::core {
namespace {

constexpr char kSmootherKnownStarts[] =
    "a smoother team needs every robot's start (a robot of unknown start is merged by the EKF "
    "only)";

// A merge's sigmas from the merged pose's covariance: the larger position axis, the heading.
void SetSigmas(const Eigen::Matrix3d& covariance, TeamMerge* merge) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> position(covariance.topLeftCorner<2, 2>());
  merge->sigma_m = std::sqrt(std::max(0.0, position.eigenvalues()(1)));
  merge->sigma_rad = std::sqrt(std::max(0.0, covariance(2, 2)));
}

// The pose q = (x, y, phi) that puts the points (robot frame, covariance C_k) on their
// landmarks (L_k, covariance S_k): Gauss-Newton on sum e^T W e, e = L - (q_xy + R(phi) p),
// W = (S + R C R^T)^-1, from `start`; the covariance is the inverse of the normal matrix.
PoseEstimate WeightedPoseFit(const std::vector<Eigen::Vector2d>& points,
                             const std::vector<Eigen::Matrix2d>& point_covariances,
                             const std::vector<Eigen::Vector2d>& landmarks,
                             const std::vector<Eigen::Matrix2d>& landmark_covariances,
                             const Pose2& start) {
  Eigen::Vector3d q = start.vector();
  Eigen::Matrix3d normal = Eigen::Matrix3d::Identity();
  for (int iteration = 0; iteration < 10; ++iteration) {
    const Eigen::Matrix2d R = Eigen::Rotation2Dd(q(2)).toRotationMatrix();
    const Eigen::Matrix2d dR = Eigen::Rotation2Dd(q(2) + kPi / 2).toRotationMatrix();
    normal.setZero();
    Eigen::Vector3d gradient = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < points.size(); ++k) {
      const Eigen::Vector2d e = landmarks[k] - q.head<2>() - R * points[k];
      Eigen::Matrix<double, 2, 3> J;
      J << Eigen::Matrix2d::Identity(), dR * points[k];
      const Eigen::Matrix2d W =
          (landmark_covariances[k] + R * point_covariances[k] * R.transpose()).inverse();
      normal += J.transpose() * W * J;
      gradient += J.transpose() * W * e;
    }
    const Eigen::Vector3d step = normal.ldlt().solve(gradient);
    q += step;
    q(2) = WrapAngle(q(2));
    if (step.head<2>().norm() < 1e-6 && std::abs(step(2)) < 1e-7) break;
  }
  return {Pose2::FromVector(q), normal.inverse()};
}

// Team robot r's part, as created or joining: its models in the shared filter, the noise of
// its sightings of others (its own sensor's unless the team sets one), and its pipeline: alone in
// a frame of its own while its start is unknown, else a view of the shared filter.
Status MakeTeamRobot(const PipelineOptions& mine, const TeamOptions& team,
                     const PoseEstimate& start, bool merged, int r,
                     const std::shared_ptr<TeamFilter>& shared,
                     std::unique_ptr<SlamPipeline>* pipeline, Eigen::Matrix2d* sighting_noise) {
  shared->SetRobotModels(r, MakeMotionModel(mine.motion), mine.motion.noise,
                         RangeBearingModel(mine.laser.robot_T_sensor));
  *sighting_noise = team.sighting_noise.value_or(mine.observation_noise).Covariance(mine.laser);
  if (!merged) return SlamPipeline::Create(mine, start, pipeline);
  PipelineStages stages = MakePipelineStages(mine, start);
  stages.filter = std::make_unique<TeamMember>(shared, r);
  *pipeline = std::make_unique<SlamPipeline>(mine, std::move(stages));
  return Status::Ok();
}

}  // namespace

Status TeamPipeline::Create(const PipelineOptions& options, const std::vector<PoseEstimate>& robots,
                            std::unique_ptr<TeamPipeline>* team, const TeamOptions& team_options) {
  ValidPipelineOptions valid;
  RSP_RETURN_IF_ERROR(ValidPipelineOptions::Make(options, &valid));
  if (team_options.sighting_noise) {
    if (const Status status = team_options.sighting_noise->Validate(); !status.ok()) {
      return Status::InvalidArgument("robot sighting noise: " + status.message());
    }
  }
  const bool smoother = options.algorithm == Algorithm::kSmoother;
  if (options.algorithm != Algorithm::kEkf && !smoother) {
    return Status::InvalidArgument(
        "several robots share one map with the EKF or the smoother only (MPF and FastSLAM 2.0 "
        "estimate one robot)");
  }
  if (smoother && !team_options.unknown_starts.empty()) {
    return Status::InvalidArgument(kSmootherKnownStarts);
  }
  if (options.ekf.compressed.enabled && !smoother) {
    return Status::InvalidArgument(
        "ekf.compressed estimates one robot: a team's EKF is the full one (leave "
        "ekf.compressed.enabled off)");
  }
  if (robots.empty() || robots.size() > static_cast<size_t>(kMaxRobots)) {
    return Status::InvalidArgument("a team has 1 to " + std::to_string(kMaxRobots) +
                                   " robots, got " + std::to_string(robots.size()));
  }
  for (size_t r = 0; r < robots.size(); ++r) {
    if (const Status status = ValidateInitialPose(robots[r]); !status.ok()) {
      return Status::InvalidArgument("robot " + std::to_string(r) + ": " + status.message());
    }
  }
  std::vector<bool> merged(robots.size(), true);
  for (const int r : team_options.unknown_starts) {
    if (r <= 0 || r >= static_cast<int>(robots.size())) {
      return Status::InvalidArgument("unknown starts name robots 1 to " +
                                     std::to_string(robots.size() - 1) + ", got " +
                                     std::to_string(r) + " (robot 0's start is the team's frame)");
    }
    merged[r] = false;
  }
  const TeamOptions& t = team_options;
  const auto positive = [](double v) { return v > 0.0 && std::isfinite(v); };
  if (t.merge_min_landmarks < 2 || t.merge_margin_landmarks < 1 || t.merge_min_links < 0 ||
      t.merge_min_links > kMaxMergeLinks || !positive(t.merge_prior_sigma_m) ||
      !positive(t.merge_prior_sigma_rad) || !positive(t.merge_max_sigma_m) ||
      !positive(t.merge_max_sigma_rad) || !positive(t.merge_link_window_s) ||
      !(t.merge_min_spread_m >= 0.0) || !(t.min_relative_motion_m >= 0.0) ||
      !(t.max_heading_sigma_rad >= 0.0) || t.max_robots < 0 || t.max_robots > kMaxRobots ||
      (t.max_robots > 0 && t.max_robots < static_cast<int>(robots.size()))) {
    return Status::InvalidArgument(
        "team options: a merge needs at least 2 landmarks, a margin of at least 1, 0 to " +
        std::to_string(kMaxMergeLinks) +
        " links, positive sigmas and window, no negative distance or bound, and room for its "
        "robots (max_robots 0, or " +
        std::to_string(robots.size()) + " to " + std::to_string(kMaxRobots) + ")");
  }
  // Each robot's own options (its laser and mounting, motion noise, extraction, association and
  // maintenance), or the team's.
  std::vector<ValidPipelineOptions> own(robots.size(), valid);
  if (!t.robot_options.empty()) {
    if (t.robot_options.size() != robots.size()) {
      return Status::InvalidArgument("team options: robot options for " +
                                     std::to_string(t.robot_options.size()) + " of " +
                                     std::to_string(robots.size()) + " robots (none, or each)");
    }
    for (size_t r = 0; r < robots.size(); ++r) {
      if (const Status status = ValidPipelineOptions::Make(t.robot_options[r], &own[r]);
          !status.ok()) {
        return Status::InvalidArgument("robot " + std::to_string(r) + ": " + status.message());
      }
      // One calibration setup for the team: its turn bias has one unit.
      if (own[r]->algorithm != options.algorithm || own[r]->motion.type != options.motion.type) {
        return Status::InvalidArgument("robot " + std::to_string(r) +
                                       ": a team's robots run the team's algorithm with its "
                                       "motion model type (their noise and laser may differ)");
      }
    }
  }
  const CalibrationSetup calibration{options.calibration, TurnBiasPerSecond(options.motion.type)};
  const RangeBearingModel sensor(options.laser.robot_T_sensor);
  std::shared_ptr<TeamFilter> shared;
  if (smoother) {
    shared = std::make_shared<SmootherSlam>(robots, MakeMotionModel(options.motion),
                                            options.motion.noise, sensor, options.smoother,
                                            GridCellSize(options.laser), calibration);
  } else {
    shared = std::make_shared<EkfSlam>(robots, MakeMotionModel(options.motion),
                                       options.motion.noise, sensor, calibration, options.ekf);
  }
  std::vector<std::unique_ptr<SlamPipeline>> pipelines(robots.size());
  std::vector<Eigen::Matrix2d> sighting_noise(robots.size());
  for (size_t r = 0; r < robots.size(); ++r) {
    RSP_RETURN_IF_ERROR(MakeTeamRobot(*own[r], t, robots[r], merged[r], static_cast<int>(r), shared,
                                      &pipelines[r], &sighting_noise[r]));
  }
  TeamOptions kept = team_options;
  if (kept.max_robots == 0) kept.max_robots = static_cast<int>(robots.size());
  team->reset(new TeamPipeline(*valid, kept, std::move(sighting_noise), std::move(shared),
                               std::move(pipelines), std::move(merged)));
  return Status::Ok();
}

TeamPipeline::TeamPipeline(const PipelineOptions& options, const TeamOptions& team_options,
                           std::vector<Eigen::Matrix2d> sighting_noise,
                           std::shared_ptr<TeamFilter> shared,
                           std::vector<std::unique_ptr<SlamPipeline>> robots,
                           std::vector<bool> merged)
    : options_(options),
      team_options_(team_options),
      sighting_noise_(std::move(sighting_noise)),
      shared_(std::move(shared)),
      ekf_(dynamic_cast<EkfSlam*>(shared_.get())),
      robots_(std::move(robots)),
      merged_(std::move(merged)),
      searched_corrections_(robots_.size(), -1),
      links_(robots_.size()),
      random_(options.particles.seed + 2) {}

Status TeamPipeline::AddRobot(const PoseEstimate& start, bool unknown_start, int* robot) {
  if (robot_count() >= team_options_.max_robots) {
    return Status::ResourceExhausted(
        "the team was made for " + std::to_string(team_options_.max_robots) +
        " robot(s) at most (TeamConfig.max_robots; unset: the robots named at its creation), and "
        "has them");
  }
  if (unknown_start && !ekf_) return Status::InvalidArgument(kSmootherKnownStarts);
  // Past these checks nothing fails (the team's options are valid): a refusal changes nothing.
  RSP_RETURN_IF_ERROR(ValidateInitialPose(start));
  const int r = shared_->AddRobot(start);
  std::unique_ptr<SlamPipeline> pipeline;
  Eigen::Matrix2d sighting_noise;
  RSP_RETURN_IF_ERROR(MakeTeamRobot(options_, team_options_, start, !unknown_start, r, shared_,
                                    &pipeline, &sighting_noise));
  robots_.push_back(std::move(pipeline));
  sighting_noise_.push_back(sighting_noise);
  merged_.push_back(!unknown_start);
  if (unknown_start) team_options_.unknown_starts.push_back(r);
  searched_corrections_.push_back(-1);
  links_.emplace_back();
  *robot = r;
  return Status::Ok();
}

Status TeamPipeline::CheckRobot(int r) const {
  if (r >= 0 && r < robot_count()) return Status::Ok();
  return Status::InvalidArgument("robot " + std::to_string(r) + ": the team has robots 0 to " +
                                 std::to_string(robot_count() - 1));
}

Status TeamPipeline::AddOdometry(int r, const OdometryPose& odometry) {
  RSP_RETURN_IF_ERROR(CheckRobot(r));
  return robots_[r]->AddOdometry(odometry);
}

Status TeamPipeline::AddControl(int r, const ControlInput& control) {
  RSP_RETURN_IF_ERROR(CheckRobot(r));
  return robots_[r]->AddControl(control);
}

Status TeamPipeline::AddScan(int r, const LaserScan& scan) {
  RSP_RETURN_IF_ERROR(CheckRobot(r));
  return AfterInput(r, robots_[r]->AddScan(scan));
}

Status TeamPipeline::AddObservations(int r, const ObservationSet& observations) {
  RSP_RETURN_IF_ERROR(CheckRobot(r));
  return AfterInput(r, robots_[r]->AddObservations(observations));
}

Status TeamPipeline::AfterInput(int r, Status status) {
  if (!merged_[r] && robots_[r]->counts().corrections != searched_corrections_[r]) {
    searched_corrections_[r] = robots_[r]->counts().corrections;
    TryMerge(r);
  }
  return status;
}

bool TeamPipeline::FindOwnMap(const std::vector<LandmarkEstimate>& points, Pose2* team_T_points,
                              std::vector<std::pair<int64_t, int64_t>>* pairs,
                              std::string* evidence) {
  const std::vector<LandmarkEstimate> team = shared_->landmarks();
  std::unordered_map<int64_t, const LandmarkEstimate*> team_by_id;
  for (const LandmarkEstimate& l : team) team_by_id[l.id] = &l;
  std::vector<Eigen::Vector2d> from, to;
  const bool identities = std::any_of(points.begin(), points.end(), [](const LandmarkEstimate& l) {
    return l.known_id != kNoKnownId;
  });
  if (identities) {  // The same landmark by the same identity.
    for (const LandmarkEstimate& l : points) {
      const std::optional<int64_t> id = shared_->FindByKnownId(l.known_id);
      if (l.known_id == kNoKnownId || !id) continue;
      pairs->emplace_back(l.id, *id);
      from.push_back(l.position);
      to.push_back(team_by_id.at(*id)->position);
    }
    if (static_cast<int>(pairs->size()) < team_options_.merge_min_landmarks) return false;
    *team_T_points = FitRigid2d(from, to);
    *evidence = std::to_string(pairs->size()) + " landmarks by identity";
  } else {  // The own map's constellation in the team's, by pairwise distances.
    if (static_cast<int>(points.size()) < team_options_.merge_min_landmarks) return false;
    std::vector<Eigen::Vector2d> xy, positions;
    for (const LandmarkEstimate& l : points) xy.push_back(l.position);
    for (const LandmarkEstimate& l : team) positions.push_back(l.position);
    // The gates follow the maps' own precision (three times the median sigma of a point and a
    // landmark, at most the relocalizer's 0.5 m): a gate much wider than the maps' error lets
    // a turned copy of the right transform hold as many landmarks, and any match look ambiguous.
    std::vector<double> sigmas;
    for (const LandmarkEstimate& l : points) sigmas.push_back(std::sqrt(l.covariance.trace()));
    for (const LandmarkEstimate& l : team) sigmas.push_back(std::sqrt(l.covariance.trace()));
    std::nth_element(sigmas.begin(), sigmas.begin() + sigmas.size() / 2, sigmas.end());
    ConstellationOptions constellation;
    constellation.inlier_gate_m = std::clamp(3.0 * sigmas[sigmas.size() / 2], 0.05, 0.5);
    constellation.pair_tolerance_m = constellation.inlier_gate_m;
    // Distinct: a turn that moves the farthest point by two gates (about the points' centre).
    Eigen::Vector2d centre = Eigen::Vector2d::Zero();
    for (const Eigen::Vector2d& p : xy) centre += p / static_cast<double>(xy.size());
    double extent = 0.0;
    for (const Eigen::Vector2d& p : xy) extent = std::max(extent, (p - centre).norm());
    constellation.distinct_rotation_rad =
        std::min(0.1, 2.0 * constellation.inlier_gate_m / std::max(extent, 1e-3));
    constexpr int kMaxPairs = 20000;
    const ConstellationIndex index(positions, constellation.inlier_gate_m,
                                   2.0 * options_.laser.max_range_m, kMaxPairs);
    const ConstellationMatch match = index.Match(xy, constellation, &random_);
    if (match.best.landmarks < team_options_.merge_min_landmarks) return false;
    // Ambiguous: another transform holds half as many landmarks, or nearly as many.
    if (match.best.landmarks < 2 * match.runner_up.landmarks ||
        match.best.landmarks - match.runner_up.landmarks < team_options_.merge_margin_landmarks) {
      ++counts_.merges_refused;
      last_refusal_ = "ambiguous: " + std::to_string(match.best.landmarks) +
                      " landmarks fit one transform, " + std::to_string(match.runner_up.landmarks) +
                      " another";
      return false;
    }
    *team_T_points = index.Refine(xy, match.best, constellation.inlier_gate_m);
    std::vector<std::pair<int, int>> inliers;
    index.Score(xy, *team_T_points, constellation.inlier_gate_m, &inliers);
    for (const auto& [point, landmark] : inliers) {
      pairs->emplace_back(points[point].id, team[landmark].id);
      from.push_back(points[point].position);
      to.push_back(team[landmark].position);
    }
    *evidence = std::to_string(pairs->size()) + " landmarks by constellation (the next best " +
                "transform " + std::to_string(match.runner_up.landmarks) + ")";
  }
  return true;
}

bool TeamPipeline::CheckMerge(const std::vector<LandmarkEstimate>& points,
                              const std::vector<std::pair<int64_t, int64_t>>& pairs,
                              const Pose2& team_T_points, const std::string& evidence) {
  std::unordered_map<int64_t, const LandmarkEstimate*> point_by_id;
  for (const LandmarkEstimate& l : points) point_by_id[l.id] = &l;
  const Eigen::Matrix2d R = Eigen::Rotation2Dd(team_T_points.theta).toRotationMatrix();
  std::vector<Eigen::Vector2d> matched;
  for (const auto& [point_id, team_id] : pairs) {
    const LandmarkEstimate& point = *point_by_id.at(point_id);
    const LandmarkEstimate team = *shared_->landmark(team_id);
    const Eigen::Vector2d e = team_T_points.TransformPoint(point.position) - team.position;
    const Eigen::Matrix2d S = team.covariance + R * point.covariance * R.transpose();
    if (e.dot(S.ldlt().solve(e)) > options_.association.gate_chi2) {
      ++counts_.merges_refused;
      last_refusal_ = evidence + ", but one sits " + std::to_string(e.norm()) +
                      " m off its match after the fit (outside the gate)";
      return false;
    }
    matched.push_back(team.position);
  }
  double spread = 0.0;  // What fixes the rotation.
  for (size_t k = 0; k < matched.size(); ++k) {
    for (size_t j = 0; j < k; ++j) spread = std::max(spread, (matched[k] - matched[j]).norm());
  }
  if (spread < team_options_.merge_min_spread_m) {
    ++counts_.merges_refused;
    last_refusal_ = evidence + ", but within " + std::to_string(spread) + " m of each other";
    return false;
  }
  return true;
}

PoseEstimate TeamPipeline::WeightedFit(const std::vector<LandmarkEstimate>& points,
                                       const std::vector<std::pair<int64_t, int64_t>>& pairs,
                                       const Pose2& start) const {
  std::vector<Eigen::Vector2d> from, to;
  std::vector<Eigen::Matrix2d> from_covariance, to_covariance;
  for (const auto& [point_id, team_id] : pairs) {
    const int64_t id = point_id;  // A structured binding cannot be captured (C++17).
    const auto it = std::find_if(points.begin(), points.end(),
                                 [id](const LandmarkEstimate& l) { return l.id == id; });
    const LandmarkEstimate team = *shared_->landmark(team_id);
    from.push_back(it->position);
    from_covariance.push_back(it->covariance);
    to.push_back(team.position);
    to_covariance.push_back(team.covariance);
  }
  return WeightedPoseFit(from, from_covariance, to, to_covariance, start);
}

void TeamPipeline::TryMerge(int r) {
  ++counts_.merge_searches;
  const auto* own = dynamic_cast<const EkfSlam*>(&robots_[r]->filter());
  if (team_options_.merge_own_map) {
    JoinOwnMap(r, *own);
    return;
  }
  // The robot's landmarks as it sees them now, in its own robot frame: rel = R^T (l - p), with
  // their covariance relative to the robot (J P J^T), small for what it saw lately, large for
  // what its drift has moved since: the fit weights them so, and so trusts what is near.
  const Eigen::VectorXd x = own->state();
  const Eigen::MatrixXd P = own->covariance();
  const Pose2 pose = Pose2::FromVector(x.head<3>());
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  Eigen::Matrix2d Rt;
  Rt << c, s, -s, c;
  Eigen::Matrix2d dRt;
  dRt << -s, c, -c, -s;
  std::vector<LandmarkEstimate> relative = own->landmarks();
  for (size_t k = 0; k < relative.size(); ++k) {
    const int i = EkfSlam::kRobot + 2 * static_cast<int>(k);
    const Eigen::Vector2d d = x.segment<2>(i) - x.head<2>();
    Eigen::Matrix<double, 2, 5> J;  // Over (x, y, theta, l_x, l_y).
    J << -Rt, dRt * d, Rt;
    Eigen::Matrix<double, 5, 5> P_sub;
    const int index[5] = {0, 1, 2, i, i + 1};
    for (int a = 0; a < 5; ++a) {
      for (int b = 0; b < 5; ++b) P_sub(a, b) = P(index[a], index[b]);
    }
    relative[k].position = Rt * d;
    relative[k].covariance = J * P_sub * J.transpose();
  }
  Pose2 team_T_robot;
  std::vector<std::pair<int64_t, int64_t>> pairs;  // (own id, team id).
  std::string evidence;
  if (!FindOwnMap(relative, &team_T_robot, &pairs, &evidence)) return;
  const PoseEstimate fitted = WeightedFit(relative, pairs, team_T_robot);
  const double max_var_m = team_options_.merge_max_sigma_m * team_options_.merge_max_sigma_m;
  const double max_var_rad = team_options_.merge_max_sigma_rad * team_options_.merge_max_sigma_rad;
  if (fitted.covariance(0, 0) > max_var_m || fitted.covariance(1, 1) > max_var_m ||
      fitted.covariance(2, 2) > max_var_rad) {
    ++counts_.merges_too_uncertain;
    return;
  }
  if (!CheckMerge(relative, pairs, fitted.pose, evidence)) return;
  double rms = 0.0;
  for (const auto& [own_id, team_id] : pairs) {
    const int64_t id = own_id;  // A structured binding cannot be captured (C++17).
    const auto it = std::find_if(relative.begin(), relative.end(),
                                 [id](const LandmarkEstimate& l) { return l.id == id; });
    rms += (fitted.pose.TransformPoint(it->position) - shared_->landmark(team_id)->position)
               .squaredNorm() /
           static_cast<double>(pairs.size());
  }
  Join(r, fitted, evidence, static_cast<int>(pairs.size()), std::sqrt(rms),
       static_cast<int>(relative.size() - pairs.size()));
}

void TeamPipeline::Join(int r, const PoseEstimate& fitted, const std::string& evidence,
                        int landmarks, double rms_m, int landmarks_left) {
  const auto* own = dynamic_cast<const EkfSlam*>(&robots_[r]->filter());
  const Pose2 own_pose = own->pose().pose;
  if (!ekf_->JoinRobot(r, fitted, *own).ok()) return;
  robots_[r]->ReplaceFilter(std::make_unique<TeamMember>(shared_, r));
  merged_[r] = true;
  links_[r].clear();
  merges_.push_back({r, robots_[r]->time(), evidence, fitted.pose.Compose(own_pose.Inverse()),
                     fitted.pose, landmarks, rms_m, landmarks_left});
  SetSigmas(robots_[r]->pose().covariance, &merges_.back());
}

void TeamPipeline::LinkFrames(int r, int observer, const Eigen::Vector2d& own_point,
                              const Eigen::Vector2d& team_point, double time, double merged_var,
                              double range) {
  ++counts_.frame_links;
  const Eigen::Matrix2d& noise = sighting_noise_[observer];  // Over (range, bearing).
  const double own_trace = robots_[r]->pose().covariance.topLeftCorner<2, 2>().trace();
  std::deque<FrameLink>& links = links_[r];
  links.push_back({time, own_point, team_point,
                   noise(0, 0) + range * range * noise(1, 1) + merged_var, own_trace});
  while (!links.empty() && (links.front().time < time - team_options_.merge_link_window_s ||
                            links.size() > static_cast<size_t>(kMaxMergeLinks))) {
    links.pop_front();
  }
  if (team_options_.merge_min_links == 0 ||
      static_cast<int>(links.size()) < team_options_.merge_min_links) {
    return;
  }
  std::vector<Eigen::Vector2d> from, to;
  double spread_own = 0.0, spread_team = 0.0;
  for (const FrameLink& link : links) {
    spread_own = std::max(spread_own, (link.own - links.front().own).norm());
    spread_team = std::max(spread_team, (link.team - links.front().team).norm());
    from.push_back(link.own);
    to.push_back(link.team);
  }
  if (std::min(spread_own, spread_team) < team_options_.merge_min_spread_m) return;
  const Pose2 team_T_own = FitRigid2d(from, to);
  // Each link's variance: the sighting's and the merged robot's, and the unmerged robot's own
  // drift since it was made (its frame moves under it as its pose uncertainty grows).
  double sum2 = 0.0, sigma2 = 0.0;
  for (const FrameLink& link : links) {
    const double var = link.var_m2 + 0.5 * std::max(0.0, own_trace - link.own_trace_m2);
    const double e = (team_T_own.TransformPoint(link.own) - link.team).norm();
    if (e > 3.0 * std::sqrt(var)) {
      ++counts_.merges_refused;
      last_refusal_ = std::to_string(links.size()) + " sightings link robot " + std::to_string(r) +
                      "'s frame to the team's, but one sits " + std::to_string(e) +
                      " m off the others' transform";
      return;
    }
    sum2 += e * e;
    sigma2 += var;
  }
  // The pose where the links put the robot: a fit of n points spread s has about sigma^2 / n
  // of translation variance and sigma^2 / (n s^2) of heading variance.
  const double n = static_cast<double>(links.size());
  const double var = std::max(sum2, sigma2) / n / n;
  const double spread = std::min(spread_own, spread_team);
  PoseEstimate fitted;
  fitted.pose = team_T_own.Compose(robots_[r]->pose().pose);
  fitted.covariance = Eigen::Vector3d(var, var, var / (spread * spread)).asDiagonal();
  if (var > team_options_.merge_max_sigma_m * team_options_.merge_max_sigma_m ||
      var / (spread * spread) >
          team_options_.merge_max_sigma_rad * team_options_.merge_max_sigma_rad) {
    ++counts_.merges_too_uncertain;
    return;
  }
  Join(r, fitted,
       std::to_string(links.size()) + " sightings between robots over " +
           std::to_string(links.back().time - links.front().time).substr(0, 4) + " s",
       0, std::sqrt(sum2 / n), 0);
}

void TeamPipeline::JoinOwnMap(int r, const EkfSlam& own) {
  const std::vector<LandmarkEstimate> own_map = own.landmarks();
  Pose2 team_T_own;
  std::vector<std::pair<int64_t, int64_t>> pairs;  // (own id, team id).
  std::string evidence;
  if (!FindOwnMap(own_map, &team_T_own, &pairs, &evidence) ||
      !CheckMerge(own_map, pairs, team_T_own, evidence)) {
    return;
  }
  const double sigma_m = team_options_.merge_prior_sigma_m;
  const double sigma_rad = team_options_.merge_prior_sigma_rad;
  const Eigen::Matrix3d prior =
      Eigen::Vector3d(sigma_m * sigma_m, sigma_m * sigma_m, sigma_rad * sigma_rad).asDiagonal();
  std::vector<std::pair<int64_t, int64_t>> added;  // (own id, new team id).
  if (!ekf_->JoinRobotMap(r, team_T_own, prior, own, &added).ok()) return;
  std::unordered_map<int64_t, int64_t> new_id;
  for (const auto& [own_id, team_id] : added) new_id[own_id] = team_id;
  double rms = 0.0;  // Of the fit, before the fusion.
  for (const auto& [own_id, team_id] : pairs) {
    rms += (shared_->landmark(new_id.at(own_id))->position - shared_->landmark(team_id)->position)
               .squaredNorm() /
           static_cast<double>(pairs.size());
  }
  for (const auto& [own_id, team_id] : pairs) {
    // The same landmark twice: fused exactly, the joined copy removed.
    (void)shared_->MergeLandmarks(team_id, new_id.at(own_id));
  }
  robots_[r]->ReplaceFilter(std::make_unique<TeamMember>(shared_, r));
  merged_[r] = true;
  merges_.push_back({r, robots_[r]->time(), evidence, team_T_own, robots_[r]->pose().pose,
                     static_cast<int>(pairs.size()), std::sqrt(rms), 0});
  SetSigmas(robots_[r]->pose().covariance, &merges_.back());
}

Status TeamPipeline::AddRobotSighting(const RobotSighting& sighting) {
  const int robots = robot_count();
  if (sighting.observer < 0 || sighting.observer >= robots || sighting.observed < 0 ||
      sighting.observed >= robots || sighting.observer == sighting.observed) {
    return Status::InvalidArgument("a robot sighting names robots 0 to " +
                                   std::to_string(robots - 1) + ", two different ones; got " +
                                   std::to_string(sighting.observer) + " seeing " +
                                   std::to_string(sighting.observed));
  }
  if (!std::isfinite(sighting.time) || !std::isfinite(sighting.bearing) ||
      !(sighting.range > 0.0) || !std::isfinite(sighting.range)) {
    return Status::InvalidArgument(
        "a robot sighting needs a finite time and bearing and a "
        "positive finite range");
  }
  ++counts_.robot_sightings;
  for (const int r : {sighting.observer, sighting.observed}) {
    if (std::abs(robots_[r]->time() - sighting.time) > kMaxSightingSkewS) {
      ++counts_.out_of_time;
      return Status::FailedPrecondition("robot " + std::to_string(r) + "'s estimate stands at " +
                                        std::to_string(robots_[r]->time()) +
                                        " s, the sighting is at " + std::to_string(sighting.time) +
                                        " s: feed the robots in time order");
    }
  }
  if (merged_[sighting.observer] != merged_[sighting.observed]) {  // A link of two frames.
    const RangeBearingModel sensor(robots_[sighting.observer]->options().laser.robot_T_sensor);
    const Eigen::Vector2d z(sighting.range, sighting.bearing);
    const int unmerged = merged_[sighting.observer] ? sighting.observed : sighting.observer;
    const Pose2 observer = robots_[sighting.observer]->pose().pose;
    const Eigen::Vector2d seen = sensor.Invert(observer, z, nullptr, nullptr);
    const Eigen::Vector2d other = robots_[sighting.observed]->pose().pose.translation();
    const bool own_observer = unmerged == sighting.observer;
    // What the merged robot's own uncertainty adds where the link puts a point: its position,
    // and, when it is the observer, its heading at the sighting's range.
    const Eigen::Matrix3d merged_covariance =
        robots_[own_observer ? sighting.observed : sighting.observer]->pose().covariance;
    const double merged_var =
        0.5 * merged_covariance.topLeftCorner<2, 2>().trace() +
        (own_observer ? 0.0 : merged_covariance(2, 2) * sighting.range * sighting.range);
    LinkFrames(unmerged, sighting.observer, own_observer ? seen : other,
               own_observer ? other : seen, sighting.time, merged_var, sighting.range);
    return Status::Ok();
  }
  if (!merged_[sighting.observer]) {
    ++counts_.unmerged;
    return Status::FailedPrecondition(
        "robot " +
        std::to_string(merged_[sighting.observer] ? sighting.observed : sighting.observer) +
        " maps in a frame of its own until it is merged");
  }
  const PoseEstimate observer_estimate = shared_->robot_pose(sighting.observer);
  const PoseEstimate observed_estimate = shared_->robot_pose(sighting.observed);
  const double max_heading_var =
      team_options_.max_heading_sigma_rad * team_options_.max_heading_sigma_rad;
  if (max_heading_var > 0.0 && (observer_estimate.covariance(2, 2) > max_heading_var ||
                                observed_estimate.covariance(2, 2) > max_heading_var)) {
    ++counts_.uncertain_heading;
    return Status::Ok();
  }
  const Pose2& observer = observer_estimate.pose;
  const Pose2& observed = observed_estimate.pose;
  const auto pair = std::make_pair(sighting.observer, sighting.observed);
  if (const auto last = last_sighting_.find(pair);
      last != last_sighting_.end() && team_options_.min_relative_motion_m > 0.0) {
    // How far the seen robot moved in the observer's frame (its turn counted at its range), and
    // how far the observer moved: the ways a new sighting can differ from the last one.
    const Pose2 now = observer.Inverse().Compose(observed);
    const Pose2 then = last->second.first.Inverse().Compose(last->second.second);
    const double change = (now.translation() - then.translation()).norm() +
                          std::abs(WrapAngle(now.theta - then.theta)) * now.translation().norm() +
                          (observer.translation() - last->second.first.translation()).norm();
    if (change < team_options_.min_relative_motion_m) {
      ++counts_.repeated;
      return Status::Ok();
    }
  }
  RangeBearing z;
  z.range = sighting.range;
  z.bearing = sighting.bearing;
  z.covariance = sighting_noise_[sighting.observer];
  shared_->SelectRobot(sighting.observer);
  const LandmarkPrediction predicted = shared_->PredictRobotObservation(sighting.observed);
  const Eigen::Vector2d nu(z.range - predicted.z_hat.x(),
                           WrapAngle(z.bearing - predicted.z_hat.y()));
  const Eigen::Matrix2d S = predicted.covariance + z.covariance;
  if (nu.dot(S.ldlt().solve(nu)) > options_.association.gate_chi2) {
    ++counts_.rejected_by_gate;
    return Status::FailedPrecondition("the sighting of robot " + std::to_string(sighting.observed) +
                                      " by robot " + std::to_string(sighting.observer) +
                                      " is outside the gate");
  }
  RSP_RETURN_IF_ERROR(shared_->ObserveRobot(sighting.observed, z));
  ++counts_.applied;
  last_sighting_[pair] = {observer, observed};
  return Status::Ok();
}

bool TeamPipeline::SaveState(StateWriter* out) const {
  if (!shared_->SaveState(out)) return false;
  for (int r = 0; r < robot_count(); ++r) {
    out->Put<uint8_t>(merged_[r]);
    if (!robots_[r]->SaveState(out)) return false;  // An unmerged robot's own EKF with it.
    out->Put(searched_corrections_[r]);
    out->Put<uint64_t>(links_[r].size());
    for (const FrameLink& link : links_[r]) {
      out->Put(link.time);
      out->PutMatrix(link.own);
      out->PutMatrix(link.team);
      out->Put(link.var_m2);
      out->Put(link.own_trace_m2);
    }
  }
  out->Put<uint64_t>(merges_.size());
  for (const TeamMerge& merge : merges_) {
    out->Put<int32_t>(merge.robot);
    out->Put(merge.time);
    out->Put(merge.evidence);
    out->Put(merge.team_T_own);
    out->Put(merge.pose);
    out->Put<int32_t>(merge.landmarks);
    out->Put(merge.rms_residual_m);
    out->Put<int32_t>(merge.landmarks_left);
    out->Put(merge.sigma_m);
    out->Put(merge.sigma_rad);
  }
  out->Put(last_refusal_);
  out->PutEngine(random_);
  const TeamCounts& c = counts_;
  for (const int64_t count : {c.robot_sightings, c.applied, c.rejected_by_gate, c.out_of_time,
                              c.repeated, c.uncertain_heading, c.unmerged, c.merge_searches,
                              c.merges_refused, c.merges_too_uncertain, c.frame_links}) {
    out->Put(count);
  }
  out->Put<uint64_t>(last_sighting_.size());
  for (const auto& [pair, poses] : last_sighting_) {  // A std::map: in key order.
    out->Put<int32_t>(pair.first);
    out->Put<int32_t>(pair.second);
    out->Put(poses.first);
    out->Put(poses.second);
  }
  return true;
}

Status TeamPipeline::LoadState(StateReader* in) {
  RSP_RETURN_IF_ERROR(shared_->LoadState(in));
  for (int r = 0; r < robot_count(); ++r) {
    uint8_t merged = 0;
    if (!in->Get(&merged)) return in->Error("team robot");
    if (merged && !merged_[r]) {  // Merged since: on the shared filter, as it was then.
      robots_[r]->ReplaceFilter(std::make_unique<TeamMember>(shared_, r));
      merged_[r] = true;
    } else if (!merged && merged_[r]) {
      return in->Error("team: robot " + std::to_string(r) + " has a known start here");
    }
    RSP_RETURN_IF_ERROR(robots_[r]->LoadState(in));
    uint64_t links = 0;
    if (!in->Get(&searched_corrections_[r]) || !in->GetCount(&links, 4 * sizeof(double)) ||
        links > kMaxMergeLinks + 1) {
      return in->Error("team links");
    }
    links_[r].assign(links, {});
    for (FrameLink& link : links_[r]) {
      if (!in->Get(&link.time) || !in->GetMatrix(&link.own) || !in->GetMatrix(&link.team) ||
          !in->Get(&link.var_m2) || !in->Get(&link.own_trace_m2)) {
        return in->Error("team link");
      }
    }
  }
  uint64_t merges = 0;
  if (!in->GetCount(&merges, 4 * sizeof(double))) return in->Error("team merges");
  merges_.assign(merges, {});
  for (TeamMerge& merge : merges_) {
    int32_t robot = 0, landmarks = 0, left = 0;
    if (!in->Get(&robot) || !in->Get(&merge.time) || !in->Get(&merge.evidence) ||
        !in->Get(&merge.team_T_own) || !in->Get(&merge.pose) || !in->Get(&landmarks) ||
        !in->Get(&merge.rms_residual_m) || !in->Get(&left) || !in->Get(&merge.sigma_m) ||
        !in->Get(&merge.sigma_rad) || robot < 0 || robot >= robot_count()) {
      return in->Error("team merge");
    }
    merge.robot = robot;
    merge.landmarks = landmarks;
    merge.landmarks_left = left;
  }
  TeamCounts& c = counts_;
  if (!in->Get(&last_refusal_) || !in->GetEngine(&random_)) return in->Error("team");
  for (int64_t* count : {&c.robot_sightings, &c.applied, &c.rejected_by_gate, &c.out_of_time,
                         &c.repeated, &c.uncertain_heading, &c.unmerged, &c.merge_searches,
                         &c.merges_refused, &c.merges_too_uncertain, &c.frame_links}) {
    if (!in->Get(count)) return in->Error("team counts");
  }
  uint64_t pairs = 0;
  if (!in->GetCount(&pairs, 8 + 6 * sizeof(double))) return in->Error("team sightings");
  last_sighting_.clear();
  for (uint64_t k = 0; k < pairs; ++k) {
    int32_t a = 0, b = 0;
    std::pair<Pose2, Pose2> poses;
    if (!in->Get(&a) || !in->Get(&b) || !in->Get(&poses.first) || !in->Get(&poses.second)) {
      return in->Error("team sighting");
    }
    last_sighting_[{a, b}] = poses;
  }
  return Status::Ok();
}

void TeamPipeline::Finish() {
  for (auto& robot : robots_) robot->Finish();
  shared_->Finish();
}

Status TeamPipeline::Finish(int r) {
  RSP_RETURN_IF_ERROR(CheckRobot(r));
  robots_[r]->Finish();
  shared_->Finish();  // The smoother's full optimization: the team's best estimate so far.
  return Status::Ok();
}

}  // namespace rsp::core
