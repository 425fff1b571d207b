#ifndef RSP_CORE_FILTER_TEAM_MEMBER_H_
#define RSP_CORE_FILTER_TEAM_MEMBER_H_

#include <memory>
#include <optional>
#include <vector>

#include "core/filter/team_filter.h"

namespace rsp::core {

// One robot's view of a team's shared filter (the EKF's robot blocks, the smoother's chains):
// every call selects the robot, then forwards. A
// robot's pipeline (its clock, association, map maintenance and health) runs on it unchanged,
// while the estimate, map and correlations are the team's. Selecting changes which robot's
// motion is deferred, not the estimate, so the const queries select too. A view holds no state
// of its own: the shared filter is saved once, by TeamPipeline::SaveState.
class TeamMember : public SlamFilter {
 public:
  TeamMember(std::shared_ptr<TeamFilter> team, int robot) : team_(std::move(team)), robot_(robot) {}

  void SetTime(double time) override { Selected().SetTime(time); }
  void Predict(const Increment& increment, double dt) override {
    Selected().Predict(increment, dt);
  }
  Status Update(const std::vector<RangeBearing>& observations,
                const std::vector<Match>& matches) override {
    return Selected().Update(observations, matches);
  }
  int64_t AddLandmark(const RangeBearing& observation) override {
    return Selected().AddLandmark(observation);
  }
  void RemoveLandmark(int64_t landmark_id) override { Selected().RemoveLandmark(landmark_id); }
  Status MergeLandmarks(int64_t keep, int64_t drop) override {
    return Selected().MergeLandmarks(keep, drop);
  }
  bool merges_landmarks() const override { return true; }
  Status ObservePose(const PoseEstimate& measured) override {
    return Selected().ObservePose(measured);
  }
  Status ResetPose(const PoseEstimate&) override {
    return Status::FailedPrecondition("a team robot's pose is correlated with the shared map");
  }

  std::vector<int64_t> LandmarksNearSensor(double radius) const override {
    return Selected().LandmarksNearSensor(radius);
  }
  std::optional<int64_t> FindByKnownId(int64_t known_id) const override {
    return team_->FindByKnownId(known_id);
  }
  LandmarkPrediction PredictObservation(int64_t landmark_id) const override {
    return Selected().PredictObservation(landmark_id);
  }
  JointPrediction PredictJointObservation(const std::vector<int64_t>& ids) const override {
    return Selected().PredictJointObservation(ids);
  }

  PoseEstimate pose() const override { return team_->robot_pose(robot_); }
  std::vector<LandmarkEstimate> landmarks() const override { return team_->landmarks(); }
  std::optional<LandmarkEstimate> landmark(int64_t landmark_id) const override {
    return team_->landmark(landmark_id);
  }
  int landmark_count() const override { return team_->landmark_count(); }
  LandmarkChanges TakeLandmarkChanges() override { return team_->TakeLandmarkChanges(); }
  int robot_count() const override { return team_->robot_count(); }
  int64_t skipped_updates() const override { return team_->skipped_updates(); }
  size_t memory_bytes() const override { return team_->memory_bytes(); }
  std::optional<CalibrationEstimate> calibration() const override {
    return Selected().calibration();
  }
  bool InflatePoseCovariance(const Eigen::Matrix3d& added) override {
    return Selected().InflatePoseCovariance(added);
  }
  bool SaveState(StateWriter*) const override { return true; }
  Status LoadState(StateReader*) override { return Status::Ok(); }

 private:
  TeamFilter& Selected() const {
    team_->SelectRobot(robot_);
    return *team_;
  }

  std::shared_ptr<TeamFilter> team_;
  int robot_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_TEAM_MEMBER_H_
