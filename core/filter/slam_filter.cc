#include "core/filter/slam_filter.h"

#include <string>

namespace rsp::core {

Status CheckMatches(const std::vector<RangeBearing>& observations,
                    const std::vector<Match>& matches, const std::function<bool(int64_t)>& mapped) {
  for (const Match& match : matches) {
    if (match.observation < 0 || match.observation >= static_cast<int>(observations.size())) {
      return Status::InvalidArgument("match names observation " +
                                     std::to_string(match.observation) + " of " +
                                     std::to_string(observations.size()));
    }
    if (!mapped(match.landmark_id)) {
      return Status::InvalidArgument("match names landmark " + std::to_string(match.landmark_id) +
                                     ", which is not mapped");
    }
  }
  return Status::Ok();
}

}  // namespace rsp::core
