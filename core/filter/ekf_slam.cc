// EKF SLAM step functions. Symbols (Dissanayake et al. 2001; Thrun et al. 2005, ch. 10):
//   x   state (robot block then landmarks), P its covariance, n = 7 + 2N its dimension
//   F   motion Jacobian of the robot pose, Q process noise (paper Eq. 3)
//   H   measurement Jacobian (2 rows per observation), R measurement noise, S = H P H^T + R
//   K   Kalman gain, nu innovation, G_r / G_z Jacobians of the landmark initialisation
//   c   odometry calibration (k_d, k_theta, b), b_r range bias: the robot block's last four
#include "core/filter/ekf_slam.h"

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cassert>
#include <numeric>

#include "core/common/validate.h"

namespace rsp::core {

namespace {

// P -= A B^T on the lower triangle (A B^T symmetric), in column panels of kPanel: each panel's
// lower part is one GEMM (the diagonal tile computed whole). The flops of a triangular rank
// update at the speed of Eigen's GEMM kernel, about twice that of its triangular product.
template <typename Block>
void LowerDowndate(Block& P, const Eigen::MatrixXd& A, const Eigen::MatrixXd& B) {
  constexpr int kPanel = 64;
  const int n = static_cast<int>(P.rows());
  for (int j0 = 0; j0 < n; j0 += kPanel) {
    const int width = std::min(kPanel, n - j0);
    P.block(j0, j0, n - j0, width).noalias() -=
        A.middleRows(j0, n - j0) * B.middleRows(j0, width).transpose();
  }
}

// P -= W W^T on the lower triangle.
template <typename Block>
void LowerDowndate(Block& P, const Eigen::MatrixXd& W) {
  LowerDowndate(P, W, W);
}

}  // namespace

namespace {
constexpr int kCalibration = 3;  // State index of c.
constexpr int kRangeBias = 6;    // State index of b_r.
}  // namespace

Status EkfOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckNonNegative(observability_constraint_heading_sigma_rad,
                                       "ekf.observability_constraint_heading_sigma_rad"));
  if (!compressed.enabled) return Status::Ok();
  RSP_RETURN_IF_ERROR(CheckNonNegative(compressed.area_radius_m, "ekf.compressed.area_radius_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(compressed.view_margin_m, "ekf.compressed.view_margin_m"));
  if (observability_constraint_heading_sigma_rad > 0) {
    return Status::InvalidArgument(
        "ekf.compressed does not take ekf.observability_constraint_heading_sigma_rad: the "
        "constraint's projected Jacobian spans every landmark, so no update stays within an "
        "area; set one of them to 0");
  }
  return Status::Ok();
}

EkfSlam::EkfSlam(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
                 const MotionNoiseOptions& noise, const ObservationModel& sensor,
                 const CalibrationSetup& calibration, const EkfOptions& options)
    : EkfSlam(std::vector<PoseEstimate>{initial}, std::move(motion_model), noise, sensor,
              calibration, options) {}

EkfSlam::EkfSlam(const std::vector<PoseEstimate>& robots,
                 std::shared_ptr<const MotionModel> motion_model, const MotionNoiseOptions& noise,
                 const ObservationModel& sensor, const CalibrationSetup& calibration,
                 const EkfOptions& options)
    : calibration_(calibration),
      options_(options),
      robots_(std::max<int>(1, static_cast<int>(robots.size()))) {
  assert(!robots.empty());
  models_.assign(robots_, {std::move(motion_model), noise, sensor.Clone()});
  Reserve(landmark_base() + 2 * 16);
  for (int r = 0; r < robots_; ++r) StartRobotBlock(r, robots[r]);
  robot_covariance_ = P_.block<kRobot, kRobot>(0, 0).selfadjointView<Eigen::Lower>();
}

void EkfSlam::StartRobotBlock(int robot, const PoseEstimate& initial) {
  const int o = kRobot * robot;
  x_.segment<3>(o) = initial.pose.vector();
  rotation_directions_.emplace_back(-initial.pose.y, initial.pose.x, 1.0);
  x_.segment<3>(o + kCalibration) = Calibration{}.odometry();
  x_(o + kRangeBias) = 0.0;
  P_.block<3, 3>(o, o) = initial.covariance;
  P_.block<3, 3>(o + kCalibration, o + kCalibration) =
      OdometryCalibrationPrior(calibration_.options);
  if (calibration_.options.range_bias) {
    P_(o + kRangeBias, o + kRangeBias) =
        calibration_.options.range_bias_sigma * calibration_.options.range_bias_sigma;
  }
}

int EkfSlam::AddRobot(const PoseEstimate& initial) {
  ApplyDeferredMotion();  // P_ whole, as the lower triangle it stores.
  const int base = landmark_base(), n = dimension(), rest = n - base;
  // Capacity kRobot larger: the growth rule's bound (LoadState) still holds.
  Eigen::VectorXd x = Eigen::VectorXd::Zero(x_.size() + kRobot);
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(x.size(), x.size());
  x.head(base) = x_.head(base);
  x.segment(base + kRobot, rest) = x_.segment(base, rest);
  P.topLeftCorner(base, base) = P_.topLeftCorner(base, base);
  P.block(base + kRobot, 0, rest, base) = P_.block(base, 0, rest, base);
  P.block(base + kRobot, base + kRobot, rest, rest) = P_.block(base, base, rest, rest);
  x_.swap(x);
  P_.swap(P);
  models_.push_back(models_[0]);
  StartRobotBlock(robots_, initial);
  return robots_++;
}

void EkfSlam::SetRobotModels(int robot, std::shared_ptr<const MotionModel> motion_model,
                             const MotionNoiseOptions& noise, const ObservationModel& sensor) {
  assert(robot >= 0 && robot < robots_);
  models_[robot] = {std::move(motion_model), noise, sensor.Clone()};
}

void EkfSlam::SelectRobot(int robot) {
  assert(robot >= 0 && robot < robots_);
  if (robot == active_) return;
  ApplyDeferredMotion();
  active_ = robot;
  robot_covariance_ = P_.block<kRobot, kRobot>(offset(), offset()).selfadjointView<Eigen::Lower>();
}

PoseEstimate EkfSlam::robot_pose(int robot) const {
  if (robot == active_) return pose();
  const int o = kRobot * robot;
  return {Pose2::FromVector(x_.segment<3>(o)),
          P_.block<3, 3>(o, o).selfadjointView<Eigen::Lower>()};
}

void EkfSlam::WrapHeadings() {
  for (int r = 0; r < robots_; ++r) x_(kRobot * r + 2) = WrapAngle(x_(kRobot * r + 2));
}

void EkfSlam::Reserve(int dimension) {
  const int capacity = static_cast<int>(x_.size());
  if (dimension <= capacity) return;
  // Growth by half: O(N) amortised per landmark, at most 2.25x the covariance in memory.
  const int new_capacity = std::max(dimension, capacity + capacity / 2);
  const int n = capacity == 0 ? 0 : this->dimension();
  Eigen::VectorXd x = Eigen::VectorXd::Zero(new_capacity);
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(new_capacity, new_capacity);
  x.head(n) = x_.head(n);
  P.topLeftCorner(n, n) = P_.topLeftCorner(n, n);
  x_.swap(x);
  P_.swap(P);
}

int EkfSlam::StateIndex(int64_t landmark_id) const {
  const auto it = slot_of_id_.find(landmark_id);
  assert(it != slot_of_id_.end());
  return landmark_base() + 2 * it->second;
}

template <typename Gain, typename Llt, typename Innovation, typename ApplyH>
void EkfSlam::Correct(const Gain& PHt, const Llt& llt, const Innovation& nu,
                      const ApplyH& apply_h) {
  const int n = dimension();
  // P -= K S K^T = W W^T with W = PHt L^-T.
  const Eigen::MatrixXd W = llt.matrixL().solve(PHt.transpose()).transpose();
  if (area_) {
    // The ledger, from the state before the update (Guivant & Nebot 2001, with V = L^-1 H phi):
    // theta += phi^T H^T S^-1 nu, psi += phi^T H^T S^-1 H phi, phi -= K H phi.
    // Over the columns H phi reaches (the others' V is zero: they stay as they are, exactly).
    const Eigen::MatrixXd H_phi = apply_h(area_->phi);
    std::vector<int> reached;
    for (int j = 0; j < static_cast<int>(H_phi.cols()); ++j) {
      if (!H_phi.col(j).isZero(0.0)) reached.push_back(j);
    }
    const Eigen::MatrixXd V = llt.matrixL().solve(H_phi(Eigen::all, reached));
    area_->theta(reached) += V.transpose() * llt.matrixL().solve(nu);
    area_->psi(reached, reached) += V.transpose() * V;
    area_->phi(Eigen::all, reached) -= W * V;
    area_->Recheck(reached);
  }
  x_.head(n) += PHt * llt.solve(nu);
  WrapHeadings();
  auto P = P_.topLeftCorner(n, n);
  LowerDowndate(P, W);
  robot_covariance_ = P_.block<kRobot, kRobot>(offset(), offset()).selfadjointView<Eigen::Lower>();
  changes_.all = true;  // The update moves every correlated landmark.
}

void EkfSlam::Predict(const Increment& increment, double dt) {
  const int n = dimension();
  const int o = offset();
  Calibration c;
  c.set_odometry(x_.segment<3>(o + kCalibration));
  Eigen::Matrix<double, 2, 3> G_c;
  const Increment calibrated = Calibrate(increment, dt, c, calibration_.turn_bias_per_second, &G_c);
  const MotionStep step = models().motion->Apply(robot(), calibrated);
  rotation_directions_[active_] = step.J_pose * rotation_directions_[active_];
  RobotMatrix F = RobotMatrix::Identity();
  F.topLeftCorner<3, 3>() = step.J_pose;
  F.block<3, 3>(0, kCalibration) = step.J_increment * G_c;
  RobotMatrix Q = RobotMatrix::Zero();
  Q.topLeftCorner<3, 3>() = ProcessNoise(step, calibrated, dt, models().noise);
  Q.block<3, 3>(kCalibration, kCalibration) = OdometryCalibrationWalk(calibration_.options, dt);
  if (calibration_.options.range_bias) {
    Q(kRangeBias, kRangeBias) = calibration_.options.range_bias_var_per_s * dt;
  }
  x_.segment<3>(o) = step.pose.vector();
  // The robot block changes now (in robot_covariance_, not in P_: a prediction touches no
  // memory that grows with the map); the landmark-robot cross-covariances only need F's product
  // applied before they are next read (P_lr' = P_lr F_1^T ... F_k^T), so a prediction costs
  // O(1), not O(N), and a run of k predictions between scans one O(N) pass.
  robot_covariance_ = F * robot_covariance_ * F.transpose() + Q;
  robot_covariance_ = (0.5 * (robot_covariance_ + robot_covariance_.transpose())).eval();
  motion_deferred_ = true;
  // An area's filter defers too without a landmark: the rest of the map is correlated with it.
  if (n > kRobot || area_) deferred_F_ = F * deferred_F_;
}

void EkfSlam::ApplyDeferredMotion() {
  if (!motion_deferred_) return;
  const int n = dimension();
  const int o = offset();
  P_.block<kRobot, kRobot>(o, o) = robot_covariance_;
  // The selected robot's column below its block, and its row left of it (the robots before it).
  if (n > o + kRobot) {
    P_.block(o + kRobot, o, n - o - kRobot, kRobot) =
        P_.block(o + kRobot, o, n - o - kRobot, kRobot) * deferred_F_.transpose();
  }
  if (o > 0) P_.block(o, 0, kRobot, o) = deferred_F_ * P_.block(o, 0, kRobot, o);
  // The area's cross-covariance with the rest, P(r, B) = phi_r P(area, B), moves the same way.
  if (area_) area_->phi.topRows<kRobot>() = deferred_F_ * area_->phi.topRows<kRobot>();
  deferred_F_.setIdentity();
  motion_deferred_ = false;
}

EkfSlam::RobotJacobian EkfSlam::LandmarkRobotCovariance(int i) const {
  if (!motion_deferred_) return P_.block<2, kRobot>(i, offset());
  return P_.block<2, kRobot>(i, offset()) * deferred_F_.transpose();
}

Eigen::Vector2d EkfSlam::PredictMeasurement(int i, RobotJacobian* H_r, Eigen::Matrix2d* H_l) const {
  return PredictPoint(x_.segment<2>(i), landmarks_[(i - landmark_base()) / 2].rotation_direction,
                      H_r, H_l);
}

Eigen::Vector2d EkfSlam::PredictPoint(const Eigen::Vector2d& point, const Eigen::Vector2d& n_point,
                                      RobotJacobian* H_r, Eigen::Matrix2d* H_l) const {
  Eigen::Matrix<double, 2, 3> H_pose;
  Eigen::Vector2d z_hat = models().sensor->Predict(robot(), point, &H_pose, H_l);
  const double sigma = options_.observability_constraint_heading_sigma_rad;
  if (robot_covariance_(2, 2) < sigma * sigma) {
    Eigen::Matrix<double, 2, 5> H;
    H << H_pose, *H_l;
    Eigen::Matrix<double, 5, 3> N = Eigen::Matrix<double, 5, 3>::Zero();
    N(0, 0) = N(3, 0) = 1.0;
    N(1, 1) = N(4, 1) = 1.0;
    N.block<3, 1>(0, 2) = rotation_directions_[active_];
    N.block<2, 1>(3, 2) = n_point;
    const Eigen::Matrix<double, 2, 5> constrained =
        H - H * N * (N.transpose() * N).inverse() * N.transpose();
    H_pose = constrained.leftCols<3>();
    *H_l = constrained.rightCols<2>();
  }
  z_hat.x() += x_(offset() + kRangeBias);
  H_r->setZero();
  H_r->leftCols<3>() = H_pose;
  (*H_r)(0, kRangeBias) = 1.0;
  return z_hat;
}

Status EkfSlam::Update(const std::vector<RangeBearing>& observations,
                       const std::vector<Match>& matches) {
  RSP_RETURN_IF_ERROR(
      CheckMatches(observations, matches, [&](int64_t id) { return slot_of_id_.count(id) != 0; }));
  if (matches.empty()) return Status::Ok();
  ApplyDeferredMotion();
  const int n = dimension();
  const int m = 2 * static_cast<int>(matches.size());
  const int o = offset();
  const Eigen::MatrixXd P_robot = RobotColumns(active_);

  // H is sparse: each observation's two rows touch the robot and one landmark. PHt = P H^T is
  // gathered from those columns, so the cost is O(n m), not O(n^2 m).
  std::vector<RobotJacobian> H_robot(matches.size());
  std::vector<Eigen::Matrix2d> H_landmark(matches.size());
  std::vector<int> index(matches.size());
  Eigen::VectorXd nu(m);
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(m, m);
  Eigen::MatrixXd PHt(n, m);
  for (size_t j = 0; j < matches.size(); ++j) {
    const RangeBearing& z = observations[matches[j].observation];
    index[j] = StateIndex(matches[j].landmark_id);
    const Eigen::Vector2d z_hat = PredictMeasurement(index[j], &H_robot[j], &H_landmark[j]);
    nu.segment<2>(2 * j) << z.range - z_hat.x(), WrapAngle(z.bearing - z_hat.y());
    R.block<2, 2>(2 * j, 2 * j) = z.covariance;
    PHt.middleCols<2>(2 * j) =
        P_robot * H_robot[j].transpose() + LandmarkColumns(index[j]) * H_landmark[j].transpose();
  }
  Eigen::MatrixXd S = R;
  for (size_t j = 0; j < matches.size(); ++j) {
    S.middleRows<2>(2 * j) +=
        H_robot[j] * PHt.middleRows<kRobot>(o) + H_landmark[j] * PHt.middleRows<2>(index[j]);
  }
  S = 0.5 * (S + S.transpose());
  const Eigen::LLT<Eigen::MatrixXd> llt(S);
  if (llt.info() != Eigen::Success) {  // S is PD whenever P is PSD and R is PD.
    ++skipped_updates_;
    return Status::Ok();
  }

  Correct(PHt, llt, nu, [&](const Eigen::MatrixXd& M) {
    Eigen::MatrixXd HM(m, M.cols());
    for (size_t j = 0; j < matches.size(); ++j) {
      HM.middleRows<2>(2 * j) =
          H_robot[j] * M.middleRows<kRobot>(o) + H_landmark[j] * M.middleRows<2>(index[j]);
    }
    return HM;
  });
  for (const auto& match : matches) ++landmarks_[slot_of_id_.at(match.landmark_id)].sightings;
  return Status::Ok();
}

Eigen::Matrix<double, 2, EkfSlam::kRobot> EkfSlam::RobotPairCovariance(int other) const {
  const int o = offset(), b = kRobot * other;
  // Stored in the lower triangle: below the selected robot's block when `other` comes after it.
  const RobotJacobian stored =
      b > o ? P_.block<2, kRobot>(b, o) : P_.block<kRobot, 2>(o, b).transpose().eval();
  return motion_deferred_ ? (stored * deferred_F_.transpose()).eval() : stored;
}

LandmarkPrediction EkfSlam::PredictRobotObservation(int other) const {
  assert(other >= 0 && other < robots_ && other != active_);
  const int b = kRobot * other;
  RobotJacobian H_r;
  Eigen::Matrix2d H_p;
  LandmarkPrediction prediction;
  prediction.z_hat =
      PredictPoint(x_.segment<2>(b), rotation_directions_[other].head<2>(), &H_r, &H_p);
  const RobotJacobian P_pr = RobotPairCovariance(other);  // (other's x, y) x selected robot.
  const Eigen::Matrix2d P_pp = P_.block<2, 2>(b, b).selfadjointView<Eigen::Lower>();
  prediction.covariance = H_r * robot_covariance_ * H_r.transpose() +
                          H_r * P_pr.transpose() * H_p.transpose() + H_p * P_pr * H_r.transpose() +
                          H_p * P_pp * H_p.transpose();
  return prediction;
}

Status EkfSlam::ObserveRobot(int other, const RangeBearing& observation) {
  if (other < 0 || other >= robots_ || other == active_) {
    return Status::InvalidArgument("robot " + std::to_string(active_) + " cannot sight robot " +
                                   std::to_string(other) + ": the team has robots 0 to " +
                                   std::to_string(robots_ - 1) + ", and a robot not itself");
  }
  ApplyDeferredMotion();
  const int o = offset(), b = kRobot * other;
  RobotJacobian H_r;
  Eigen::Matrix2d H_p;
  const Eigen::Vector2d z_hat =
      PredictPoint(x_.segment<2>(b), rotation_directions_[other].head<2>(), &H_r, &H_p);
  // H is the selected robot's block and the other's position: P H^T from those columns.
  const Eigen::MatrixX2d PHt =
      RobotColumns(active_) * H_r.transpose() + RobotColumns(other).leftCols<2>() * H_p.transpose();
  Eigen::Matrix2d S =
      H_r * PHt.middleRows<kRobot>(o) + H_p * PHt.middleRows<2>(b) + observation.covariance;
  S = 0.5 * (S + S.transpose());
  const Eigen::LLT<Eigen::Matrix2d> llt(S);
  if (llt.info() != Eigen::Success) {
    ++skipped_updates_;
    return Status::Ok();
  }
  const Eigen::Vector2d nu(observation.range - z_hat.x(),
                           WrapAngle(observation.bearing - z_hat.y()));
  Correct(PHt, llt, nu, [&](const Eigen::MatrixXd& M) -> Eigen::MatrixXd {
    return H_r * M.middleRows<kRobot>(o) + H_p * M.middleRows<2>(b);
  });
  return Status::Ok();
}

Status EkfSlam::JoinRobot(int robot, const PoseEstimate& pose, const EkfSlam& own) {
  if (robot < 0 || robot >= robots_ || own.robots_ != 1 || !pose.pose.IsFinite() ||
      !pose.covariance.allFinite()) {
    return Status::InvalidArgument("a robot joins as robot 0 to " + std::to_string(robots_ - 1) +
                                   " of a team, at a finite pose, from a one-robot EKF");
  }
  ApplyDeferredMotion();
  const int n = dimension();
  const int o = kRobot * robot;
  RobotMatrix C = own.covariance().topLeftCorner<kRobot, kRobot>();
  C.topLeftCorner<3, 3>() = 0.5 * (pose.covariance + pose.covariance.transpose());
  C.block<3, kRobot - 3>(0, 3).setZero();  // The pose is the fit's, not the own filter's.
  C.block<kRobot - 3, 3>(3, 0).setZero();
  x_.segment<kRobot>(o) = own.state().head<kRobot>();
  x_.segment<3>(o) = pose.pose.vector();
  P_.block(o, 0, kRobot, o).setZero();
  P_.block<kRobot, kRobot>(o, o) = C;
  P_.block(o + kRobot, o, n - o - kRobot, kRobot).setZero();
  rotation_directions_[robot] << -pose.pose.y, pose.pose.x, 1.0;
  if (robot == active_) robot_covariance_ = C;
  return Status::Ok();
}

Status EkfSlam::JoinRobotMap(int robot, const Pose2& team_T_own,
                             const Eigen::Matrix3d& transform_covariance, const EkfSlam& own,
                             std::vector<std::pair<int64_t, int64_t>>* added) {
  if (robot < 0 || robot >= robots_ || own.robots_ != 1) {
    return Status::InvalidArgument("a robot's own map joins robot 0 to " +
                                   std::to_string(robots_ - 1) +
                                   " of a team, from a one-robot EKF");
  }
  ApplyDeferredMotion();
  const int n = dimension();
  const int o = kRobot * robot;
  const int m = own.landmark_count();
  // The own state and its covariance carried into this frame: positions p' = R p + t,
  // headings theta' = theta + phi, the rest unchanged; J_s over the own state, J_T over
  // T = (t_x, t_y, phi).
  const Eigen::VectorXd s = own.state();
  const int d = kRobot + 2 * m;
  Eigen::VectorXd s_team = s;
  Eigen::MatrixXd J_s = Eigen::MatrixXd::Identity(d, d);
  Eigen::MatrixXd J_T = Eigen::MatrixXd::Zero(d, 3);
  const Eigen::Matrix2d R = Eigen::Rotation2Dd(team_T_own.theta).toRotationMatrix();
  const Eigen::Matrix2d dR = Eigen::Rotation2Dd(team_T_own.theta + kPi / 2).toRotationMatrix();
  auto carry = [&](int i) {
    s_team.segment<2>(i) = R * s.segment<2>(i) + team_T_own.translation();
    J_s.block<2, 2>(i, i) = R;
    J_T.block<2, 2>(i, 0).setIdentity();
    J_T.block<2, 1>(i, 2) = dR * s.segment<2>(i);
  };
  carry(0);
  s_team(2) = WrapAngle(s(2) + team_T_own.theta);
  J_T(2, 2) = 1.0;
  for (int k = 0; k < m; ++k) carry(kRobot + 2 * k);
  Eigen::MatrixXd C =
      J_s * own.covariance() * J_s.transpose() + J_T * transform_covariance * J_T.transpose();
  C = (0.5 * (C + C.transpose())).eval();

  Reserve(n + 2 * m);
  // The robot's block: its own part of C, uncorrelated with the rest of the state (rows of the
  // lower triangle left of it, and its columns below it).
  x_.segment<kRobot>(o) = s_team.head<kRobot>();
  P_.block(o, 0, kRobot, o).setZero();
  P_.block<kRobot, kRobot>(o, o) = C.topLeftCorner<kRobot, kRobot>();
  P_.block(o + kRobot, o, n - o - kRobot, kRobot).setZero();
  rotation_directions_[robot] << -s_team(1), s_team(0), 1.0;
  if (robot == active_) robot_covariance_ = C.topLeftCorner<kRobot, kRobot>();
  // The landmarks, appended: correlated with that block and with each other only.
  const std::vector<LandmarkEstimate> own_landmarks = own.landmarks();
  for (int k = 0; k < m; ++k) {
    const int i = n + 2 * k, c = kRobot + 2 * k;
    x_.segment<2>(i) = s_team.segment<2>(c);
    P_.block(i, 0, 2, n).setZero();
    P_.block<2, kRobot>(i, o) = C.block<2, kRobot>(c, 0);
    for (int j = 0; j <= k; ++j) {
      P_.block<2, 2>(i, n + 2 * j) = C.block<2, 2>(c, kRobot + 2 * j);
    }
    const LandmarkEstimate& l = own_landmarks[k];
    const int64_t id = next_id_++;
    slot_of_id_[id] = static_cast<int>(landmarks_.size());
    landmarks_.push_back({id, l.known_id, l.sightings, {-x_(i + 1), x_(i)}});
    if (l.known_id != kNoKnownId && !id_of_known_id_.count(l.known_id)) {
      id_of_known_id_[l.known_id] = id;
    }
    changes_.changed.push_back(id);
    if (added) added->emplace_back(l.id, id);
  }
  changes_.all = true;
  return Status::Ok();
}

std::optional<LandmarkEstimate> EkfSlam::landmark(int64_t landmark_id) const {
  const auto it = slot_of_id_.find(landmark_id);
  if (it == slot_of_id_.end()) return std::nullopt;
  const int k = it->second;
  const int i = landmark_base() + 2 * k;
  return LandmarkEstimate{landmarks_[k].id,           landmarks_[k].known_id,
                          x_.segment<2>(i),           LandmarkCovariance(i),
                          LandmarkStatus::kConfirmed, landmarks_[k].sightings};
}

LandmarkChanges EkfSlam::TakeLandmarkChanges() {
  LandmarkChanges changes;
  std::swap(changes, changes_);
  if (changes.all) changes.changed.clear();
  return changes;
}

int64_t EkfSlam::AddLandmark(const RangeBearing& observation) {
  ApplyDeferredMotion();
  const int n = dimension();
  Reserve(n + 2);
  // The landmark from the range less the bias: G_r over the robot block gains dl/db_r.
  Eigen::Matrix<double, 2, 3> G_pose;
  Eigen::Matrix2d G_z;
  const Eigen::Vector2d l = models().sensor->Invert(
      robot(), {observation.range - x_(offset() + kRangeBias), observation.bearing}, &G_pose, &G_z);
  RobotJacobian G_r = RobotJacobian::Zero();
  G_r.leftCols<3>() = G_pose;
  G_r.col(kRangeBias) = -G_z.col(0);
  x_.segment<2>(n) = l;
  // Full cross-covariance with the robot and every landmark: P_l,: = G_r P_r,: (new rows only:
  // they are the lower triangle).
  P_.block(n, 0, 2, n) = G_r * RobotColumns(active_).transpose();
  P_.block<2, 2>(n, n) =
      G_r * robot_covariance_ * G_r.transpose() + G_z * observation.covariance * G_z.transpose();
  if (area_) {  // Its cross-covariance with the rest of the map is G_r P(r, B).
    Eigen::MatrixXd& phi = area_->phi;
    phi.conservativeResize(n + 2, Eigen::NoChange);
    phi.bottomRows<2>() = G_r * phi.middleRows<kRobot>(offset());
  }
  const int64_t id = next_id_++;
  slot_of_id_[id] = static_cast<int>(landmarks_.size());
  landmarks_.push_back({id, observation.known_id, 1, G_pose * rotation_directions_[active_]});
  if (observation.known_id != kNoKnownId) id_of_known_id_[observation.known_id] = id;
  changes_.changed.push_back(id);
  return id;
}

Status EkfSlam::SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) {
  if (!landmarks_.empty()) return Status::FailedPrecondition("the EKF already maps landmarks");
  RSP_RETURN_IF_ERROR(ValidateSavedLandmarks(landmarks));
  ApplyDeferredMotion();
  Reserve(landmark_base() + 2 * static_cast<int>(landmarks.size()));
  for (const LandmarkEstimate& landmark : landmarks) {
    const int i = dimension();
    x_.segment<2>(i) = landmark.position;
    P_.block(i, 0, 2, i).setZero();  // No correlation with the robot or other landmarks.
    P_.block<2, 2>(i, i) = landmark.covariance;
    slot_of_id_[landmark.id] = static_cast<int>(landmarks_.size());
    // A saved map's landmark: its part of the rotation about the origin, as the robot's is.
    landmarks_.push_back({landmark.id,
                          landmark.known_id,
                          landmark.sightings,
                          {-landmark.position.y(), landmark.position.x()}});
    if (landmark.known_id != kNoKnownId) id_of_known_id_[landmark.known_id] = landmark.id;
    next_id_ = std::max(next_id_, landmark.id + 1);
    changes_.changed.push_back(landmark.id);
  }
  return Status::Ok();
}

