#ifndef RSP_CORE_FILTER_COMPRESSED_EKF_H_
#define RSP_CORE_FILTER_COMPRESSED_EKF_H_

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <unordered_set>
#include <vector>

#include "core/filter/ekf_slam.h"

namespace rsp::core {

// The compressed EKF (Guivant & Nebot 2001): the full EKF's estimate, at the cost of the local
// area between global updates. The map is split into the area A (the robot and the landmarks
// within the area radius of the sensor when the area was entered) and the rest B. While the
// sensor's view (the laser's range plus the view margin) stays within the area's disc and
// reaches no landmark of B, every
// prediction and correction touches A alone (an EkfSlam of A, O(n_A^2) per scan), and the
// effect on B is accumulated in its ledger (phi, psi, theta: EkfSlam::AreaLedger). When one
// can, a global update brings B up to date in one O(N^2 n_A) pass (EkfSlam::AbsorbArea) and a
// new area starts around the sensor.
// A correction that names a landmark of B (a long-range or revisit match) starts a new area
// that holds it first, so every update stays within the area: the estimate equals the full
// EKF's after every global update (to rounding). Between them a landmark of B is read exactly
// from the ledger (its mean O(n_A), its covariance O(n_A^2)); watchers hear of B's moves at the
// global update. One robot; no observability constraint (its projected Jacobian spans every
// landmark, so no update would stay within an area).
class CompressedEkf : public SlamFilter {
 public:
  CompressedEkf(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
                const MotionNoiseOptions& noise, const ObservationModel& sensor,
                const CalibrationSetup& calibration, const EkfOptions& options,
                double laser_max_range_m);

  void Predict(const Increment& increment, double dt) override;
  Status Update(const std::vector<RangeBearing>& observations,
                const std::vector<Match>& matches) override;
  int64_t AddLandmark(const RangeBearing& observation) override;
  void RemoveLandmark(int64_t landmark_id) override;
  Status MergeLandmarks(int64_t keep, int64_t drop) override;
  bool merges_landmarks() const override { return true; }
  Status ObservePose(const PoseEstimate& measured) override;
  Status SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) override;
  void Finish() override { Synchronize(); }

  std::vector<int64_t> LandmarksNearSensor(double radius) const override;
  std::optional<int64_t> FindByKnownId(int64_t known_id) const override;
  LandmarkPrediction PredictObservation(int64_t landmark_id) const override;
  JointPrediction PredictJointObservation(const std::vector<int64_t>& landmark_ids) const override;

  PoseEstimate pose() const override { return area_->pose(); }
  std::vector<LandmarkEstimate> landmarks() const override;
  std::optional<LandmarkEstimate> landmark(int64_t landmark_id) const override;
  int landmark_count() const override;
  LandmarkChanges TakeLandmarkChanges() override;
  int64_t skipped_updates() const override;
  std::optional<CalibrationEstimate> calibration() const override { return area_->calibration(); }
  bool InflatePoseCovariance(const Eigen::Matrix3d& added) override;
  size_t memory_bytes() const override;
  bool SaveState(StateWriter* out) const override;
  Status LoadState(StateReader* in) override;

  // The global update now, and a new area around the robot: afterwards whole() is the full
  // EKF's estimate.
  void Synchronize();
  const EkfSlam& whole() const { return whole_; }  // Up to date after Synchronize.
  int64_t global_updates() const { return global_updates_; }
  int area_landmark_count() const { return area_->landmark_count(); }

 private:
  // A landmark of B as of the area's start: where its ledger reads it.
  struct Outside {
    int64_t id;
    int row;                   // Its state index in whole_ (and its rows of outside_).
    Eigen::Vector2d position;  // Its mean when the area started.
    // The sqrt of its covariance's largest eigenvalue then: its mean moves at most
    // sigma sqrt(theta^T P_AA(0) theta) within the area (Cauchy-Schwarz on the joint covariance).
    double sigma;
    bool removed = false;
  };

  Eigen::Vector2d SensorPosition() const;
  bool InArea(int64_t id) const { return area_->has_landmark(id); }
  const Outside* FindOutside(int64_t id) const;
  // Starts an area around the sensor that also holds `also` (landmarks of B).
  void StartArea(const std::vector<int64_t>& also);
  void EnterArea(const std::vector<int64_t>& ids);  // Exactly these, with the rest's bookkeeping.
  void EndArea();                                   // The global update.
  // After the area's estimate moved: the bound on how far B's means moved, and how far the
  // sensor may go from center_ before a landmark of B could be in view.
  void AfterCorrection();
  void SwitchIfLeft();
  // Makes every named landmark one of the area's (a new area when one is of B).
  void EnsureInArea(const std::vector<int64_t>& ids);
  Eigen::Vector2d OutsidePosition(const Outside& l) const;
  // The current mean and covariance of (the robot block, the named landmarks' x y), exact.
  Eigen::MatrixXd CurrentCovariance(const std::vector<int64_t>& ids,
                                    std::vector<Eigen::Vector2d>* positions,
                                    std::vector<Eigen::Vector2d>* directions) const;

  EkfSlam whole_;  // The whole map, as of the last global update.
  std::unique_ptr<EkfSlam> area_;
  Eigen::MatrixXd outside_;                // C = P(:, area) at the area's start, its own rows zero.
  Eigen::MatrixXd area_start_covariance_;  // P_AA(0).
  double moved_bound_ = 0.0;               // sqrt(theta^T P_AA(0) theta).
  std::vector<Outside> outside_landmarks_;
  std::unordered_map<int64_t, size_t> outside_index_;
  std::vector<int64_t> removed_outside_;
  Eigen::Vector2d center_ = Eigen::Vector2d::Zero();  // The sensor where the area started.
  double area_radius_m_;
  double view_m_;  // The laser's max range plus the view margin.
  double safe_distance_m_ = 0.0;
  Eigen::Vector2d sensor_offset_;  // The sensor in the robot frame.
  LandmarkChanges changes_;
  int64_t global_updates_ = 0;
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_COMPRESSED_EKF_H_
