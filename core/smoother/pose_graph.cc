#include "core/smoother/pose_graph.h"

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <memory>
#include <unordered_map>

#include "core/common/angle.h"
#include "core/common/validate.h"

namespace rsp::core {

Status SmootherOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckCount(window_poses, 1, 100000, "smoother.window_poses"));
  RSP_RETURN_IF_ERROR(CheckCount(window_iterations, 1, 1000, "smoother.window_iterations"));
  RSP_RETURN_IF_ERROR(
      CheckCount(window_fixed_sightings, 0, 100000, "smoother.window_fixed_sightings"));
  RSP_RETURN_IF_ERROR(CheckCount(full_iterations, 1, 10000, "smoother.full_iterations"));
  RSP_RETURN_IF_ERROR(
      CheckCount(loop_closure_gap_poses, 1, 1000000, "smoother.loop_closure_gap_poses"));
  RSP_RETURN_IF_ERROR(CheckCount(full_every_poses, 1, 1000000, "smoother.full_every_poses"));
  RSP_RETURN_IF_ERROR(CheckCount(merge_after_poses, 1, 1000000, "smoother.merge_after_poses"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(drift_scale, "smoother.drift_scale"));
  RSP_RETURN_IF_ERROR(CheckPositive(keyframe_interval_s, "smoother.keyframe_interval_s"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(merge_max_added_chi2, "smoother.merge_max_added_chi2"));
  RSP_RETURN_IF_ERROR(CheckCount(merge_test_sightings, 1, 100000, "smoother.merge_test_sightings"));
  return CheckPositive(loss_scale, "smoother.loss_scale");
}

template <int N>
Eigen::Matrix<double, N, N> SqrtInformation(const Eigen::Matrix<double, N, N>& covariance) {
  const Eigen::Matrix<double, N, N> information = covariance.inverse();
  return Eigen::LLT<Eigen::Matrix<double, N, N>>(0.5 * (information + information.transpose()))
      .matrixU();
}
template Eigen::Matrix2d SqrtInformation<2>(const Eigen::Matrix2d&);
template Eigen::Matrix3d SqrtInformation<3>(const Eigen::Matrix3d&);

void PoseGraph::AddSighting(const SightingFactor& factor) {
  const int index = static_cast<int>(sightings.size());
  sightings.push_back(factor);
  sightings_of_pose[factor.pose].push_back(index);
  landmarks[factor.landmark].sightings.push_back(index);
}

void PoseGraph::Save(StateWriter* out) const {
  out->Put<uint64_t>(robots.size());
  for (const GraphRobot& robot : robots) {
    out->Put(robot.first_pose);
    out->PutMatrix(robot.first_pose_prior);
    out->PutMatrix(robot.first_pose_sqrt_information);
    out->PutMatrix(robot.odometry_calibration);
    out->Put(robot.range_bias);
  }
  out->Put<uint64_t>(poses.size());
  for (const GraphPose& pose : poses) {
    out->Put(pose.time);
    out->PutMatrix(pose.x);
    out->Put(pose.robot);
    out->Put(pose.previous);
  }
  for (const OdometryFactor& factor : odometry) {
    out->PutMatrix(factor.delta);
    out->PutMatrix(factor.J_c);
    out->PutMatrix(factor.c0);
    out->PutMatrix(factor.sqrt_information);
  }
  out->Put<uint64_t>(landmarks.size());
  for (const GraphLandmark& landmark : landmarks) {
    out->Put(landmark.id);
    out->Put(landmark.known_id);
    out->PutMatrix(landmark.position);
    out->Put<uint8_t>(landmark.removed);
  }
  out->Put<uint64_t>(sightings.size());
  for (const SightingFactor& factor : sightings) {
    out->Put(factor.pose);
    out->Put(factor.landmark);
    out->PutMatrix(factor.z);
    out->PutMatrix(factor.sqrt_information);
  }
  out->Put<uint64_t>(robot_sightings.size());
  for (const RobotSightingFactor& factor : robot_sightings) {
    out->Put(factor.pose);
    out->Put(factor.observed_pose);
    out->PutMatrix(factor.offset);
    out->PutMatrix(factor.observed_offset);
    out->PutMatrix(factor.z);
    out->PutMatrix(factor.sqrt_information);
  }
  out->PutMatrix(calibration_prior_weight);
  out->Put(range_bias_prior_weight);
}

bool PoseGraph::Load(StateReader* in) {
  *this = PoseGraph();
  const bool team = in->layout() >= 8;  // Before: one robot, its parameters at the end.
  uint64_t count = 0;
  if (team) {
    if (!in->GetCount(&count, sizeof(int) + 4 * sizeof(double)) || count == 0) return false;
    robots.resize(count);
    for (GraphRobot& robot : robots) {
      if (!in->Get(&robot.first_pose) || !in->GetMatrix(&robot.first_pose_prior) ||
          !in->GetMatrix(&robot.first_pose_sqrt_information) ||
          !in->GetMatrix(&robot.odometry_calibration) || !in->Get(&robot.range_bias)) {
        return false;
      }
    }
  }
  if (!in->GetCount(&count, sizeof(double))) return false;
  poses.resize(count);
  sightings_of_pose.resize(count);
  for (size_t k = 0; k < poses.size(); ++k) {
    GraphPose& pose = poses[k];
    if (!in->Get(&pose.time) || !in->GetMatrix(&pose.x)) return false;
    pose.previous = static_cast<int>(k) - 1;
    if (team && (!in->Get(&pose.robot) || !in->Get(&pose.previous))) return false;
    // A chain runs forward within one robot.
    if (pose.robot < 0 || pose.robot >= static_cast<int>(robots.size()) || pose.previous < -1 ||
        pose.previous >= static_cast<int>(k) ||
        (pose.previous >= 0 && poses[pose.previous].robot != pose.robot)) {
      return false;
    }
  }
  for (const GraphRobot& robot : robots) {
    // -1: a robot that has no keyframe yet.
    if (robot.first_pose < -1 || robot.first_pose >= static_cast<int>(poses.size())) return false;
  }
  odometry.resize(count == 0 ? 0 : count - 1);
  for (OdometryFactor& factor : odometry) {
    if (!in->GetMatrix(&factor.delta) || !in->GetMatrix(&factor.J_c) ||
        !in->GetMatrix(&factor.c0) || !in->GetMatrix(&factor.sqrt_information)) {
      return false;
    }
  }
  if (!in->GetCount(&count, sizeof(int64_t))) return false;
  landmarks.resize(count);
  for (GraphLandmark& landmark : landmarks) {
    uint8_t removed = 0;
    if (!in->Get(&landmark.id) || !in->Get(&landmark.known_id) ||
        !in->GetMatrix(&landmark.position) || !in->Get(&removed) || removed > 1) {
      return false;
    }
    landmark.removed = removed;
  }
  const auto valid_pose = [&](int k) { return k >= 0 && k < static_cast<int>(poses.size()); };
  if (!in->GetCount(&count, 2 * sizeof(int))) return false;
  for (uint64_t k = 0; k < count; ++k) {
    SightingFactor factor;
    if (!in->Get(&factor.pose) || !in->Get(&factor.landmark) || !in->GetMatrix(&factor.z) ||
        !in->GetMatrix(&factor.sqrt_information)) {
      return false;
    }
    if (!valid_pose(factor.pose) || factor.landmark < 0 ||
        factor.landmark >= static_cast<int>(landmarks.size())) {
      return false;
    }
    AddSighting(factor);
  }
  if (!team) {
    GraphRobot& robot = robots[0];
    return in->GetMatrix(&robot.first_pose_prior) &&
           in->GetMatrix(&robot.first_pose_sqrt_information) &&
           in->GetMatrix(&robot.odometry_calibration) && in->Get(&robot.range_bias) &&
           in->GetMatrix(&calibration_prior_weight) && in->Get(&range_bias_prior_weight);
  }
  if (!in->GetCount(&count, 2 * sizeof(int))) return false;
  robot_sightings.resize(count);
  for (RobotSightingFactor& factor : robot_sightings) {
    if (!in->Get(&factor.pose) || !in->Get(&factor.observed_pose) ||
        !in->GetMatrix(&factor.offset) || !in->GetMatrix(&factor.observed_offset) ||
        !in->GetMatrix(&factor.z) || !in->GetMatrix(&factor.sqrt_information) ||
        !valid_pose(factor.pose) || !valid_pose(factor.observed_pose)) {
      return false;
    }
  }
  return in->GetMatrix(&calibration_prior_weight) && in->Get(&range_bias_prior_weight);
}

namespace {

// Pose k+1 seen from pose k against the calibrated odometry (automatic derivatives).
struct OdometryResidual {
  const OdometryFactor* factor;

  template <typename T>
  bool operator()(const T* a, const T* b, const T* c, T* residual) const {
    using Vector3 = Eigen::Matrix<T, 3, 1>;
    const Vector3 calibration(c[0], c[1], c[2]);
    const Vector3 expected =
        factor->delta.cast<T>() + factor->J_c.cast<T>() * (calibration - factor->c0.cast<T>());
    const T cos_a = cos(a[2]), sin_a = sin(a[2]);
    const T dx = b[0] - a[0], dy = b[1] - a[1];
    const T dtheta = b[2] - a[2] - expected(2);
    const Vector3 error(cos_a * dx + sin_a * dy - expected(0),
                        -sin_a * dx + cos_a * dy - expected(1), atan2(sin(dtheta), cos(dtheta)));
    Eigen::Map<Vector3> out(residual);
    out = factor->sqrt_information.cast<T>() * error;
    return true;
  }
};

// A landmark's range and bearing from a pose, with the range bias; the observation model
// gives the Jacobians, so any ObservationModel works unchanged.
class SightingCost : public ceres::SizedCostFunction<2, 3, 2, 1> {
 public:
  SightingCost(const ObservationModel& sensor, const SightingFactor& factor)
      : sensor_(sensor), factor_(factor) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const Pose2 pose{parameters[0][0], parameters[0][1], parameters[0][2]};
    const Eigen::Vector2d landmark(parameters[1][0], parameters[1][1]);
    Eigen::Matrix<double, 2, 3> J_pose;
    Eigen::Matrix2d J_landmark;
    Eigen::Vector2d z_hat = sensor_.Predict(pose, landmark, &J_pose, &J_landmark);
    const Eigen::Vector2d error(z_hat.x() + parameters[2][0] - factor_.z.x(),
                                WrapAngle(z_hat.y() - factor_.z.y()));
    const Eigen::Matrix2d& L = factor_.sqrt_information;
    Eigen::Map<Eigen::Vector2d> out(residuals);
    out = L * error;
    if (jacobians) {
      using RowMajor23 = Eigen::Matrix<double, 2, 3, Eigen::RowMajor>;
      using RowMajor22 = Eigen::Matrix<double, 2, 2, Eigen::RowMajor>;
      if (jacobians[0]) Eigen::Map<RowMajor23>{jacobians[0]} = L * J_pose;
      if (jacobians[1]) Eigen::Map<RowMajor22>{jacobians[1]} = L * J_landmark;
      if (jacobians[2]) Eigen::Map<Eigen::Vector2d>{jacobians[2]} = L.col(0);
    }
    return true;
  }

 private:
  const ObservationModel& sensor_;
  const SightingFactor& factor_;
};

// Another robot's origin (its marker) from a pose, with the observer's range bias.
class RobotSightingCost : public ceres::SizedCostFunction<2, 3, 3, 1> {
 public:
  RobotSightingCost(const ObservationModel& sensor, const RobotSightingFactor& factor)
      : sensor_(sensor), factor_(factor) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const Pose2 keyframe{parameters[0][0], parameters[0][1], parameters[0][2]};
    const Pose2 pose = keyframe.Compose(Pose2::FromVector(factor_.offset));
    // The other robot's origin, its offset past its keyframe (the marker is on the origin).
    const double theta = parameters[1][2];
    const Eigen::Matrix2d R = Eigen::Rotation2Dd(theta).toRotationMatrix();
    const Eigen::Matrix2d dR = Eigen::Rotation2Dd(theta + kPi / 2).toRotationMatrix();
    const Eigen::Vector2d d = factor_.observed_offset.head<2>();
    const Eigen::Vector2d point = Eigen::Vector2d(parameters[1][0], parameters[1][1]) + R * d;
    Eigen::Matrix<double, 2, 3> J_pose;
    Eigen::Matrix2d J_point;
    Eigen::Vector2d z_hat = sensor_.Predict(pose, point, &J_pose, &J_point);
    const Eigen::Vector2d error(z_hat.x() + parameters[2][0] - factor_.z.x(),
                                WrapAngle(z_hat.y() - factor_.z.y()));
    const Eigen::Matrix2d& L = factor_.sqrt_information;
    Eigen::Map<Eigen::Vector2d> out(residuals);
    out = L * error;
    if (jacobians) {
      using RowMajor23 = Eigen::Matrix<double, 2, 3, Eigen::RowMajor>;
      if (jacobians[0]) {
        const Eigen::Vector2d o = factor_.offset.head<2>();
        Eigen::Matrix3d J_compose = Eigen::Matrix3d::Identity();  // d pose / d keyframe.
        J_compose.block<2, 1>(0, 2) =
            Eigen::Rotation2Dd(keyframe.theta + kPi / 2).toRotationMatrix() * o;
        Eigen::Map<RowMajor23>{jacobians[0]} = L * J_pose * J_compose;
      }
      if (jacobians[1]) {
        Eigen::Map<RowMajor23> J{jacobians[1]};
        J.leftCols<2>() = L * J_point;
        J.col(2) = L * J_point * (dR * d);
      }
      if (jacobians[2]) Eigen::Map<Eigen::Vector2d>{jacobians[2]} = L.col(0);
    }
    return true;
  }

 private:
  const ObservationModel& sensor_;
  const RobotSightingFactor& factor_;
};

