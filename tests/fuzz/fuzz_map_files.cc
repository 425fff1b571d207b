// Map files as CreateSessionFromMap and rsp-map read them: the bytes as a whole file (framing
// and CRC checks), then as the SavedMap payload of a well-framed file, validated into a
// starting map; a small valid map starts a relocalizing localization session and a continuing
// EKF, each fed a few scans' observations.
#include <google/protobuf/stubs/logging.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "common/framing.h"
#include "core/pipeline/slam_pipeline.h"
#include "proto/map_file.h"

namespace {

void Drive(const rsp::core::StartingMap& map) {
  using namespace rsp;
  core::PipelineOptions options;
  options.laser.max_range_m = 20.0;
  std::unique_ptr<core::SlamPipeline> pipeline;
  if (!core::SlamPipeline::Create(options, {}, &pipeline, map).ok()) return;
  for (int k = 0; k < 4; ++k) {
    core::OdometryPose odometry;
    odometry.time = 0.1 * k;
    odometry.pose = {0.2 * k, 0.0, 0.01 * k};
    pipeline->AddOdometry(odometry);
    core::ObservationSet set;
    set.time = 0.1 * k + 0.05;
    for (size_t i = 0; i < map.landmarks.size() && i < 12; ++i) {
      const Eigen::Vector2d l = map.landmarks[i].position;
      const double range = l.norm(), bearing = std::atan2(l.y(), l.x());
      if (!(range > 0.5 && range < 19.0) || std::abs(bearing) > 1.5) continue;
      core::RangeBearing z;
      z.range = range;
      z.bearing = bearing;
      z.covariance = Eigen::Vector2d(1e-4, 1e-4).asDiagonal();
      set.observations.push_back(z);
    }
    pipeline->AddObservations(set);
  }
  pipeline->Flush();
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);  // Parse errors come back as statuses.
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace rsp;
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  v1::SavedMap map;
  proto::DecodeMapFile(bytes, &map);
  const std::string framed =
      std::string(proto::kMapMagic, proto::kMapMagicBytes) + common::FrameRecord(bytes);
  if (!proto::DecodeMapFile(framed, &map).ok()) return 0;
  for (const core::MapMode mode : {core::MapMode::kLocalization, core::MapMode::kContinue}) {
    core::StartingMap start;
    const bool relocalize = mode == core::MapMode::kLocalization;
    if (!proto::ToStartingMap(map, mode, relocalize, &start).ok()) return 0;
    if (start.landmarks.size() <= 300) Drive(start);
  }
  return 0;
}
