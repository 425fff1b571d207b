#ifndef RSP_CORE_MAP_STARTING_MAP_H_
#define RSP_CORE_MAP_STARTING_MAP_H_

#include <vector>

#include "core/filter/slam_filter.h"

namespace rsp::core {

// What a session does with the map it starts from.
enum class MapMode {
  kMapping,       // No saved map: build one (the default).
  kLocalization,  // Track the robot on a saved map; landmarks fixed, none added or removed.
  kContinue,      // Extend a saved map: its landmarks start with their saved covariances.
};

// "mapping", "localization", "continue".
const char* MapModeName(MapMode mode);

struct StartingMap {
  MapMode mode = MapMode::kMapping;
  std::vector<LandmarkEstimate> landmarks;  // The saved map's confirmed landmarks.
  // Localization only: the initial pose is unknown; it is found by matching the first scans'
  // observations against the map (relocalization).
  bool pose_unknown = false;
};

}  // namespace rsp::core

#endif  // RSP_CORE_MAP_STARTING_MAP_H_