Status EkfSlam::MergeLandmarks(int64_t keep, int64_t drop) {
  const auto kept = slot_of_id_.find(keep), dropped = slot_of_id_.find(drop);
  if (keep == drop || kept == slot_of_id_.end() || dropped == slot_of_id_.end()) {
    return Status::InvalidArgument("cannot merge landmark " + std::to_string(drop) + " into " +
                                   std::to_string(keep) + ": both must be mapped, and distinct");
  }
  ApplyDeferredMotion();
  const int i = StateIndex(keep), j = StateIndex(drop);
  // H = [0 .. I (keep) .. -I (drop) .. 0]: P H^T is the difference of two column blocks.
  const Eigen::MatrixX2d PHt = LandmarkColumns(i) - LandmarkColumns(j);
  Eigen::Matrix2d S = PHt.middleRows<2>(i) - PHt.middleRows<2>(j);
  constexpr double kFloorM2 = 1e-10;  // (10 um)^2: exact for any map, and S stays PD.
  S = 0.5 * (S + S.transpose()) + kFloorM2 * Eigen::Matrix2d::Identity();
  const Eigen::LLT<Eigen::Matrix2d> llt(S);
  if (llt.info() != Eigen::Success) {
    return Status::FailedPrecondition("the merge's innovation matrix is not positive definite");
  }
  const Eigen::Vector2d nu = x_.segment<2>(j) - x_.segment<2>(i);
  Correct(PHt, llt, nu, [&](const Eigen::MatrixXd& M) -> Eigen::MatrixXd {
    return M.middleRows<2>(i) - M.middleRows<2>(j);
  });
  landmarks_[kept->second].sightings += landmarks_[dropped->second].sightings;
  RemoveLandmark(drop);
  changes_.all = true;
  return Status::Ok();
}