struct PosePrior {
  const GraphRobot* robot;
  template <typename T>
  bool operator()(const T* x, T* residual) const {
    const Eigen::Matrix<T, 3, 1> prior = robot->first_pose_prior.cast<T>();
    const T dtheta = x[2] - prior(2);
    const Eigen::Matrix<T, 3, 1> error(x[0] - prior(0), x[1] - prior(1),
                                       atan2(sin(dtheta), cos(dtheta)));
    Eigen::Map<Eigen::Matrix<T, 3, 1>> out(residual);
    out = robot->first_pose_sqrt_information.cast<T>() * error;
    return true;
  }
};

struct CalibrationPrior {
  Eigen::Vector3d weight;
  template <typename T>
  bool operator()(const T* c, T* residual) const {
    residual[0] = T(weight(0)) * (c[0] - T(1.0));
    residual[1] = T(weight(1)) * (c[1] - T(1.0));
    residual[2] = T(weight(2)) * c[2];
    return true;
  }
};

struct RangeBiasPrior {
  double weight;
  template <typename T>
  bool operator()(const T* b, T* residual) const {
    residual[0] = T(weight) * b[0];
    return true;
  }
};

std::unique_ptr<ceres::LossFunction> MakeLoss(const SmootherOptions& options) {
  switch (options.loss) {
    case RobustLoss::kHuber:
      return std::make_unique<ceres::HuberLoss>(options.loss_scale);
    case RobustLoss::kCauchy:
      return std::make_unique<ceres::CauchyLoss>(options.loss_scale);
    case RobustLoss::kNone:
      break;
  }
  return nullptr;
}

