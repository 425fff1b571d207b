#include "core/map/starting_map.h"

namespace rsp::core {

const char* MapModeName(MapMode mode) {
  switch (mode) {
    case MapMode::kMapping:
      return "mapping";
    case MapMode::kLocalization:
      return "localization";
    case MapMode::kContinue:
      return "continue";
  }
  return "?";
}

}  // namespace rsp::core