Status EkfSlam::ObservePose(const PoseEstimate& measured) {
  if (!measured.pose.IsFinite() || !measured.covariance.allFinite()) {
    return Status::InvalidArgument("a pose measurement must be finite");
  }
  ApplyDeferredMotion();
  // H = [I3 0 ..]: P H^T is the pose's three columns.
  const int o = offset();
  const Eigen::MatrixX3d PHt = RobotColumns(active_).leftCols<3>();
  Eigen::Matrix3d S = PHt.middleRows<3>(o) + measured.covariance;
  S = 0.5 * (S + S.transpose());
  const Eigen::LLT<Eigen::Matrix3d> llt(S);
  if (llt.info() != Eigen::Success) {
    return Status::InvalidArgument(
        "the pose measurement's innovation matrix is not positive "
        "definite");
  }
  Eigen::Vector3d nu = measured.pose.vector() - x_.segment<3>(o);
  nu(2) = WrapAngle(nu(2));
  Correct(PHt, llt, nu,
          [&](const Eigen::MatrixXd& M) -> Eigen::MatrixXd { return M.middleRows<3>(o); });
  return Status::Ok();
}

void EkfSlam::RemoveLandmark(int64_t landmark_id) {
  const auto it = slot_of_id_.find(landmark_id);
  if (it == slot_of_id_.end()) return;
  ApplyDeferredMotion();
  const int n = dimension();
  const int i = landmark_base() + 2 * it->second;
  const int tail = n - i - 2;
  if (tail > 0) {
    x_.segment(i, tail) = x_.segment(i + 2, tail).eval();
    P_.block(i, 0, tail, n) = P_.block(i + 2, 0, tail, n).eval();
    P_.block(0, i, n - 2, tail) = P_.block(0, i + 2, n - 2, tail).eval();
  }
  if (area_) {
    Eigen::MatrixXd& phi = area_->phi;
    if (tail > 0) phi.middleRows(i, tail) = phi.middleRows(i + 2, tail).eval();
    phi.conservativeResize(n - 2, Eigen::NoChange);
    area_->Recheck(area_->changed);  // A column may have changed in the removed rows only.
  }
  const int slot = it->second;
  // A joined map's landmark may share a known id with the one it is fused into (JoinRobotMap).
  if (const auto known = id_of_known_id_.find(landmarks_[slot].known_id);
      known != id_of_known_id_.end() && known->second == landmark_id) {
    id_of_known_id_.erase(known);
  }
  landmarks_.erase(landmarks_.begin() + slot);
  slot_of_id_.erase(it);
  for (size_t k = slot; k < landmarks_.size(); ++k)
    slot_of_id_[landmarks_[k].id] = static_cast<int>(k);
  changes_.removed.push_back(landmark_id);
}