// The sightings a scope uses, and the landmarks it frees (those a free pose saw).
void CollectSightings(const SolveScope& scope, const PoseGraph& graph, std::vector<int>* used,
                      std::vector<int>* free_landmarks) {
  std::vector<char> is_free(graph.landmarks.size(), 0);
  for (int k = scope.first_free_pose; k < static_cast<int>(graph.poses.size()); ++k) {
    for (const int s : graph.sightings_of_pose[k]) {
      const int j = graph.sightings[s].landmark;
      if (graph.landmarks[j].removed) continue;
      used->push_back(s);
      is_free[j] = 1;
    }
  }
  for (int j = 0; j < static_cast<int>(graph.landmarks.size()); ++j) {
    if (!is_free[j]) continue;
    free_landmarks->push_back(j);
    // Its sightings from fixed poses, newest first, up to the cap.
    const std::vector<int>& all = graph.landmarks[j].sightings;
    int taken = 0;
    for (auto it = all.rbegin(); it != all.rend(); ++it) {
      if (graph.sightings[*it].pose >= scope.first_free_pose) continue;
      if (scope.fixed_sightings_per_landmark > 0 && taken == scope.fixed_sightings_per_landmark) {
        break;
      }
      used->push_back(*it);
      ++taken;
    }
  }
}

