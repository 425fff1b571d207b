#include "core/map/starting_map.h"

#include "core/common/enum_names.h"

namespace rsp::core {

const char* MapModeName(MapMode mode) {
  static constexpr EnumName<MapMode> kNames[] = {{MapMode::kMapping, "mapping"},
                                                 {MapMode::kLocalization, "localization"},
                                                 {MapMode::kContinue, "continue"}};
  return NameOf(kNames, mode, "?");
}

}  // namespace rsp::core
