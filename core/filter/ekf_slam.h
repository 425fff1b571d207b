#ifndef RSP_CORE_FILTER_EKF_SLAM_H_
#define RSP_CORE_FILTER_EKF_SLAM_H_

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <unordered_map>
#include <vector>

#include "core/filter/team_filter.h"
#include "core/motion/motion_model.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

// The EKF's own options.
struct EkfOptions {
  // Observability constraint (Huang, Mourikis & Roumeliotis 2010, in the projection form): an
  // EKF linearised at its latest estimates gains information about the global heading, which
  // nothing measures, and so turns its map. N = (the two translations, the rotation) spans the
  // directions no measurement can see: the robot's rotation direction n_r starts at (-y0, x0, 1)
  // (0 for c and b_r) and follows the motion Jacobians (n_r' = J_pose n_r); a landmark's is
  // G_pose n_r when it is added. Each measurement's Jacobian over (pose, landmark) is projected
  // onto what N leaves: H* = H - H N (N^T N)^-1 N^T, so H* N = 0. It is applied while the
  // robot's heading sigma is below this (rad): with more, linearising about estimates that far
  // off fails (MRCLAM's blind starts), and the plain update is used. 0: off.
  double observability_constraint_heading_sigma_rad = 0.0;

  // The compressed EKF (core/filter/compressed_ekf.h): updates within a local area of the map,
  // the rest brought up to date when the robot leaves it. Exact: the same estimate as the full
  // EKF after every global update.
  struct Compressed {
    bool enabled = false;
    // The area: the landmarks within this of the sensor when it is entered, m (0: three times
    // the laser's max range). A larger area costs O(n_A^2) a scan and is left less often.
    double area_radius_m = 0.0;
    // A new area starts when a landmark outside it could be within the laser's max range plus
    // this of the sensor, m: so every landmark in view is the area's.
    double view_margin_m = 0.5;
    // A global update whose pass costs more than this (N^2 t multiply-adds, N the states and t
    // the ledger's changed columns) runs in the background; a smaller one on the session's thread,
    // where it is cheaper than a thread and the view's copies (Victoria Park's). 0: always in the
    // background. Not in the config: the tests set it.
    double background_pass_flops = 1e8;
  };
  Compressed compressed;

  Status Validate() const;
};

// EKF SLAM (Dissanayake et al. 2001) over the state
//   x = (x_r, y_r, theta_r, k_d, k_theta, b, b_r, l1x, l1y, ...):
// the robot block r (kRobot = 7) is the pose, the odometry calibration c = (k_d, k_theta, b)
// and the range bias b_r (core/motion/calibration.h). Prediction with calibration:
//   pose' = f(pose, g(u, c)),  g the calibrated increment,  c' = c + w_c,  b_r' = b_r + w_r
//   F = [J_pose  J_increment G_c  0; 0 I 0; 0 0 1],  G_c = dg/dc (Calibrate's J_c)
// and the measurement h(x) = (|l - s| + b_r, bearing), so H_r gains dh/db_r = (1, 0).
// A disabled calibration has zero prior and zero walk: its rows of P stay zero, K never moves
// it, and the filter is the plain pose-only EKF.
// Invariants: P is symmetric positive semi-definite, (7R + 2N) x (7R + 2N) for R robots (1 but
// in a team); every theta_r is wrapped.
// Between corrections P_ lags the motion: the robot block is robot_covariance_, and the true
// P(l, r) is P_(l, r) deferred_F_^T (deferred_F_ the product of the predictions' Jacobians);
// ApplyDeferredMotion brings P_ up to date before anything reads or writes it whole.
// Only P's lower triangle is stored and updated (the update touches it once, no mirror pass);
// the strict upper part of P_ is unspecified. x_ and P_ keep spare capacity so adding a
// landmark costs O(N) amortised, not a reallocation.
// A team (several robots mapping one map) has one robot block per robot, r_0 .. r_{R-1}, before
// the landmarks. SelectRobot names the robot that Predict, Update, AddLandmark, pose() and the
// predictions act on; only the selected robot's motion is deferred, so switching costs one O(N)
// pass. ObserveRobot is a sighting of another robot: h = (|p_other - s| + b_r, bearing), a
// measurement between two robot blocks.
class EkfSlam : public TeamFilter {
 public:
  static constexpr int kRobot = 7;  // Pose, odometry calibration, range bias.

