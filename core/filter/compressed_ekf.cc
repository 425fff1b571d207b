// The compressed EKF: an EkfSlam of the local area, its ledger, and the whole map between
// global updates. C = P(:, A) at the area's start (outside_), and with the ledger
//   x_B = x_B(0) + C theta,  P_BB = P_BB(0) - C psi C^T,  P(A now, B) = phi C^T.
#include "core/filter/compressed_ekf.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

namespace rsp::core {

namespace {

// Every state row of an area filter of `landmarks` landmarks (one robot).
std::vector<int> AllRows(int landmarks) {
  std::vector<int> rows(EkfSlam::kRobot + 2 * landmarks);
  for (size_t r = 0; r < rows.size(); ++r) rows[r] = static_cast<int>(r);
  return rows;
}

double LargestSigma(const Eigen::Matrix2d& P) {  // The sqrt of lambda_max.
  const double half_trace = 0.5 * (P(0, 0) + P(1, 1));
  return std::sqrt(std::max(0.0, half_trace + std::hypot(0.5 * (P(0, 0) - P(1, 1)), P(1, 0))));
}

}  // namespace

CompressedEkf::CompressedEkf(const PoseEstimate& initial,
                             std::shared_ptr<const MotionModel> motion_model,
                             const MotionNoiseOptions& noise, const ObservationModel& sensor,
                             const CalibrationSetup& calibration, const EkfOptions& options,
                             double laser_max_range_m)
    : whole_(initial, std::move(motion_model), noise, sensor, calibration, options),
      area_radius_m_(options.compressed.area_radius_m > 0 ? options.compressed.area_radius_m
                                                          : 3.0 * laser_max_range_m),
      background_pass_flops_(options.compressed.background_pass_flops),
      view_m_(laser_max_range_m + options.compressed.view_margin_m),
      sensor_offset_(sensor.robot_T_sensor().translation()) {
  StartAreaFromWhole({});
}

CompressedEkf::~CompressedEkf() { WaitForGlobalUpdate(); }

Eigen::Vector2d CompressedEkf::SensorPosition() const {
  return area_->pose().pose.TransformPoint(sensor_offset_);
}

const CompressedEkf::Outside* CompressedEkf::FindOutside(int64_t id) const {
  const auto it = outside_index_.find(id);
  if (it == outside_index_.end() || outside_landmarks_[it->second].removed) return nullptr;
  return &outside_landmarks_[it->second];
}

void CompressedEkf::StartAreaFromWhole(const std::vector<int64_t>& also) {
  center_ = whole_.pose().pose.TransformPoint(sensor_offset_);
  std::vector<int64_t> ids = whole_.LandmarksNearSensor(area_radius_m_);
  for (const int64_t id : also) {
    if (std::find(ids.begin(), ids.end(), id) == ids.end()) ids.push_back(id);
  }
  EnterArea(ids);
}

void CompressedEkf::EnterArea(const std::vector<int64_t>& ids) {
  area_ = whole_.ExtractArea(ids, &outside_);
  DeriveOutside();
  AfterCorrection();
}

void CompressedEkf::DeriveOutside() {
  const std::vector<int64_t>& ids = area_->area_ledger().ids;
  const std::unordered_set<int64_t> in_area(ids.begin(), ids.end());
  const std::unordered_set<int64_t> removed(removed_outside_.begin(), removed_outside_.end());
  outside_landmarks_.clear();
  outside_index_.clear();
  outside_known_.clear();
  for (const int64_t id : whole_.landmark_ids()) {
    if (in_area.count(id)) continue;
    const LandmarkEstimate start = *whole_.landmark(id);
    Outside l{id, whole_.landmark_index(id), start.position, LargestSigma(start.covariance)};
    l.removed = removed.count(id) != 0;
    l.known_id = start.known_id;
    l.direction = whole_.rotation_direction(id);
    if (l.known_id != kNoKnownId) outside_known_[l.known_id] = id;
    outside_index_[id] = outside_landmarks_.size();
    outside_landmarks_.push_back(l);
  }
  std::vector<int> rows = AllRows(0);
  for (const int64_t id : ids) {
    rows.push_back(whole_.landmark_index(id));
    rows.push_back(whole_.landmark_index(id) + 1);
  }
  area_start_covariance_ = whole_.CovarianceOf(rows);
  whole_skipped_ = whole_.skipped_updates();
  whole_bytes_ = whole_.memory_bytes();
}

void CompressedEkf::AbsorbNow() {
  Settle();
  const LandmarkChanges area_changes = area_->TakeLandmarkChanges();
  changes_.removed.insert(changes_.removed.end(), area_changes.removed.begin(),
                          area_changes.removed.end());
  area_->SettleMotion();
  whole_.AbsorbArea(*area_, outside_, removed_outside_);
  removed_outside_.clear();
  changes_.all = true;  // The rest of the map moved with everything the area saw.
  ++global_updates_;
}

void CompressedEkf::Synchronize() {
  AbsorbNow();
  StartAreaFromWhole({});
}

void CompressedEkf::WaitForGlobalUpdate() const {
  if (!pending_ || pending_->next_columns) return;
  pending_->next_columns = pending_->pass.get();
}

void CompressedEkf::PollPass() {
  if (pending_ && !pending_->next_columns &&
      pending_->pass.wait_for(std::chrono::seconds(0)) == std::future_status::ready) {
    WaitForGlobalUpdate();
  }
}

void CompressedEkf::Settle() {
  if (!pending_) return;
  WaitForGlobalUpdate();
  PublishRest();
  outside_ = std::move(*pending_->next_columns);
  retired_ = std::move(pending_);  // Freed by the next pass's thread (its matrices are large).
  // The rest's rows are the whole map's already; its means as the whole map has them (to the
  // bit what DeriveOutside reads, so a restored filter reads alike; its sigmas, bounds only,
  // may be older and larger).
  const Eigen::VectorXd x = whole_.state();
  for (Outside& l : outside_landmarks_) {
    l.position = x.segment<2>(l.row);
    l.old_row = l.area_row = -1;
  }
  whole_bytes_ = whole_.memory_bytes();
  AfterCorrection();
}

void CompressedEkf::PublishRest() {
  if (!pending_ || !pending_->next_columns || pending_->published) return;
  pending_->published = true;
  // Supersedes what was not taken yet (those now of the area are in changed): bounded by N.
  changes_.given.clear();
  for (LandmarkEstimate& estimate : pending_->rest_estimates) {
    if (FindOutside(estimate.id) != nullptr) changes_.given.push_back(std::move(estimate));
  }
}

void CompressedEkf::GlobalUpdate(const std::vector<int64_t>& also) {
  Settle();  // The last pass first: the whole map and C are current.
  const double n = static_cast<double>(outside_.rows()),
               changed = static_cast<double>(changed_columns().size());
  if (n * n * changed <= background_pass_flops_) {  // Cheaper here than on a thread.
    AbsorbNow();
    StartAreaFromWhole(also);
    return;
  }
  const Eigen::Vector2d center = SensorPosition();
  std::vector<int64_t> near = LandmarksNearSensor(area_radius_m_);
  near.insert(near.end(), also.begin(), also.end());
  const std::unordered_set<int64_t> next_set(near.begin(), near.end());
  area_->SettleMotion();
  const EkfSlam::AreaLedger& ledger = area_->area_ledger();
  // The map's order after the pass: the whole map's less the removed, then what the area added.
  std::vector<int64_t> removed = removed_outside_;
  for (const int64_t id : ledger.ids) {
    if (!area_->has_landmark(id)) removed.push_back(id);
  }
  const std::unordered_set<int64_t> removed_set(removed.begin(), removed.end());
  std::vector<int64_t> order;
  for (const int64_t id : whole_.landmark_ids()) {
    if (!removed_set.count(id)) order.push_back(id);
  }
  for (const int64_t id : area_->landmark_ids()) {
    if (!whole_.has_landmark(id)) order.push_back(id);
  }
  std::vector<int64_t> ids;  // The next area's, in that order.
  for (const int64_t id : order) {
    if (next_set.count(id)) ids.push_back(id);
  }
  // The next area's exact current estimate.
  std::vector<Eigen::Vector2d> positions, directions;
  const Eigen::MatrixXd P = CurrentCovariance(ids, &positions, &directions);
  Eigen::VectorXd x(P.rows());
  x.head<EkfSlam::kRobot>() = area_->state().head<EkfSlam::kRobot>();
  for (size_t k = 0; k < ids.size(); ++k) x.segment<2>(EkfSlam::kRobot + 2 * k) = positions[k];
  std::unique_ptr<EkfSlam> next = area_->NextArea(ids, whole_, x, P);
  const Eigen::VectorXd moved = ledger.Moved(outside_);  // Where the pass moves the rest.

  // What the rest's reads need while the pass runs.
  auto pending = std::make_unique<Pending>();
  for (int c = 0; c < EkfSlam::kRobot; ++c) {
    pending->area_columns.push_back(c);
    pending->area_rows.push_back(c);
  }
  for (size_t k = 0; k < ids.size(); ++k) {
    const bool of_area = area_->has_landmark(ids[k]);
    const int row = of_area ? area_->landmark_index(ids[k]) : whole_.landmark_index(ids[k]);
    for (int d = 0; d < 2; ++d) {
      const int column = EkfSlam::kRobot + 2 * static_cast<int>(k) + d;
      (of_area ? pending->area_columns : pending->stale_columns).push_back(column);
      (of_area ? pending->area_rows : pending->stale_rows).push_back(row + d);
    }
  }
  pending->phi_area = area_->AreaRows(pending->area_rows);
  pending->c_stale.resize(pending->stale_rows.size(), outside_.cols());
  for (size_t r = 0; r < pending->stale_rows.size(); ++r) {
    pending->c_stale.row(r) = outside_.row(pending->stale_rows[r]);
  }
  pending->psi_c_stale = ledger.psi * pending->c_stale.transpose();

  // The rest of the next area: where it is now and where its reads come from.
  std::vector<Outside> rest;
  std::unordered_map<int64_t, size_t> rest_index;
  outside_known_.clear();
  for (size_t k = 0; k < order.size(); ++k) {
    const int64_t id = order[k];
    if (next_set.count(id)) continue;
    Outside l;
    if (area_->has_landmark(id)) {
      const LandmarkEstimate now = *area_->landmark(id);
      l = {id, 0, now.position, LargestSigma(now.covariance)};
      l.known_id = now.known_id;
      l.direction = area_->rotation_direction(id);
      l.area_row = area_->landmark_index(id);
    } else {  // Of the rest already: its sigma is before this update's, never smaller.
      l = outside_landmarks_[outside_index_.at(id)];
      l.old_row = l.row;
      l.position += moved.segment<2>(l.row);  // As the pass moves it.
    }
    l.row = EkfSlam::kRobot + 2 * static_cast<int>(k);
    if (l.known_id != kNoKnownId) outside_known_[l.known_id] = id;
    rest_index[id] = rest.size();
    rest.push_back(l);
  }

  const LandmarkChanges area_changes = area_->TakeLandmarkChanges();
  changes_.removed.insert(changes_.removed.end(), area_changes.removed.begin(),
                          area_changes.removed.end());
  changes_.changed.insert(changes_.changed.end(), ids.begin(), ids.end());
  whole_skipped_ += area_->skipped_updates();
  pending->area = std::move(area_);
  pending->columns = std::move(outside_);
  // S's rows of the rest near the area (those its reads can reach soon), copied now: the
  // pass's copy of S is a gather across the whole matrix, of the order of 100 ms at 20,000.
  std::vector<int64_t> rest_ids;
  for (const Outside& l : rest) {
    rest_ids.push_back(l.id);
    if (l.old_row < 0 || (l.position - center).norm() > area_radius_m_ + view_m_) continue;
    pending->near_stale.emplace(
        l.id, whole_.CovarianceBlock({l.old_row, l.old_row + 1}, pending->stale_rows));
  }
  Pending* view = pending.get();
  std::promise<void> stale_copied;
  view->stale_copied = stale_copied.get_future();
  // S first (a gather of rows across the whole matrix: off this thread too), then the pass.
  auto pass = [this, view, stale_copied = std::move(stale_copied), removed, ids,
               rest_ids = std::move(rest_ids), retired = std::move(retired_)]() mutable {
    retired.reset();
    view->stale = whole_.CovarianceColumns(view->stale_rows);
    stale_copied.set_value();
    whole_.AbsorbArea(*view->area, view->columns, removed);
    for (const int64_t id : rest_ids) view->rest_estimates.push_back(*whole_.landmark(id));
    return whole_.ColumnsOf(ids);
  };
  pending->pass = std::async(std::launch::async, std::move(pass));
  pending_ = std::move(pending);
  area_ = std::move(next);
  outside_ = Eigen::MatrixXd();
  outside_landmarks_ = std::move(rest);
  outside_index_ = std::move(rest_index);
  removed_outside_.clear();
  area_start_covariance_ = P;
  center_ = center;
  ++global_updates_;
  AfterCorrection();
}

Eigen::Matrix<double, 2, Eigen::Dynamic> CompressedEkf::OutsideRow(const Outside& l) const {
  if (!pending_) return outside_.middleRows<2>(l.row);
  const auto cached = pending_->rows.find(l.id);
  if (cached != pending_->rows.end()) return cached->second;
  const Pending& p = *pending_;
  Eigen::Matrix<double, 2, Eigen::Dynamic> row(2, area_start_covariance_.cols());
  Eigen::MatrixXd of_area, of_rest;  // C'(l, A's states), C'(l, B's states).
  if (l.area_row >= 0) {
    std::vector<int> rows = {l.area_row, l.area_row + 1};
    rows.insert(rows.end(), p.area_rows.begin(), p.area_rows.end());
    of_area = p.area->CovarianceOf(rows).topRows<2>().rightCols(p.area_rows.size());
    of_rest = p.area->AreaRows({l.area_row, l.area_row + 1}) * p.c_stale.transpose();
  } else {
    const auto C = p.columns.middleRows<2>(l.old_row);
    of_area = C * p.phi_area.transpose();
    const auto near = p.near_stale.find(l.id);
    if (p.stale_rows.empty()) {  // The new area holds none of the old rest.
      of_rest.resize(2, 0);
    } else if (near != p.near_stale.end()) {
      of_rest = near->second - C * p.psi_c_stale;
    } else {
      p.stale_copied.wait();
      of_rest = p.stale.middleRows<2>(l.old_row) - C * p.psi_c_stale;
    }
  }
  for (size_t c = 0; c < p.area_columns.size(); ++c) row.col(p.area_columns[c]) = of_area.col(c);
  for (size_t c = 0; c < p.stale_columns.size(); ++c) {
    row.col(p.stale_columns[c]) = of_rest.col(c);
  }
  pending_->rows.emplace(l.id, row);
  return row;
}

void CompressedEkf::AfterCorrection() {
  const Eigen::VectorXd theta = area_->area_ledger().theta(changed_columns());
  moved_bound_ = std::sqrt(std::max(
      0.0, theta.dot(area_start_covariance_(changed_columns(), changed_columns()) * theta)));
  // The nearest landmark of the rest, its exact mean computed only where its bound lets it be
  // the nearest: within the least upper bound.
  double least_upper = std::numeric_limits<double>::infinity();
  for (const Outside& l : outside_landmarks_) {
    if (!l.removed) {
      least_upper = std::min(least_upper, (l.position - center_).norm() + l.sigma * moved_bound_);
    }
  }
  double nearest = std::numeric_limits<double>::infinity();
  for (const Outside& l : outside_landmarks_) {
    if (l.removed || (l.position - center_).norm() - l.sigma * moved_bound_ > least_upper) continue;
    nearest = std::min(nearest, (OutsidePosition(l) - center_).norm());
  }
  // And within the area's own disc: what it maps beyond (new landmarks) is the next area's.
  safe_distance_m_ = std::min(nearest, area_radius_m_) - view_m_;
}

void CompressedEkf::SwitchIfLeft() {
  if ((SensorPosition() - center_).norm() >= safe_distance_m_) GlobalUpdate({});
}

void CompressedEkf::EnsureInArea(const std::vector<int64_t>& ids) {
  std::vector<int64_t> outside;
  for (const int64_t id : ids) {
    if (!InArea(id)) outside.push_back(id);
  }
  if (!outside.empty()) GlobalUpdate(outside);
}

void CompressedEkf::Predict(const Increment& increment, double dt) {
  PollPass();
  area_->Predict(increment, dt);
  SwitchIfLeft();
}

Status CompressedEkf::Update(const std::vector<RangeBearing>& observations,
                             const std::vector<Match>& matches) {
  PollPass();
  RSP_RETURN_IF_ERROR(CheckMatches(
      observations, matches, [&](int64_t id) { return InArea(id) || FindOutside(id) != nullptr; }));
  std::vector<int64_t> ids;
  for (const Match& match : matches) ids.push_back(match.landmark_id);
  EnsureInArea(ids);
  RSP_RETURN_IF_ERROR(area_->Update(observations, matches));
  AfterCorrection();
  SwitchIfLeft();
  return Status::Ok();
}

int64_t CompressedEkf::AddLandmark(const RangeBearing& observation) {
  return area_->AddLandmark(observation);
}

void CompressedEkf::RemoveLandmark(int64_t landmark_id) {
  if (InArea(landmark_id)) {
    area_->RemoveLandmark(landmark_id);
    return;
  }
  const auto it = outside_index_.find(landmark_id);
  if (it == outside_index_.end() || outside_landmarks_[it->second].removed) return;
  // Removing a landmark of B changes nothing else: it goes at the global update.
  outside_landmarks_[it->second].removed = true;
  removed_outside_.push_back(landmark_id);
  changes_.removed.push_back(landmark_id);
}

Status CompressedEkf::MergeLandmarks(int64_t keep, int64_t drop) {
  const auto mapped = [&](int64_t id) { return InArea(id) || FindOutside(id) != nullptr; };
  if (keep == drop || !mapped(keep) || !mapped(drop)) {
    return Status::InvalidArgument("cannot merge landmark " + std::to_string(drop) + " into " +
                                   std::to_string(keep) + ": both must be mapped, and distinct");
  }
  EnsureInArea({keep, drop});
  RSP_RETURN_IF_ERROR(area_->MergeLandmarks(keep, drop));
  AfterCorrection();
  return Status::Ok();
}

Status CompressedEkf::ObservePose(const PoseEstimate& measured) {
  RSP_RETURN_IF_ERROR(area_->ObservePose(measured));
  AfterCorrection();
  SwitchIfLeft();
  return Status::Ok();
}

Status CompressedEkf::SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) {
  if (landmark_count() != 0) return Status::FailedPrecondition("the EKF already maps landmarks");
  AbsorbNow();
  const Status seeded = whole_.SeedLandmarks(landmarks);
  StartAreaFromWhole({});
  return seeded;
}

