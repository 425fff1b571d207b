#ifndef RSP_CORE_FILTER_COMPRESSED_EKF_H_
#define RSP_CORE_FILTER_COMPRESSED_EKF_H_

#include <Eigen/Core>
#include <future>
#include <memory>
#include <optional>
#include <unordered_map>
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
// can, a global update brings B up to date in one O(N^2 t) pass (EkfSlam::AbsorbArea; t the
// states the area saw) and a new area starts around the sensor.
// A correction that names a landmark of B (a long-range or revisit match) starts a new area
// that holds it first, so every update stays within the area: the estimate equals the full
// EKF's after every global update (to rounding). Between them a landmark of B is read exactly
// from the ledger (its mean O(n_A), its covariance O(n_A^2)); watchers hear of B's moves at the
// global update. One robot; no observability constraint (its projected Jacobian spans every
// landmark, so no update would stay within an area).
// The global update on leaving an area runs in the background: the new area starts at once from
// the exact current estimate (its states alone, O(n_A^2 n_A')), and a second thread writes the
// old area back into the whole map. Meanwhile the rest's reads come from the old area's ledger
// and copies taken before the pass (Pending); the rest's covariance, the whole map and the next
// global update wait for the pass. A snapshot waits for it too and from then on reads the rest
// from the whole map (the same values to rounding), as the restored filter does: a restore goes
// on bit for bit as the session that saved it.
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
  ~CompressedEkf() override;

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

  // The global update now, on this thread, and a new area around the robot: afterwards whole()
  // is the full EKF's estimate.
  void Synchronize();
  // Waits for a global update running in the background: afterwards whole() is the full EKF's
  // estimate as of the last global update.
  void WaitForGlobalUpdate() const;
  const EkfSlam& whole() const { return whole_; }  // After WaitForGlobalUpdate or Synchronize.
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
    int64_t known_id = kNoKnownId;
    Eigen::Vector2d direction = Eigen::Vector2d::Zero();  // Its rotation direction.
    // While a pass runs: its state index in the map before the pass, or in the old area.
    int old_row = -1;
    int area_row = -1;
  };

  // A global update running in the background, and what the rest's reads need meanwhile: C' =
  // P(:, area) after the update, row by row, from the old area (A) and its ledger. For a landmark
  // l of the old rest B: C'(l, j) = C(l) phi(j)^T for a state j of A, S(l, j) - C(l) psi C(j)^T
  // for j of B (S = P before the update); for l of A: P_A(l, j), phi(l) C(j)^T.
  struct Pending {
    std::unique_ptr<EkfSlam> area;               // The old area as it ended (read by both threads).
    Eigen::MatrixXd columns;                     // Its C, in the rows of the map before the pass.
    std::vector<int> area_columns, area_rows;    // The new area's states of A: where in A.
    std::vector<int> stale_columns, stale_rows;  // Those of B: where in the map before.
    Eigen::MatrixXd phi_area;                    // phi(area_rows).
    Eigen::MatrixXd c_stale;                     // C(stale_rows).
    Eigen::MatrixXd psi_c_stale;                 // psi C(stale_rows)^T.
    Eigen::MatrixXd stale;                       // S(:, stale_rows), by the pass's thread:
    std::future<void> stale_copied;              // read it after this;
    // S's rows of the rest near the area, copied before the pass: read without waiting.
    std::unordered_map<int64_t, Eigen::Matrix<double, 2, Eigen::Dynamic>> near_stale;
    std::future<Eigen::MatrixXd> pass;             // Gives C' from the whole map.
    std::optional<Eigen::MatrixXd> next_columns;   // C', once the pass is done.
    std::vector<LandmarkEstimate> rest_estimates;  // The rest's, after the pass (by it).
    bool published = false;                        // The rest's estimates given to watchers.
    std::unordered_map<int64_t, Eigen::Matrix<double, 2, Eigen::Dynamic>> rows;  // C' read.
  };

  Eigen::Vector2d SensorPosition() const;
  bool InArea(int64_t id) const { return area_->has_landmark(id); }
  const std::vector<int>& changed_columns() const { return area_->area_ledger().changed; }
  const Outside* FindOutside(int64_t id) const;
  // Starts an area around the sensor from the whole map (up to date) that also holds `also`.
  void StartAreaFromWhole(const std::vector<int64_t>& also);
  void EnterArea(const std::vector<int64_t>& ids);  // Exactly these, with the rest's bookkeeping.
  // The rest's bookkeeping for the area's ids (its ledger's) from the whole map, up to date.
  void DeriveOutside();
  void AbsorbNow();  // The global update on this thread.
  // The global update in the background and a new area around the sensor, also holding `also`.
  void GlobalUpdate(const std::vector<int64_t>& also);
  // Waits for the pass, and reads the rest from the whole map again (no Pending).
  void Settle();
  void PollPass();     // Takes the pass's result if it is done.
  void PublishRest();  // The rest's estimates after the pass, to watchers, once.
  // C' = P(l, area) of a landmark of the rest, 2 x n_A.
  Eigen::Matrix<double, 2, Eigen::Dynamic> OutsideRow(const Outside& l) const;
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

  EkfSlam whole_;  // The whole map, as of the last global update (being written by a pass).
  std::unique_ptr<EkfSlam> area_;
  // C = P(:, area) at the area's start, its own rows zero (empty while a pass is pending).
  Eigen::MatrixXd outside_;
  Eigen::MatrixXd area_start_covariance_;  // P_AA(0).
  double moved_bound_ = 0.0;               // sqrt(theta^T P_AA(0) theta).
  std::vector<Outside> outside_landmarks_;
  std::unordered_map<int64_t, size_t> outside_index_;
  std::vector<int64_t> removed_outside_;
  Eigen::Vector2d center_ = Eigen::Vector2d::Zero();  // The sensor where the area started.
  double area_radius_m_;
  double background_pass_flops_;
  double view_m_;  // The laser's max range plus the view margin.
  double safe_distance_m_ = 0.0;
  Eigen::Vector2d sensor_offset_;                       // The sensor in the robot frame.
  std::unordered_map<int64_t, int64_t> outside_known_;  // Known id -> id, in the rest.
  LandmarkChanges changes_;
  int64_t global_updates_ = 0;
  int64_t whole_skipped_ = 0;  // The whole map's skipped updates, as after the pending pass.
  size_t whole_bytes_ = 0;
  // Last: it goes first, waiting for a pass that writes whole_.
  mutable std::unique_ptr<Pending> pending_;
  std::unique_ptr<Pending> retired_;  // The last one, for the next pass to free.
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_COMPRESSED_EKF_H_