  EkfSlam(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
          const MotionNoiseOptions& noise, const ObservationModel& sensor,
          const CalibrationSetup& calibration = {}, const EkfOptions& options = {});
  // A team: one robot per initial pose (at least one), robot 0 selected.
  EkfSlam(const std::vector<PoseEstimate>& robots, std::shared_ptr<const MotionModel> motion_model,
          const MotionNoiseOptions& noise, const ObservationModel& sensor,
          const CalibrationSetup& calibration = {}, const EkfOptions& options = {});

  // TeamFilter: a robot's models; by default all robots have the ones the filter was built with.
  void SetRobotModels(int robot, std::shared_ptr<const MotionModel> motion_model,
                      const MotionNoiseOptions& noise, const ObservationModel& sensor) override;

  // A robot joining the team, with the models of robot 0 (SetRobotModels changes them): its
  // block goes after the others' and before the landmarks, uncorrelated with the state; its id
  // is the old robot_count(). The selected robot stays selected. O(N^2): the covariance moves.
  int AddRobot(const PoseEstimate& initial) override;
  void SelectRobot(int robot) override;
  int selected_robot() const { return active_; }
  int robot_count() const override { return robots_; }
  PoseEstimate robot_pose(int robot) const override;
  LandmarkPrediction PredictRobotObservation(int other) const override;
  // Places robot `robot` at `pose` (its block otherwise as in `own`, a one-robot EKF: the
  // calibration and its covariance), uncorrelated with the rest of the state: a robot that mapped
  // alone joining the team without its map. INVALID_ARGUMENT for an unknown robot.
  Status JoinRobot(int robot, const PoseEstimate& pose, const EkfSlam& own);
  // Joins the map a robot built alone (`own`, a one-robot EKF in a frame of its own) into robot
  // `robot`'s block: own's robot block and landmarks are carried into this frame by
  // team_T_own, their covariance J_own P_own J_own^T + J_T transform_covariance J_T^T, with no
  // correlation to the rest of the state; its landmarks are appended (a known id the map has
  // already stays the map's, to be fused by MergeLandmarks). `added` gets (own id, new id) per
  // landmark. INVALID_ARGUMENT for an unknown robot or an own filter of several robots.
  Status JoinRobotMap(int robot, const Pose2& team_T_own,
                      const Eigen::Matrix3d& transform_covariance, const EkfSlam& own,
                      std::vector<std::pair<int64_t, int64_t>>* added);
  // The selected robot's sighting of robot `other`: one update over both robot blocks (and,
  // through the correlations, the map). INVALID_ARGUMENT for itself or an unknown robot; a
  // numerically unusable update is skipped and counted.
  Status ObserveRobot(int other, const RangeBearing& observation) override;