// The marginals of one pose and the free landmarks: blocks of (J^T J)^-1 over the free
// variables, J the whitened (and robustified) Jacobian at the solution. Dense: a window is small.
void WindowCovariance(int pose, const std::vector<int>& other_poses, PoseGraph* graph,
                      ceres::Problem* problem, SolveReport* report) {
  double* wanted = graph->poses[pose].x.data();
  if (!problem->HasParameterBlock(wanted) || problem->IsParameterBlockConstant(wanted)) return;
  ceres::Problem::EvaluateOptions options;
  options.num_threads = 1;
  // The graph's order, not Problem::GetParameterBlocks' (by address): the covariance's bits
  // must not depend on where the allocator put the blocks (a restored session, or one in a
  // process that ran other work first, has them elsewhere).
  std::vector<double*> blocks;
  for (auto& graph_pose : graph->poses) blocks.push_back(graph_pose.x.data());
  for (auto& landmark : graph->landmarks) blocks.push_back(landmark.position.data());
  for (auto& robot : graph->robots) {
    blocks.push_back(robot.odometry_calibration.data());
    blocks.push_back(&robot.range_bias);
  }
  int size = 0, pose_at = -1;
  std::unordered_map<const double*, int> offset;
  for (double* block : blocks) {
    if (!problem->HasParameterBlock(block) || problem->IsParameterBlockConstant(block)) continue;
    options.parameter_blocks.push_back(block);
    offset[block] = size;
    if (block == wanted) pose_at = size;
    size += problem->ParameterBlockTangentSize(block);
  }
  ceres::CRSMatrix crs;
  if (!problem->Evaluate(options, nullptr, nullptr, nullptr, &crs)) return;
  Eigen::MatrixXd information = Eigen::MatrixXd::Zero(size, size);
  for (int row = 0; row < crs.num_rows; ++row) {
    for (int a = crs.rows[row]; a < crs.rows[row + 1]; ++a) {
      for (int b = crs.rows[row]; b < crs.rows[row + 1]; ++b) {
        information(crs.cols[a], crs.cols[b]) += crs.values[a] * crs.values[b];
      }
    }
  }
  // The columns asked for: the pose's and each free landmark's.
  std::vector<int> columns{pose_at, pose_at + 1, pose_at + 2};
  std::vector<int> landmark_at;
  for (const int j : report->free_landmarks) {
    landmark_at.push_back(offset.at(graph->landmarks[j].position.data()));
    columns.push_back(landmark_at.back());
    columns.push_back(landmark_at.back() + 1);
  }
  std::vector<std::pair<int, int>> others;  // (pose, its column), for the free ones.
  for (const int k : other_poses) {
    const auto at = offset.find(graph->poses[k].x.data());
    if (k == pose || at == offset.end()) continue;
    others.emplace_back(k, static_cast<int>(columns.size()));
    for (int i = 0; i < 3; ++i) columns.push_back(at->second + i);
  }
  Eigen::MatrixXd unit = Eigen::MatrixXd::Zero(size, static_cast<int>(columns.size()));
  for (size_t c = 0; c < columns.size(); ++c) unit(columns[c], static_cast<int>(c)) = 1.0;
  const Eigen::LLT<Eigen::MatrixXd> llt(information);
  if (llt.info() != Eigen::Success) return;
  const Eigen::MatrixXd covariance = llt.solve(unit);  // size x columns.
  report->pose_covariance = covariance.block<3, 3>(pose_at, 0);
  for (size_t k = 0; k < landmark_at.size(); ++k) {
    const int column = 3 + 2 * static_cast<int>(k);
    report->landmark_covariance.push_back(covariance.block<2, 2>(landmark_at[k], column));
    report->cross_covariance.push_back(covariance.block<3, 2>(pose_at, column));
  }
  for (const auto& [k, column] : others) {
    report->other_pose_covariance.emplace_back(
        k, covariance.block<3, 3>(offset.at(graph->poses[k].x.data()), column));
  }
  report->covariance_ok = true;
}

}  // namespace