Eigen::Vector2d CompressedEkf::OutsidePosition(const Outside& l) const {
  const Eigen::VectorXd& theta = area_->area_ledger().theta;
  // Unmoved (no correction since the area started): its row is not needed, nor waited for.
  if (theta.isZero(0.0)) return l.position;
  return l.position + OutsideRow(l)(Eigen::all, changed_columns()) *
                          theta(changed_columns());  // As landmarks().
}

std::vector<int64_t> CompressedEkf::LandmarksNearSensor(double radius) const {
  std::vector<int64_t> near = area_->LandmarksNearSensor(radius);
  const Eigen::Vector2d sensor = SensorPosition();
  for (const Outside& l : outside_landmarks_) {
    if (l.removed || (l.position - sensor).norm() - l.sigma * moved_bound_ > radius) continue;
    if ((OutsidePosition(l) - sensor).norm() <= radius) near.push_back(l.id);
  }
  return near;
}

std::optional<int64_t> CompressedEkf::FindByKnownId(int64_t known_id) const {
  if (const auto id = area_->FindByKnownId(known_id)) return id;
  // The rest's, unless it is the area's (then the area removed it) or removed.
  const auto it = outside_known_.find(known_id);
  if (it == outside_known_.end() || FindOutside(it->second) == nullptr) return std::nullopt;
  return it->second;
}