  // A saved map's landmarks with their covariances, before the first step (a continued map).
  Status SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) override;

  void Predict(const Increment& increment, double dt) override;
  Status Update(const std::vector<RangeBearing>& observations,
                const std::vector<Match>& matches) override;
  int64_t AddLandmark(const RangeBearing& observation) override;
  void RemoveLandmark(int64_t landmark_id) override;
  // The update with h(x) = l_keep - l_drop = 0 (noise-free but for a floor that keeps its
  // innovation matrix positive definite), which moves the pose and every correlated landmark
  // as the right association would have, then the removal of `drop`. O(n^2).
  Status MergeLandmarks(int64_t keep, int64_t drop) override;
  bool merges_landmarks() const override { return true; }
  Status ObservePose(const PoseEstimate& measured) override;

  std::vector<int64_t> LandmarksNearSensor(double radius) const override;
  std::optional<int64_t> FindByKnownId(int64_t known_id) const override;
  LandmarkPrediction PredictObservation(int64_t landmark_id) const override;
  JointPrediction PredictJointObservation(const std::vector<int64_t>& landmark_ids) const override;

  PoseEstimate pose() const override;
  std::vector<LandmarkEstimate> landmarks() const override;
  std::optional<LandmarkEstimate> landmark(int64_t landmark_id) const override;
  LandmarkChanges TakeLandmarkChanges() override;
  int64_t skipped_updates() const override { return skipped_updates_; }
  std::optional<CalibrationEstimate> calibration() const override;
  bool InflatePoseCovariance(const Eigen::Matrix3d& added) override;
  size_t memory_bytes() const override;
  int landmark_count() const override { return static_cast<int>(landmarks_.size()); }
  bool SaveState(StateWriter* out) const override;
  Status LoadState(StateReader* in) override;

  // The compressed EKF's two halves (compressed_ekf.h). ExtractArea: a filter of the robot and
  // `area` (ids of this filter's landmarks) alone, which keeps the area's ledger (Guivant &
  // Nebot 2001: phi, psi, theta) as it predicts and corrects. `outside` gets the rest's
  // cross-covariance with the area's states, ColumnsOf(area). One robot, no deferred motion, no
  // observability constraint.
  std::unique_ptr<EkfSlam> ExtractArea(const std::vector<int64_t>& area,
                                       Eigen::MatrixXd* outside) const;
  bool can_extract_area() const { return robots_ == 1 && !motion_deferred_ && !area_; }
  // P(:, area's states) (the robot block and the landmarks `area`, in this order), its rows of
  // the area's own states zero: an area's C.
  Eigen::MatrixXd ColumnsOf(const std::vector<int64_t>& area) const;
  // P(:, columns) and P(rows, columns) for state indices; no deferred motion.
  Eigen::MatrixXd CovarianceColumns(const std::vector<int>& columns) const;
  Eigen::MatrixXd CovarianceBlock(const std::vector<int>& rows,
                                  const std::vector<int>& columns) const;
  // A new area's filter from this one (an area's, settled): the robot and the landmarks `ids`
  // (this filter's, or else `rest`'s) with mean x and covariance P (lower triangle read), the
  // models, identities and bookkeeping of the filters they come from, a fresh ledger.
  std::unique_ptr<EkfSlam> NextArea(const std::vector<int64_t>& ids, const EkfSlam& rest,
                                    const Eigen::VectorXd& x, const Eigen::MatrixXd& P) const;
  // Applies the deferred motion now (an area before it is written back).
  void SettleMotion() { ApplyDeferredMotion(); }
  // Writes an area back (its states, and those it added), the rest of the state brought up to
  // date from its ledger: x_B += C theta, P_BB -= C psi C^T, P_B,area = C phi^T (C =
  // `outside`); then the area's removed landmarks and `removed_outside` go. O(n^2 t), t the
  // ledger's changed columns. The area is only read (settled beforehand), so others may read it
  // meanwhile.
  void AbsorbArea(const EkfSlam& area, const Eigen::MatrixXd& outside,
                  const std::vector<int64_t>& removed_outside);
  // An area's ledger and original states, for the exact estimate of a landmark outside it.
  struct AreaLedger {
    std::vector<int64_t> ids;  // The area's landmarks when it was extracted, in state order.
    Eigen::MatrixXd phi;       // P(area now, B) = phi P(area at extraction, B).
    Eigen::MatrixXd psi;       // P_BB now = P_BB(0) - C psi C^T.
    Eigen::VectorXd theta;     // x_B now = x_B(0) + C theta.
    // The columns an update or the motion changed, in order: the robot's (always) and those of
    // the landmarks seen in the area. Every other column j is exactly as extracted (phi(:, j) a
    // unit column, or zero once its landmark is removed; psi(:, j) and theta(j) zero), so the
    // products with C skip it: O(N^2 t) for t changed columns instead of O(N^2 n_A). A
    // prediction changes the robot's columns only.
    std::vector<int> changed;
    // Keeps `changed` exact for these columns (those a correction reached): O(n_A + m) each.
    void Recheck(const std::vector<int>& columns);
    // C theta over the changed columns: how far the rest's means moved (C: its rows of P(:, A)).
    Eigen::VectorXd Moved(const Eigen::MatrixXd& C) const {
      return C(Eigen::all, changed) * theta(changed);
    }
  };
  const AreaLedger& area_ledger() const { return *area_; }
  // phi's rows for the given state rows of this (an area's) filter, the robot's with the
  // deferred motion applied: C phi_rows^T is their current covariance with the rest.
  Eigen::MatrixXd AreaRows(const std::vector<int>& rows) const;
  // The state index of one of this filter's landmarks (kRobot * robots + 2 slot).
  int landmark_index(int64_t landmark_id) const { return StateIndex(landmark_id); }
  bool has_landmark(int64_t landmark_id) const { return slot_of_id_.count(landmark_id) != 0; }
  std::vector<int64_t> landmark_ids() const;  // In state order.
  // The current covariance of these state rows of this filter (deferred motion applied).
  Eigen::MatrixXd CovarianceOf(const std::vector<int>& rows) const;
  // The joint prediction of points given by position, rotation direction and the current
  // covariance of (the robot block, the points' x y in order): what PredictJointObservation
  // computes from this filter's own rows.
  JointPrediction PredictPoints(const std::vector<Eigen::Vector2d>& positions,
                                const std::vector<Eigen::Vector2d>& directions,
                                const Eigen::MatrixXd& covariance) const;
  Eigen::Vector2d rotation_direction(int64_t landmark_id) const {
    return landmarks_[slot_of_id_.at(landmark_id)].rotation_direction;
  }
  // The ledger as bytes (after SaveState), and back.
  void SaveArea(StateWriter* out) const;
  bool LoadArea(StateReader* in);

  // The full state and covariance (robot blocks first, landmark k at kRobot * R + 2k), for tests
  // and diagnostics.
  Eigen::VectorXd state() const { return x_.head(dimension()); }
  Eigen::MatrixXd covariance() const;  // Symmetric, both triangles filled.

 private:
  struct Landmark {
    int64_t id;
    int64_t known_id;
    int sightings;
    Eigen::Vector2d rotation_direction;  // Its part of N's rotation (EkfOptions).
  };

  using RobotMatrix = Eigen::Matrix<double, kRobot, kRobot>;
  using RobotJacobian = Eigen::Matrix<double, 2, kRobot>;  // Of a measurement or a landmark.

  int landmark_base() const { return kRobot * robots_; }  // State index of landmark 0.
  int dimension() const { return landmark_base() + 2 * landmark_count(); }
  int offset() const { return kRobot * active_; }  // The selected robot's block.
  int StateIndex(int64_t landmark_id) const;
  // The state indices of the robot block and then of these landmarks, in this order.
  std::vector<int> AreaIndices(const std::vector<int64_t>& ids) const;
  Pose2 robot() const { return Pose2::FromVector(x_.segment<3>(offset())); }
  void WrapHeadings();
  void Reserve(int dimension);
  // Robot `robot`'s block at its start, uncorrelated (its rows of P zero beforehand), and its
  // rotation direction appended.
  void StartRobotBlock(int robot, const PoseEstimate& initial);
  // Symmetric views assembled from the lower triangle.
  Eigen::Matrix2d LandmarkCovariance(int i) const;  // i: the landmark's state index.
  // P(:, r:r+kRobot) of a robot block, n x kRobot; the motion must not be deferred.
  Eigen::MatrixXd RobotColumns(int robot) const;
  Eigen::MatrixX2d LandmarkColumns(int i) const;  // P(:, i:i+2), n x 2.
  void ApplyDeferredMotion();  // Brings P_'s landmark-robot blocks up to date: O(N).
  RobotJacobian LandmarkRobotCovariance(int i) const;  // True P(i:i+2, selected robot).
  RobotJacobian RobotPairCovariance(int other) const;  // True P(other's x y, selected robot).
  // The predicted measurement of the point at state index i (a landmark, or another robot's
  // position with its rotation direction n_point), with H over the selected robot's block.
  Eigen::Vector2d PredictMeasurement(int i, RobotJacobian* H_r, Eigen::Matrix2d* H_l) const;
  Eigen::Vector2d PredictPoint(const Eigen::Vector2d& point, const Eigen::Vector2d& n_point,
                               RobotJacobian* H_r, Eigen::Matrix2d* H_l) const;
  // x += K nu, P -= K S K^T with K = PHt S^-1 (S = L L^T, llt's), as one symmetric rank-m
  // update; an area's ledger follows, apply_h(M) giving H M for any M with the state's rows.
  template <typename Gain, typename Llt, typename Innovation, typename ApplyH>
  void Correct(const Gain& PHt, const Llt& llt, const Innovation& nu, const ApplyH& apply_h);

  // Each robot's motion model, noise and sensor (a team's robots may differ).
  struct RobotModels {
    std::shared_ptr<const MotionModel> motion;
    MotionNoiseOptions noise;
    std::shared_ptr<const ObservationModel> sensor;  // Shared by copies: immutable.
  };
  const RobotModels& models() const { return models_[active_]; }  // The selected robot's.
  std::vector<RobotModels> models_;
  CalibrationSetup calibration_;
  EkfOptions options_;
  Eigen::VectorXd x_;
  Eigen::MatrixXd P_;
  std::vector<Landmark> landmarks_;  // In state order: landmark k sits at kRobot + 2k.
  std::unordered_map<int64_t, int> slot_of_id_;
  std::unordered_map<int64_t, int64_t> id_of_known_id_;
  int64_t next_id_ = 1;
  LandmarkChanges changes_;       // Since TakeLandmarkChanges.
  RobotMatrix robot_covariance_;  // The selected robot's block of P, symmetric: always current.
  RobotMatrix deferred_F_ = RobotMatrix::Identity();
  bool motion_deferred_ = false;
  int64_t skipped_updates_ = 0;
  int robots_ = 1;
  int active_ = 0;  // The selected robot: the one robot_covariance_ and deferred_F_ are of.
  std::vector<Eigen::Vector3d> rotation_directions_;  // n_r per robot (EkfOptions).
  std::optional<AreaLedger> area_;                    // An area's filter only (ExtractArea).
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_EKF_SLAM_H_