void EvaluateRobotSighting(const RobotSightingFactor& factor, const ObservationModel& sensor,
                           const Eigen::Vector3d& a, const Eigen::Vector3d& b, double range_bias,
                           Eigen::Vector2d* residual, Eigen::Matrix<double, 2, 3>* J_a,
                           Eigen::Matrix<double, 2, 3>* J_b, Eigen::Vector2d* J_bias) {
  const RobotSightingCost cost(sensor, factor);
  const double* parameters[3] = {a.data(), b.data(), &range_bias};
  Eigen::Matrix<double, 2, 3, Eigen::RowMajor> ja, jb;
  double* jacobians[3] = {ja.data(), jb.data(), J_bias->data()};
  cost.Evaluate(parameters, residual->data(), jacobians);
  *J_a = ja;
  *J_b = jb;
}

double SightingChi2(const PoseGraph& graph, const GraphSensors& sensors, int sighting) {
  const SightingFactor& factor = graph.sightings[sighting];
  const GraphPose& pose = graph.poses[factor.pose];
  const Eigen::Vector3d& x = pose.x;
  const Eigen::Vector2d z_hat = sensors[pose.robot]->Predict(
      Pose2{x.x(), x.y(), x.z()}, graph.landmarks[factor.landmark].position, nullptr, nullptr);
  const Eigen::Vector2d error(z_hat.x() + graph.robots[pose.robot].range_bias - factor.z.x(),
                              WrapAngle(z_hat.y() - factor.z.y()));
  return (factor.sqrt_information * error).squaredNorm();
}