std::vector<int64_t> EkfSlam::LandmarksNearSensor(double radius) const {
  const Eigen::Vector2d sensor_position =
      robot().TransformPoint(models().sensor->robot_T_sensor().translation());
  const double radius2 = radius * radius;
  std::vector<int64_t> near;
  for (size_t k = 0; k < landmarks_.size(); ++k) {
    if ((x_.segment<2>(landmark_base() + 2 * k) - sensor_position).squaredNorm() <= radius2) {
      near.push_back(landmarks_[k].id);
    }
  }
  return near;
}

std::optional<int64_t> EkfSlam::FindByKnownId(int64_t known_id) const {
  const auto it = id_of_known_id_.find(known_id);
  if (it == id_of_known_id_.end()) return std::nullopt;
  return it->second;
}

LandmarkPrediction EkfSlam::PredictObservation(int64_t landmark_id) const {
  const int i = StateIndex(landmark_id);
  RobotJacobian H_r;
  Eigen::Matrix2d H_l;
  LandmarkPrediction prediction;
  prediction.landmark_id = landmark_id;
  prediction.z_hat = PredictMeasurement(i, &H_r, &H_l);
  const RobotJacobian P_lr = LandmarkRobotCovariance(i);
  prediction.covariance = H_r * robot_covariance_ * H_r.transpose() +
                          H_r * P_lr.transpose() * H_l.transpose() + H_l * P_lr * H_r.transpose() +
                          H_l * LandmarkCovariance(i) * H_l.transpose();
  return prediction;
}