Eigen::MatrixXd CompressedEkf::CurrentCovariance(const std::vector<int64_t>& ids,
                                                 std::vector<Eigen::Vector2d>* positions,
                                                 std::vector<Eigen::Vector2d>* directions) const {
  const EkfSlam::AreaLedger& ledger = area_->area_ledger();
  const int n = static_cast<int>(ids.size());
  const int k = EkfSlam::kRobot;
  // Each entry's rows: in the area filter (robot, area landmarks), or in whole_ (B).
  std::vector<int> area_rows, whole_rows;
  std::vector<int> where(k + 2 * n);  // The entry's index into area_rows or ~ into whole_rows.
  for (int r = 0; r < k; ++r) {
    where[r] = static_cast<int>(area_rows.size());
    area_rows.push_back(r);
  }
  for (int j = 0; j < n; ++j) {
    const int64_t id = ids[j];
    if (InArea(id)) {
      const LandmarkEstimate l = *area_->landmark(id);
      positions->push_back(l.position);
      directions->push_back(area_->rotation_direction(id));
      for (int d = 0; d < 2; ++d) {
        where[k + 2 * j + d] = static_cast<int>(area_rows.size());
        area_rows.push_back(area_->landmark_index(id) + d);
      }
    } else {
      const Outside& l = *FindOutside(id);
      positions->push_back(OutsidePosition(l));
      directions->push_back(l.direction);
      for (int d = 0; d < 2; ++d) {
        where[k + 2 * j + d] = ~static_cast<int>(whole_rows.size());
        whole_rows.push_back(l.row + d);
      }
    }
  }
  const Eigen::MatrixXd P_aa = area_->CovarianceOf(area_rows);
  const Eigen::MatrixXd phi = area_->AreaRows(area_rows);
  Eigen::MatrixXd C(whole_rows.size(), area_start_covariance_.cols());
  for (size_t j = 0; j < ids.size(); ++j) {
    if (where[k + 2 * j] < 0) C.middleRows<2>(~where[k + 2 * j]) = OutsideRow(*FindOutside(ids[j]));
  }
  WaitForGlobalUpdate();  // The rest's own covariance is the whole map's.
  const Eigen::MatrixXd C_changed = C(Eigen::all, changed_columns());
  const Eigen::MatrixXd P_bb =
      whole_.CovarianceOf(whole_rows) -
      C_changed * ledger.psi(changed_columns(), changed_columns()) * C_changed.transpose();
  const Eigen::MatrixXd P_ba = C * phi.transpose();
  const int m = k + 2 * n;
  Eigen::MatrixXd P(m, m);
  for (int r = 0; r < m; ++r) {
    for (int c = 0; c < m; ++c) {
      const int a = where[r], b = where[c];
      if (a >= 0 && b >= 0) {
        P(r, c) = P_aa(a, b);
      } else if (a < 0 && b < 0) {
        P(r, c) = P_bb(~a, ~b);
      } else {
        P(r, c) = a < 0 ? P_ba(~a, b) : P_ba(~b, a);
      }
    }
  }
  return P;
}

