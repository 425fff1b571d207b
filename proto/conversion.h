#ifndef RSP_PROTO_CONVERSION_H_
#define RSP_PROTO_CONVERSION_H_

#include <grpcpp/support/status.h>

#include <cstdint>

#include "core/filter/slam_filter.h"
#include "core/map/relocalizer.h"
#include "core/pipeline/consistency_monitor.h"
#include "core/sensor/measurements.h"
#include "proto/rsp/v1/rsp.pb.h"

// Conversion of rsp.v1 messages to and from core types: what clients, the bridge, the
// benchmarks and the server share. Configs are in config_options.h; the server's own session
// types convert in server/api/session_conversion.h.
namespace rsp::proto {

namespace pb = ::rsp::v1;

// The most inputs one SensorMessage.batch holds (the server refuses more).
inline constexpr int kMaxBatchInputs = 256;
// The highest WatchRequest.max_update_rate_hz the server takes.
inline constexpr double kMaxWatchUpdateRateHz = 1000.0;

// The one mapping from core errors to gRPC statuses.
grpc::Status ToGrpcStatus(const core::Status& status);

core::Pose2 FromProto(const pb::Pose2& pose);
void ToProto(const core::Pose2& pose, pb::Pose2* out);

// Initial pose and covariance of a CreateSessionRequest (empty covariance: 1e-8 I).
core::Status FromProto(const pb::CreateSessionRequest& request, core::PoseEstimate* initial);

// Sensor messages as a client sends them.
pb::SensorMessage ToProto(uint64_t sequence, const core::OdometryPose& odometry);
pb::SensorMessage ToProto(uint64_t sequence, const core::ControlInput& control);
pb::SensorMessage ToProto(uint64_t sequence, const core::LaserScan& scan);
pb::SensorMessage ToProto(uint64_t sequence, const core::ObservationSet& observations);

// A scan or observation payload of a sensor message at `time`. Observations without a
// covariance get `default_covariance`; a malformed covariance is INVALID_ARGUMENT.
core::LaserScan FromProto(const pb::LaserScan& scan, double time);
core::Status FromProto(const pb::Observations& observations, double time,
                       const Eigen::Matrix2d& default_covariance, core::ObservationSet* out);

void ToProto(const core::PoseEstimate& pose, pb::PoseEstimate* out);
void ToProto(const core::LandmarkEstimate& landmark, pb::Landmark* out);
core::PoseEstimate FromProto(const pb::PoseEstimate& pose);
core::LandmarkEstimate FromProto(const pb::Landmark& landmark);
void ToProto(const core::RelocalizationStatus& status, pb::LocalizationStatus* out);
void ToProto(const core::ConsistencyReport& report, pb::ConsistencyStatus* out);
void ToProto(const core::CalibrationEstimate& calibration, pb::CalibrationStatus* out);
core::ConsistencyReport FromProto(const pb::ConsistencyStatus& status);
core::CalibrationEstimate FromProto(const pb::CalibrationStatus& status);

}  // namespace rsp::proto

#endif  // RSP_PROTO_CONVERSION_H_