SolveReport SolvePoseGraph(const SolveScope& scope, const SmootherOptions& options,
                           const GraphSensors& sensors, PoseGraph* graph) {
  SolveReport report;
  const int n = static_cast<int>(graph->poses.size());
  if (n == 0) return report;
  const int first_free = std::clamp(scope.first_free_pose, 0, n - 1);
  SolveScope effective = scope;
  effective.first_free_pose = first_free;

  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  const std::unique_ptr<ceres::LossFunction> loss = MakeLoss(options);
  const auto pose_block = [&](int k) { return graph->poses[k].x.data(); };

  for (int k = std::max(first_free, 1); k < n; ++k) {
    const GraphPose& pose = graph->poses[k];
    if (pose.previous < 0) continue;
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<OdometryResidual, 3, 3, 3, 3>(
                                 new OdometryResidual{&graph->odometry[k - 1]}),
                             nullptr, pose_block(pose.previous), pose_block(k),
                             graph->robots[pose.robot].odometry_calibration.data());
  }
  std::vector<int> used;
  CollectSightings(effective, *graph, &used, &report.free_landmarks);
  for (const int s : used) {
    const SightingFactor& factor = graph->sightings[s];
    const int robot = graph->poses[factor.pose].robot;
    problem.AddResidualBlock(
        new SightingCost(*sensors[robot], factor), loss.get(), pose_block(factor.pose),
        graph->landmarks[factor.landmark].position.data(), &graph->robots[robot].range_bias);
  }
  for (const RobotSightingFactor& factor : graph->robot_sightings) {
    if (factor.pose < first_free && factor.observed_pose < first_free) continue;
    const int robot = graph->poses[factor.pose].robot;
    problem.AddResidualBlock(new RobotSightingCost(*sensors[robot], factor), loss.get(),
                             pose_block(factor.pose), pose_block(factor.observed_pose),
                             &graph->robots[robot].range_bias);
  }
  for (int k = 0; k < first_free; ++k) {
    if (problem.HasParameterBlock(pose_block(k))) problem.SetParameterBlockConstant(pose_block(k));
  }
  for (const GraphRobot& robot : graph->robots) {
    if (robot.first_pose < first_free) continue;  // Fixed, or not started.
    double* x0 = pose_block(robot.first_pose);
    if (robot.first_pose_sqrt_information.isZero()) {
      if (problem.HasParameterBlock(x0)) problem.SetParameterBlockConstant(x0);
    } else {
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<PosePrior, 3, 3>(new PosePrior{&robot}), nullptr, x0);
    }
  }
  // Each robot's calibration: free in a full optimization where enabled, else constant.
  for (GraphRobot& robot : graph->robots) {
    double* calibration = robot.odometry_calibration.data();
    if (problem.HasParameterBlock(calibration)) {
      const Eigen::Vector3d& weight = graph->calibration_prior_weight;
      std::vector<int> fixed;
      for (int i = 0; i < 3; ++i) {
        if (!scope.calibration_free || weight(i) == 0.0) fixed.push_back(i);
      }
      if (fixed.size() == 3) {
        problem.SetParameterBlockConstant(calibration);
      } else {
        problem.AddResidualBlock(
            new ceres::AutoDiffCostFunction<CalibrationPrior, 3, 3>(new CalibrationPrior{weight}),
            nullptr, calibration);
        if (!fixed.empty()) problem.SetManifold(calibration, new ceres::SubsetManifold(3, fixed));
      }
    }
    double* range_bias = &robot.range_bias;
    if (problem.HasParameterBlock(range_bias)) {
      if (!scope.calibration_free || graph->range_bias_prior_weight == 0.0) {
        problem.SetParameterBlockConstant(range_bias);
      } else {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<RangeBiasPrior, 1, 1>(
                                     new RangeBiasPrior{graph->range_bias_prior_weight}),
                                 nullptr, range_bias);
      }
    }
  }

  ceres::Solver::Options solver_options;
  // A window is a few dozen poses: their dense Schur complement (landmarks eliminated) beats a
  // sparse factorization and its ordering.
  solver_options.linear_solver_type =
      first_free > 0 ? ceres::DENSE_SCHUR : ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options.max_num_iterations = scope.max_iterations;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  report.iterations = static_cast<int>(summary.iterations.size());
  report.initial_cost = summary.initial_cost;
  report.final_cost = summary.final_cost;
  for (int k = first_free; k < n; ++k) graph->poses[k].x.z() = WrapAngle(graph->poses[k].x.z());

  if (scope.covariance) {
    WindowCovariance(scope.covariance_pose < 0 ? n - 1 : scope.covariance_pose, scope.other_poses,
                     graph, &problem, &report);
  }
  return report;
}

}  // namespace rsp::core