LandmarkPrediction CompressedEkf::PredictObservation(int64_t landmark_id) const {
  if (InArea(landmark_id)) return area_->PredictObservation(landmark_id);
  std::vector<Eigen::Vector2d> positions, directions;
  const Eigen::MatrixXd P = CurrentCovariance({landmark_id}, &positions, &directions);
  const JointPrediction joint = area_->PredictPoints(positions, directions, P);
  LandmarkPrediction prediction;
  prediction.landmark_id = landmark_id;
  prediction.z_hat = joint.z_hat;
  prediction.covariance = joint.covariance;
  return prediction;
}

JointPrediction CompressedEkf::PredictJointObservation(
    const std::vector<int64_t>& landmark_ids) const {
  if (std::all_of(landmark_ids.begin(), landmark_ids.end(),
                  [&](int64_t id) { return InArea(id); })) {
    return area_->PredictJointObservation(landmark_ids);
  }
  std::vector<Eigen::Vector2d> positions, directions;
  const Eigen::MatrixXd P = CurrentCovariance(landmark_ids, &positions, &directions);
  return area_->PredictPoints(positions, directions, P);
}

std::optional<LandmarkEstimate> CompressedEkf::landmark(int64_t landmark_id) const {
  if (InArea(landmark_id)) return area_->landmark(landmark_id);
  if (FindOutside(landmark_id) == nullptr) return std::nullopt;
  std::vector<Eigen::Vector2d> positions, directions;
  const Eigen::MatrixXd P = CurrentCovariance({landmark_id}, &positions, &directions);
  LandmarkEstimate estimate = *whole_.landmark(landmark_id);
  estimate.position = positions[0];
  estimate.covariance = P.bottomRightCorner<2, 2>();
  return estimate;
}