JointPrediction EkfSlam::PredictJointObservation(const std::vector<int64_t>& landmark_ids) const {
  // Only the robot's and these landmarks' rows of P matter: H is zero elsewhere.
  const int n = static_cast<int>(landmark_ids.size());
  std::vector<int> rows;
  for (int r = 0; r < kRobot; ++r) rows.push_back(offset() + r);
  for (const int64_t id : landmark_ids) {
    rows.push_back(StateIndex(id));
    rows.push_back(StateIndex(id) + 1);
  }
  const int m = static_cast<int>(rows.size());
  Eigen::MatrixXd P_sub(m, m);  // P_ holds its lower triangle.
  for (int r = 0; r < m; ++r) {
    for (int c = 0; c < m; ++c) {
      P_sub(r, c) = rows[r] >= rows[c] ? P_(rows[r], rows[c]) : P_(rows[c], rows[r]);
    }
  }
  P_sub.topLeftCorner<kRobot, kRobot>() = robot_covariance_;
  for (int k = 0; k < n; ++k) {  // The landmark-robot blocks with the deferred motion.
    const int row = kRobot + 2 * k;
    P_sub.block<2, kRobot>(row, 0) = LandmarkRobotCovariance(StateIndex(landmark_ids[k]));
    P_sub.block<kRobot, 2>(0, row) = P_sub.block<2, kRobot>(row, 0).transpose();
  }
  JointPrediction prediction;
  prediction.z_hat.resize(2 * n);
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2 * n, m);
  for (int k = 0; k < n; ++k) {
    RobotJacobian H_r;
    Eigen::Matrix2d H_l;
    prediction.z_hat.segment<2>(2 * k) =
        PredictMeasurement(StateIndex(landmark_ids[k]), &H_r, &H_l);
    H.block<2, kRobot>(2 * k, 0) = H_r;
    H.block<2, 2>(2 * k, kRobot + 2 * k) = H_l;
  }
  prediction.covariance = H * P_sub * H.transpose();
  return prediction;
}

size_t EkfSlam::memory_bytes() const {
  // The covariance's capacity dominates: (7 + 2N)^2 doubles, up to 2.25x that after growing.
  return sizeof(double) * (static_cast<size_t>(x_.size()) + static_cast<size_t>(P_.size())) +
         landmarks_.capacity() * sizeof(Landmark) + 2 * slot_of_id_.size() * 32;
}

