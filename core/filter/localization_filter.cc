#include "core/filter/localization_filter.h"

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <utility>

#include "core/common/angle.h"

namespace rsp::core {

LocalizationFilter::LocalizationFilter(const PoseEstimate& initial,
                                       std::shared_ptr<const MotionModel> motion_model,
                                       const MotionNoiseOptions& noise,
                                       const ObservationModel& sensor, double grid_cell_m)
    : CatalogFilter(sensor, grid_cell_m),
      motion_model_(std::move(motion_model)),
      noise_(noise),
      sensor_(sensor.Clone()) {
  pose_ = {initial.pose, initial.covariance};
}

void LocalizationFilter::Predict(const Increment& increment, double dt) {
  const MotionStep step = motion_model_->Apply(pose_.mean, increment);
  pose_.covariance = step.J_pose * pose_.covariance * step.J_pose.transpose() +
                     ProcessNoise(step, increment, dt, noise_);
  pose_.mean = step.pose;
}

Status LocalizationFilter::Update(const std::vector<RangeBearing>& observations,
                                  const std::vector<Match>& matches) {
  RSP_RETURN_IF_ERROR(
      CheckMatches(observations, matches, [&](int64_t id) { return catalog_.Contains(id); }));
  if (matches.empty()) return Status::Ok();
  // One batched update of the pose: H (2m x 3) stacks each observation's robot Jacobian; the
  // fixed landmarks' uncertainty adds to each observation's own noise, block by block.
  const int m = 2 * static_cast<int>(matches.size());
  Eigen::MatrixXd H(m, 3);
  Eigen::VectorXd nu(m);
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(m, m);
  for (size_t j = 0; j < matches.size(); ++j) {
    const RangeBearing& z = observations[matches[j].observation];
    const LandmarkEstimate landmark = *catalog_.Estimate(matches[j].landmark_id);
    Eigen::Matrix<double, 2, 3> H_robot;
    Eigen::Matrix2d H_landmark;
    const Eigen::Vector2d z_hat =
        sensor_->Predict(pose_.mean, landmark.position, &H_robot, &H_landmark);
    H.middleRows<2>(2 * j) = H_robot;
    nu.segment<2>(2 * j) << z.range - z_hat.x(), WrapAngle(z.bearing - z_hat.y());
    S.block<2, 2>(2 * j, 2 * j) =
        z.covariance + H_landmark * landmark.covariance * H_landmark.transpose();
  }
  S += H * pose_.covariance * H.transpose();
  S = 0.5 * (S + S.transpose());
  const Eigen::LLT<Eigen::MatrixXd> llt(S);
  if (llt.info() != Eigen::Success) {
    ++skipped_updates_;
    return Status::Ok();
  }
  const Eigen::MatrixXd PHt = pose_.covariance * H.transpose();
  const Eigen::Vector3d dx = PHt * llt.solve(nu);
  pose_.mean = Pose2::FromVector(pose_.mean.vector() + dx);
  pose_.mean.theta = WrapAngle(pose_.mean.theta);
  const Eigen::MatrixXd W = llt.matrixL().solve(PHt.transpose());  // P -= W^T W = K S K^T.
  Eigen::Matrix3d P = pose_.covariance - W.transpose() * W;
  pose_.covariance = 0.5 * (P + P.transpose());
  return Status::Ok();
}

int64_t LocalizationFilter::AddLandmark(const RangeBearing& observation) {
  Eigen::Matrix<double, 2, 3> G_r;
  Eigen::Matrix2d G_z;
  const Eigen::Vector2d l =
      sensor_->Invert(pose_.mean, {observation.range, observation.bearing}, &G_r, &G_z);
  return catalog_.Add(observation.known_id,
                      {l, G_r * pose_.covariance * G_r.transpose() +
                              G_z * observation.covariance * G_z.transpose()});
}

Status LocalizationFilter::SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) {
  if (catalog_.size() > 0) return Status::FailedPrecondition("the map is already loaded");
  RSP_RETURN_IF_ERROR(ValidateSavedLandmarks(landmarks));
  for (const LandmarkEstimate& landmark : landmarks) {
    catalog_.Insert(landmark, {landmark.position, landmark.covariance});
  }
  return Status::Ok();
}

Status LocalizationFilter::ResetPose(const PoseEstimate& pose) {
  if (!pose.pose.IsFinite() || !pose.covariance.allFinite()) {
    return Status::InvalidArgument("pose or covariance is not finite");
  }
  pose_ = {pose.pose, pose.covariance};
  return Status::Ok();
}

size_t LocalizationFilter::memory_bytes() const {
  return sizeof(*this) + static_cast<size_t>(catalog_.size()) * 160;  // Entry, id maps, grid.
}

bool LocalizationFilter::SaveState(StateWriter* out) const {
  SaveCatalog(out);
  out->Put(skipped_updates_);
  return true;
}

Status LocalizationFilter::LoadState(StateReader* in) {
  if (!LoadCatalog(in) || !in->Get(&skipped_updates_)) return in->Error("localization filter");
  return Status::Ok();
}

}  // namespace rsp::core