std::vector<LandmarkEstimate> CompressedEkf::landmarks() const {
  // In the full EKF's order: the whole map's (the area's where they are), then those the area
  // added.
  WaitForGlobalUpdate();
  const Eigen::MatrixXd& C = pending_ ? *pending_->next_columns : outside_;  // P(:, area) then.
  const EkfSlam::AreaLedger& ledger = area_->area_ledger();
  const bool moved = !ledger.theta.isZero(0.0) || !ledger.psi.isZero(0.0);
  // Over the ledger's changed columns only (the others add exact zeros).
  const std::vector<int>& changed = changed_columns();
  const Eigen::MatrixXd C_changed = moved ? C(Eigen::all, changed).eval() : Eigen::MatrixXd();
  const Eigen::MatrixXd Cpsi =
      moved ? (C_changed * ledger.psi(changed, changed)).eval() : Eigen::MatrixXd();
  const Eigen::VectorXd theta = ledger.theta(changed);
  std::vector<LandmarkEstimate> out;
  out.reserve(landmark_count());
  for (const int64_t id : whole_.landmark_ids()) {
    if (InArea(id)) {
      out.push_back(*area_->landmark(id));
      continue;
    }
    const Outside* l = FindOutside(id);
    if (l == nullptr) continue;  // Removed since the area started.
    LandmarkEstimate estimate = *whole_.landmark(id);
    if (moved) {
      estimate.position += C_changed.middleRows<2>(l->row) * theta;
      estimate.covariance -=
          Cpsi.middleRows<2>(l->row) * C_changed.middleRows<2>(l->row).transpose();
    }
    out.push_back(std::move(estimate));
  }
  for (LandmarkEstimate& estimate : area_->landmarks()) {
    if (!whole_.has_landmark(estimate.id)) out.push_back(std::move(estimate));
  }
  return out;
}