PoseEstimate EkfSlam::pose() const { return {robot(), robot_covariance_.topLeftCorner<3, 3>()}; }

std::optional<CalibrationEstimate> EkfSlam::calibration() const {
  if (!calibration_.options.any()) return std::nullopt;
  CalibrationEstimate estimate;
  estimate.mean.set_odometry(x_.segment<3>(offset() + kCalibration));
  estimate.mean.range_bias = x_(offset() + kRangeBias);
  estimate.sigma = robot_covariance_.diagonal().tail<4>().cwiseMax(0.0).cwiseSqrt();
  return estimate;
}

bool EkfSlam::InflatePoseCovariance(const Eigen::Matrix3d& added) {
  // Process noise on the pose alone: the landmark cross-covariances stay as they are.
  robot_covariance_.topLeftCorner<3, 3>() += 0.5 * (added + added.transpose());
  if (!motion_deferred_) P_.block<kRobot, kRobot>(offset(), offset()) = robot_covariance_;
  return true;
}

Eigen::MatrixXd EkfSlam::covariance() const {
  const int n = dimension();
  const int o = offset();
  Eigen::MatrixXd P = P_.topLeftCorner(n, n).selfadjointView<Eigen::Lower>();
  P.block<kRobot, kRobot>(o, o) = robot_covariance_;
  if (motion_deferred_ && n > o + kRobot) {  // The selected robot's other rows lag by F.
    const int below = n - o - kRobot;
    P.block(o + kRobot, o, below, kRobot) =
        P.block(o + kRobot, o, below, kRobot) * deferred_F_.transpose();
    P.block(o, o + kRobot, kRobot, below) = P.block(o + kRobot, o, below, kRobot).transpose();
  }
  if (motion_deferred_ && o > 0) {
    P.block(o, 0, kRobot, o) = deferred_F_ * P.block(o, 0, kRobot, o);
    P.block(0, o, o, kRobot) = P.block(o, 0, kRobot, o).transpose();
  }
  return P;
}

Eigen::Matrix2d EkfSlam::LandmarkCovariance(int i) const {
  return P_.block<2, 2>(i, i).selfadjointView<Eigen::Lower>();
}

Eigen::MatrixXd EkfSlam::RobotColumns(int robot) const {
  assert(!motion_deferred_ || dimension() == kRobot);
  // Above the block the columns are stored as its rows (left of the diagonal), as for landmarks.
  const int n = dimension();
  const int o = kRobot * robot;
  Eigen::MatrixXd columns(n, kRobot);
  columns.topRows(o) = P_.block(o, 0, kRobot, o).transpose();
  if (robot == active_) {
    columns.middleRows<kRobot>(o) = robot_covariance_;
  } else {
    columns.middleRows<kRobot>(o) = P_.block<kRobot, kRobot>(o, o).selfadjointView<Eigen::Lower>();
  }
  columns.bottomRows(n - o - kRobot) = P_.block(o + kRobot, o, n - o - kRobot, kRobot);
  return columns;
}

Eigen::MatrixX2d EkfSlam::LandmarkColumns(int i) const {
  // Above row i the columns are stored as rows i and i + 1 (left of the diagonal).
  const int n = dimension();
  Eigen::MatrixX2d columns(n, 2);
  columns.topRows(i) = P_.block(i, 0, 2, i).transpose();
  columns.middleRows<2>(i) = LandmarkCovariance(i);
  columns.bottomRows(n - i - 2) = P_.block(i + 2, i, n - i - 2, 2);
  return columns;
}

std::vector<LandmarkEstimate> EkfSlam::landmarks() const {
  std::vector<LandmarkEstimate> out;
  out.reserve(landmarks_.size());
  for (size_t k = 0; k < landmarks_.size(); ++k) {
    const int i = landmark_base() + 2 * static_cast<int>(k);
    out.push_back({landmarks_[k].id, landmarks_[k].known_id, x_.segment<2>(i),
                   LandmarkCovariance(i), LandmarkStatus::kConfirmed, landmarks_[k].sightings});
  }
  return out;
}

bool EkfSlam::SaveState(StateWriter* out) const {
  // The used part of the state and covariance, and the capacity reserved around it (so that
  // later steps see the same memory layout).
  const int n = dimension();
  out->Put<int64_t>(x_.size());
  out->PutMatrix(x_.head(n));
  out->PutMatrix(P_.topLeftCorner(n, n));
  out->Put<uint64_t>(landmarks_.size());
  for (const Landmark& landmark : landmarks_) {
    out->Put(landmark.id);
    out->Put(landmark.known_id);
    out->Put(landmark.sightings);
    out->PutMatrix(landmark.rotation_direction);
  }
  SaveIdMap(id_of_known_id_, out);
  out->Put(next_id_);
  SaveChanges(changes_, out);
  out->PutMatrix(robot_covariance_);
  out->PutMatrix(deferred_F_);
  out->Put<uint8_t>(motion_deferred_);
  out->Put(skipped_updates_);
  out->PutMatrix(rotation_directions_[0]);
  if (robots_ > 1) {  // A team's (it is loaded into a team of as many robots).
    out->Put<int32_t>(active_);
    for (int r = 1; r < robots_; ++r) out->PutMatrix(rotation_directions_[r]);
  }
  return true;
}

Status EkfSlam::LoadState(StateReader* in) {
  int64_t capacity = 0;
  Eigen::VectorXd x;
  Eigen::MatrixXd P;
  uint64_t count = 0;
  if (!in->Get(&capacity) || !in->GetMatrix(&x) || !in->GetMatrix(&P) ||
      !in->GetCount(&count, 2 * sizeof(int64_t) + sizeof(int) + 2 * sizeof(double))) {
    return in->Error("EKF state");
  }
  const int64_t n = landmark_base() + 2 * static_cast<int64_t>(count);
  if (x.size() != n || P.rows() != n || P.cols() != n || capacity < n) {
    return in->Error("EKF dimensions");
  }
  // Reserve() grows by half from the robots + 2 * 16, but removals (and an area's extraction,
  // ExtractArea) leave more than that: the capacity is bounded as if it had grown to this size,
  // not refused (it holds no values, and a damaged one must not allocate without bound).
  capacity =
      std::min<int64_t>(capacity, std::max<int64_t>(landmark_base() + 2 * 16, 2 * n + kRobot));
  x_ = Eigen::VectorXd::Zero(capacity);
  P_ = Eigen::MatrixXd::Zero(capacity, capacity);
  x_.head(n) = x;
  P_.topLeftCorner(n, n) = P;
  landmarks_.assign(count, {});
  slot_of_id_.clear();
  for (uint64_t k = 0; k < count; ++k) {
    Landmark& landmark = landmarks_[k];
    if (!in->Get(&landmark.id) || !in->Get(&landmark.known_id) || !in->Get(&landmark.sightings) ||
        !in->GetMatrix(&landmark.rotation_direction)) {
      return in->Error("EKF landmarks");
    }
    slot_of_id_[landmark.id] = static_cast<int>(k);
  }
  uint8_t deferred = 0;
  if (!LoadIdMap(in, &id_of_known_id_) || !in->Get(&next_id_) || !LoadChanges(in, &changes_) ||
      !in->GetMatrix(&robot_covariance_) || !in->GetMatrix(&deferred_F_) || !in->Get(&deferred) ||
      !in->Get(&skipped_updates_) || !in->GetMatrix(&rotation_directions_[0])) {
    return in->Error("EKF bookkeeping");
  }
  motion_deferred_ = deferred != 0;
  if (robots_ > 1) {
    int32_t active = 0;
    if (!in->Get(&active) || active < 0 || active >= robots_) return in->Error("EKF team robot");
    active_ = active;
    for (int r = 1; r < robots_; ++r) {
      if (!in->GetMatrix(&rotation_directions_[r])) return in->Error("EKF team directions");
    }
  }
  return Status::Ok();
}

