#ifndef RSP_SERVER_API_LANDMARK_BUDGET_H_
#define RSP_SERVER_API_LANDMARK_BUDGET_H_

#include <cstddef>

#include "proto/rsp/v1/rsp.pb.h"

namespace rsp::server {

// Fills messages with landmarks up to a size limit; the rest of a map message (pose with
// covariance, counts) fits in a margin kept free. GetMap pages and Watch splits with it.
class LandmarkBudget {
 public:
  explicit LandmarkBudget(size_t limit)
      : budget_(limit > 2 * kMarginBytes ? limit - kMarginBytes : limit / 2) {}
  // Counts a landmark in: false when it would pass the budget. The first always goes in, so
  // that a tiny limit still makes progress.
  bool Take(const ::rsp::v1::Landmark& landmark) {
    bytes_ += landmark.ByteSizeLong() + 4;  // Tag and length of the repeated field.
    return ++taken_ == 1 || bytes_ <= budget_;
  }
  void Reset() { bytes_ = taken_ = 0; }

 private:
  static constexpr size_t kMarginBytes = 1024;
  const size_t budget_;
  size_t bytes_ = 0, taken_ = 0;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_API_LANDMARK_BUDGET_H_