int CompressedEkf::landmark_count() const {
  int outside = 0;
  for (const Outside& l : outside_landmarks_) outside += l.removed ? 0 : 1;
  return outside + area_->landmark_count();
}

LandmarkChanges CompressedEkf::TakeLandmarkChanges() {
  PollPass();
  PublishRest();
  LandmarkChanges area = area_->TakeLandmarkChanges();
  LandmarkChanges changes;
  std::swap(changes, changes_);
  changes.removed.insert(changes.removed.end(), area.removed.begin(), area.removed.end());
  if (changes.all) {
    changes.changed.clear();
    changes.given.clear();
  } else if (area.all) {  // An update moves the area's landmarks; B's follow at the global one.
    const std::vector<int64_t> ids = area_->landmark_ids();
    changes.changed.insert(changes.changed.end(), ids.begin(), ids.end());
  } else {
    changes.changed.insert(changes.changed.end(), area.changed.begin(), area.changed.end());
  }
  // The area's only: the rest's come in `given` (a read of each would wait for the pass).
  std::sort(changes.changed.begin(), changes.changed.end());
  changes.changed.erase(std::unique(changes.changed.begin(), changes.changed.end()),
                        changes.changed.end());
  changes.changed.erase(std::remove_if(changes.changed.begin(), changes.changed.end(),
                                       [&](int64_t id) { return !InArea(id); }),
                        changes.changed.end());
  return changes;
}