std::unique_ptr<EkfSlam> EkfSlam::ExtractArea(const std::vector<int64_t>& area,
                                              Eigen::MatrixXd* outside) const {
  assert(robots_ == 1 && !motion_deferred_ && !area_);
  // The area in this filter's state order, so that it keeps its order when written back.
  std::vector<int64_t> ids = area;
  std::sort(ids.begin(), ids.end(),
            [&](int64_t a, int64_t b) { return slot_of_id_.at(a) < slot_of_id_.at(b); });
  const std::vector<int> indices = AreaIndices(ids);
  const int m = static_cast<int>(indices.size());
  Eigen::VectorXd x(m);
  Eigen::MatrixXd P(m, m);
  for (int r = 0; r < m; ++r) {
    x(r) = x_(indices[r]);
    for (int c = 0; c <= r; ++c) P(r, c) = P_(indices[r], indices[c]);
  }
  *outside = ColumnsOf(ids);
  return NextArea(ids, *this, x, P);
}

std::vector<int> EkfSlam::AreaIndices(const std::vector<int64_t>& ids) const {
  std::vector<int> indices;
  for (int r = 0; r < kRobot; ++r) indices.push_back(r);
  for (const int64_t id : ids) {
    indices.push_back(StateIndex(id));
    indices.push_back(StateIndex(id) + 1);
  }
  return indices;
}

Eigen::MatrixXd EkfSlam::CovarianceColumns(const std::vector<int>& columns) const {
  assert(!motion_deferred_);
  const int n = dimension();
  const int m = static_cast<int>(columns.size());
  Eigen::MatrixXd out(n, m);
  // Column j below the diagonal; above it, row j: read by P_'s columns (the rows of all the
  // columns at once, a few cache lines each) rather than along each row (a page per entry).
  int last = 0;
  for (int c = 0; c < m; ++c) {
    const int j = columns[c];
    out.col(c).tail(n - j) = P_.col(j).segment(j, n - j);
    last = std::max(last, j);
  }
  for (int b = 0; b < last; ++b) {
    for (int c = 0; c < m; ++c) {
      if (columns[c] > b) out(b, c) = P_(columns[c], b);
    }
  }
  return out;
}

Eigen::MatrixXd EkfSlam::CovarianceBlock(const std::vector<int>& rows,
                                         const std::vector<int>& columns) const {
  assert(!motion_deferred_);
  Eigen::MatrixXd out(rows.size(), columns.size());
  for (size_t r = 0; r < rows.size(); ++r) {
    for (size_t c = 0; c < columns.size(); ++c) {
      out(r, c) = rows[r] >= columns[c] ? P_(rows[r], columns[c]) : P_(columns[c], rows[r]);
    }
  }
  return out;
}

Eigen::MatrixXd EkfSlam::ColumnsOf(const std::vector<int64_t>& area) const {
  const std::vector<int> indices = AreaIndices(area);
  Eigen::MatrixXd C = CovarianceColumns(indices);
  for (const int i : indices) C.row(i).setZero();
  return C;
}

std::unique_ptr<EkfSlam> EkfSlam::NextArea(const std::vector<int64_t>& ids, const EkfSlam& rest,
                                           const Eigen::VectorXd& x,
                                           const Eigen::MatrixXd& P) const {
  const RobotModels& robot_models = models_[0];
  auto local = std::make_unique<EkfSlam>(
      PoseEstimate{Pose2::FromVector(x.head<3>()), Eigen::Matrix3d::Identity()},
      robot_models.motion, robot_models.noise, *robot_models.sensor, calibration_, options_);
  local->models_ = models_;
  const int m = static_cast<int>(x.size());
  local->x_ = Eigen::VectorXd::Zero(0);
  local->P_.resize(0, 0);
  local->Reserve(m + 2 * 16);
  local->x_.head(m) = x;
  for (int c = 0; c < m; ++c) local->P_.col(c).segment(c, m - c) = P.col(c).segment(c, m - c);
  local->landmarks_.clear();
  local->slot_of_id_.clear();
  for (const int64_t id : ids) {
    const EkfSlam& source = has_landmark(id) ? *this : rest;
    const Landmark& landmark = source.landmarks_[source.slot_of_id_.at(id)];
    local->slot_of_id_[id] = static_cast<int>(local->landmarks_.size());
    local->landmarks_.push_back(landmark);
    if (landmark.known_id == kNoKnownId) continue;
    const auto known = source.id_of_known_id_.find(landmark.known_id);
    if (known != source.id_of_known_id_.end() && known->second == id) {
      local->id_of_known_id_[landmark.known_id] = id;
    }
  }
  local->next_id_ = next_id_;
  local->robot_covariance_ = P.topLeftCorner<kRobot, kRobot>().selfadjointView<Eigen::Lower>();
  local->rotation_directions_ = rotation_directions_;
  AreaLedger ledger;
  ledger.ids = ids;
  ledger.phi = Eigen::MatrixXd::Identity(m, m);
  ledger.psi = Eigen::MatrixXd::Zero(m, m);
  ledger.theta = Eigen::VectorXd::Zero(m);
  for (int j = 0; j < kRobot; ++j) ledger.changed.push_back(j);
  local->area_ = std::move(ledger);
  return local;
}

void EkfSlam::AreaLedger::Recheck(const std::vector<int>& columns) {
  std::vector<bool> is_changed(phi.cols(), false);
  for (const int j : changed) is_changed[j] = true;
  for (const int j : columns) {
    const auto column = phi.col(j);
    const int nonzeros = static_cast<int>((column.array() != 0.0).count());
    const bool as_extracted = theta(j) == 0.0 && psi.col(j).isZero(0.0) &&
                              (nonzeros == 0 || (nonzeros == 1 && column.sum() == 1.0));
    is_changed[j] = j < kRobot || !as_extracted;
  }
  changed.clear();
  for (int j = 0; j < static_cast<int>(is_changed.size()); ++j) {
    if (is_changed[j]) changed.push_back(j);
  }
}

