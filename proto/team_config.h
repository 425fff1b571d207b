#ifndef RSP_PROTO_TEAM_CONFIG_H_
#define RSP_PROTO_TEAM_CONFIG_H_

#include "core/pipeline/team_pipeline.h"
#include "proto/rsp/v1/rsp.pb.h"

// CreateSessionRequest.team <-> core::TeamSetup: the robots of a team session and the team's
// options.
namespace rsp::proto {

namespace pb = ::rsp::v1;

// Each robot's start and unknown start, its own options (`session` with the robot's config laid
// over it: its extractors, when it names any, replace the session's), and the team's options.
// INVALID_ARGUMENT names the field: fewer than 2 or more than TeamPipeline::kMaxRobots robots,
// a malformed start, a robot's invalid config. The team itself is checked where it is built
// (core::TeamPipeline::Create).
core::Status FromProto(const pb::TeamConfig& config, const pb::SessionConfig& session,
                       core::TeamSetup* team);

// The team's options and each robot's start (not the robots' own configs).
void ToProto(const core::TeamSetup& team, pb::TeamConfig* config);

// A start pose and row-major 3x3 covariance (empty: 1e-8 I), as CreateSessionRequest and
// TeamRobot give it; errors name `field`_pose and `field`_covariance.
core::Status FromProto(const pb::Pose2& pose, const google::protobuf::RepeatedField<double>& cov,
                       const std::string& field, core::PoseEstimate* start);

}  // namespace rsp::proto

#endif  // RSP_PROTO_TEAM_CONFIG_H_