int64_t CompressedEkf::skipped_updates() const { return whole_skipped_ + area_->skipped_updates(); }

bool CompressedEkf::InflatePoseCovariance(const Eigen::Matrix3d& added) {
  return area_->InflatePoseCovariance(added);
}

size_t CompressedEkf::memory_bytes() const {
  size_t bytes = whole_bytes_ + area_->memory_bytes() +
                 sizeof(double) * static_cast<size_t>(outside_.size()) +
                 outside_landmarks_.capacity() * sizeof(Outside) + 2 * outside_index_.size() * 32;
  if (pending_) {
    const Pending& p = *pending_;
    const size_t stale = p.stale_rows.size() * static_cast<size_t>(p.columns.rows());
    bytes += p.area->memory_bytes() +
             sizeof(double) * (static_cast<size_t>(p.columns.size() + p.phi_area.size() +
                                                   p.c_stale.size() + p.psi_c_stale.size()) +
                               stale) +
             p.rows.size() * (sizeof(double) * 2 * area_start_covariance_.cols() + 64);
    if (p.next_columns) bytes += sizeof(double) * static_cast<size_t>(p.next_columns->size());
    bytes += p.near_stale.size() * (sizeof(double) * 2 * p.stale_rows.size() + 64);
  }
  return bytes;
}