void EkfSlam::AbsorbArea(const EkfSlam& area, const Eigen::MatrixXd& outside,
                         const std::vector<int64_t>& removed_outside) {
  assert(area.area_ && robots_ == 1 && !area.motion_deferred_);
  const AreaLedger& ledger = *area.area_;
  const Eigen::MatrixXd& C = outside;  // Zero on the area's own rows: they stay as they are.
  const int n = dimension();
  // The rest of the map, from the ledger's changed columns (the others add exact zeros).
  const std::vector<int>& changed = ledger.changed;
  const Eigen::MatrixXd C_changed = C(Eigen::all, changed);
  x_.head(n) += ledger.Moved(C);
  {
    auto P = P_.topLeftCorner(n, n);
    LowerDowndate(P, C_changed * ledger.psi(changed, changed), C_changed);
  }
  // The area's states as they are now in this filter's rows: the robot, its landmarks where they
  // are, those it added after the last.
  const int m = area.dimension();
  std::vector<int> row_of(m);  // The area filter's state row -> this filter's.
  std::vector<size_t> added;   // Slots (in the area filter) of the landmarks it added.
  for (int r = 0; r < kRobot; ++r) row_of[r] = r;
  int end = n;
  for (size_t k = 0; k < area.landmarks_.size(); ++k) {
    const auto it = slot_of_id_.find(area.landmarks_[k].id);
    int row = end;
    if (it != slot_of_id_.end()) {
      row = landmark_base() + 2 * it->second;
    } else {
      added.push_back(k);
      end += 2;
    }
    row_of[kRobot + 2 * k] = row;
    row_of[kRobot + 2 * k + 1] = row + 1;
  }
  assert(std::is_sorted(row_of.begin(), row_of.end()));
  Reserve(end);
  // P(B, area now) = C phi^T, n x m; an unchanged column of phi is a unit column (or zero).
  Eigen::MatrixXd cross = C_changed * ledger.phi(Eigen::all, changed).transpose();
  for (int j = 0, next = 0; j < static_cast<int>(ledger.phi.cols()); ++j) {
    if (next < static_cast<int>(changed.size()) && changed[next] == j) {
      ++next;
      continue;
    }
    Eigen::Index row;
    if (ledger.phi.col(j).cwiseAbs().maxCoeff(&row) != 0.0) cross.col(row) += C.col(j);
  }
  for (int r = 0; r < m; ++r) {
    const int g = row_of[r];
    if (g >= n) {
      P_.block(g, 0, 1, n) = cross.col(r).transpose();
    } else {
      P_.block(g, 0, 1, g) = cross.col(r).head(g).transpose();
      P_.col(g).segment(g + 1, n - g - 1) = cross.col(r).segment(g + 1, n - g - 1);
    }
  }
  // row_of grows with r (the area keeps this filter's order, added landmarks come last), so the
  // area's lower triangle lands in this one's.
  for (int r = 0; r < m; ++r) {
    x_(row_of[r]) = area.x_(r);
    for (int c = 0; c <= r; ++c) P_(row_of[r], row_of[c]) = area.P_(r, c);
  }
  // Bookkeeping: sightings, the added landmarks, identities, the robot's rotation direction.
  for (const Landmark& landmark : area.landmarks_) {
    if (const auto it = slot_of_id_.find(landmark.id); it != slot_of_id_.end()) {
      landmarks_[it->second].sightings = landmark.sightings;
    }
  }
  for (const size_t k : added) {
    slot_of_id_[area.landmarks_[k].id] = static_cast<int>(landmarks_.size());
    landmarks_.push_back(area.landmarks_[k]);
  }
  for (const auto& [known, id] : area.id_of_known_id_) id_of_known_id_[known] = id;
  next_id_ = area.next_id_;
  skipped_updates_ += area.skipped_updates_;
  rotation_directions_ = area.rotation_directions_;
  robot_covariance_ = P_.block<kRobot, kRobot>(0, 0).selfadjointView<Eigen::Lower>();
  // Landmarks the area removed (or merged away), and those removed outside it meanwhile.
  std::vector<int64_t> removed = removed_outside;
  for (const int64_t id : ledger.ids) {
    if (!area.slot_of_id_.count(id)) removed.push_back(id);
  }
  for (const int64_t id : removed) RemoveLandmark(id);
  changes_ = {};
}

std::vector<int64_t> EkfSlam::landmark_ids() const {
  std::vector<int64_t> ids;
  ids.reserve(landmarks_.size());
  for (const Landmark& landmark : landmarks_) ids.push_back(landmark.id);
  return ids;
}

Eigen::MatrixXd EkfSlam::AreaRows(const std::vector<int>& rows) const {
  const Eigen::MatrixXd& phi = area_->phi;
  Eigen::MatrixXd out(rows.size(), phi.cols());
  const int o = offset();
  for (size_t k = 0; k < rows.size(); ++k) {
    const int r = rows[k];
    if (motion_deferred_ && r >= o && r < o + kRobot) {
      out.row(k) = deferred_F_.row(r - o) * phi.middleRows<kRobot>(o);
    } else {
      out.row(k) = phi.row(r);
    }
  }
  return out;
}

Eigen::MatrixXd EkfSlam::CovarianceOf(const std::vector<int>& rows) const {
  const int m = static_cast<int>(rows.size());
  const int o = offset();
  Eigen::MatrixXd P(m, m);
  auto robot_row = [&](int i) { return i >= o && i < o + kRobot; };
  for (int r = 0; r < m; ++r) {
    for (int c = 0; c <= r; ++c) {
      const int i = std::max(rows[r], rows[c]), j = std::min(rows[r], rows[c]);
      double value = P_(i, j);
      if (robot_row(i) && robot_row(j)) {
        value = robot_covariance_(i - o, j - o);
      } else if (motion_deferred_ && (robot_row(i) || robot_row(j))) {
        // One robot state, one not: the stored value lags the deferred motion.
        const int robot_state = robot_row(i) ? i : j, other = robot_row(i) ? j : i;
        Eigen::Matrix<double, 1, kRobot> stored;
        for (int k = 0; k < kRobot; ++k) {
          stored(k) = other > o + k ? P_(other, o + k) : P_(o + k, other);
        }
        value = stored.dot(deferred_F_.row(robot_state - o));
      }
      P(r, c) = P(c, r) = value;
    }
  }
  return P;
}

JointPrediction EkfSlam::PredictPoints(const std::vector<Eigen::Vector2d>& positions,
                                       const std::vector<Eigen::Vector2d>& directions,
                                       const Eigen::MatrixXd& covariance) const {
  const int n = static_cast<int>(positions.size());
  JointPrediction prediction;
  prediction.z_hat.resize(2 * n);
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2 * n, kRobot + 2 * n);
  for (int k = 0; k < n; ++k) {
    RobotJacobian H_r;
    Eigen::Matrix2d H_l;
    prediction.z_hat.segment<2>(2 * k) = PredictPoint(positions[k], directions[k], &H_r, &H_l);
    H.block<2, kRobot>(2 * k, 0) = H_r;
    H.block<2, 2>(2 * k, kRobot + 2 * k) = H_l;
  }
  prediction.covariance = H * covariance * H.transpose();
  return prediction;
}

void EkfSlam::SaveArea(StateWriter* out) const {
  const AreaLedger& ledger = *area_;
  out->Put<uint64_t>(ledger.ids.size());
  for (const int64_t id : ledger.ids) out->Put(id);
  out->PutMatrix(ledger.phi);
  out->PutMatrix(ledger.psi);
  out->PutMatrix(ledger.theta);
}

bool EkfSlam::LoadArea(StateReader* in) {
  AreaLedger ledger;
  uint64_t count = 0;
  if (!in->GetCount(&count, sizeof(int64_t))) return false;
  ledger.ids.resize(count);
  for (int64_t& id : ledger.ids) {
    if (!in->Get(&id)) return false;
  }
  if (!in->GetMatrix(&ledger.phi) || !in->GetMatrix(&ledger.psi) || !in->GetMatrix(&ledger.theta)) {
    return false;
  }
  const int64_t m = kRobot + 2 * static_cast<int64_t>(count);
  if (ledger.phi.rows() != dimension() || ledger.phi.cols() != m || ledger.psi.rows() != m ||
      ledger.psi.cols() != m || ledger.theta.size() != m) {
    return false;
  }
  std::vector<int> columns(m);
  std::iota(columns.begin(), columns.end(), 0);
  ledger.Recheck(columns);
  area_ = std::move(ledger);
  return true;
}

}  // namespace rsp::core