bool CompressedEkf::SaveState(StateWriter* out) const {
  // The whole map as of the last global update, the area (filter and ledger) and the rest's
  // bookkeeping; C is the whole map's own, read again from it. The pass first (the class
  // comment): the live filter reads the rest as the restored one will.
  const_cast<CompressedEkf*>(this)->Settle();
  if (!whole_.SaveState(out)) return false;
  const std::vector<int64_t>& ids = area_->area_ledger().ids;
  out->Put<uint64_t>(ids.size());
  for (const int64_t id : ids) out->Put(id);
  if (!area_->SaveState(out)) return false;
  area_->SaveArea(out);
  out->PutMatrix(center_);
  out->Put<uint64_t>(removed_outside_.size());
  for (const int64_t id : removed_outside_) out->Put(id);
  SaveChanges(changes_, out);
  out->Put(global_updates_);
  return true;
}

Status CompressedEkf::LoadState(StateReader* in) {
  WaitForGlobalUpdate();  // It writes the whole map.
  pending_.reset();
  removed_outside_.clear();
  RSP_RETURN_IF_ERROR(whole_.LoadState(in));
  // The whole map never predicts (its area does).
  if (!whole_.can_extract_area()) return in->Error("compressed EKF whole map");
  uint64_t count = 0;
  if (!in->GetCount(&count, sizeof(int64_t))) return in->Error("compressed EKF area");
  std::vector<int64_t> ids(count);
  std::unordered_set<int64_t> distinct;
  for (int64_t& id : ids) {
    if (!in->Get(&id) || !whole_.has_landmark(id) || !distinct.insert(id).second) {
      return in->Error("compressed EKF area ids");
    }
  }
  // The area as it was entered (C from the whole map, unchanged since), then as it is.
  EnterArea(ids);
  RSP_RETURN_IF_ERROR(area_->LoadState(in));
  if (!area_->LoadArea(in) || area_->area_ledger().ids != ids) {
    return in->Error("compressed EKF ledger");
  }
  Eigen::Vector2d center;
  uint64_t removed = 0;
  if (!in->GetMatrix(&center) || !in->GetCount(&removed, sizeof(int64_t))) {
    return in->Error("compressed EKF bookkeeping");
  }
  center_ = center;
  removed_outside_.assign(removed, 0);
  for (int64_t& id : removed_outside_) {
    if (!in->Get(&id)) return in->Error("compressed EKF removals");
    const auto it = outside_index_.find(id);
    if (it == outside_index_.end()) return in->Error("compressed EKF removals");
    outside_landmarks_[it->second].removed = true;
  }
  if (!LoadChanges(in, &changes_) || !in->Get(&global_updates_)) {
    return in->Error("compressed EKF bookkeeping");
  }
  AfterCorrection();
  return Status::Ok();
}

}  // namespace rsp::core
