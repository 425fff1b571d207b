#include "server/api/rate_buckets.h"

#include <algorithm>

namespace rsp::server {

bool RateBuckets::Take(const std::string& session, const std::string& principal, double rate,
                       Clock::time_point now, int tokens) {
  if (rate <= 0.0) return true;
  std::lock_guard<std::mutex> lock(mutex_);
  auto [it, created] = buckets_.try_emplace({session, principal}, Bucket{rate, now});
  Bucket& bucket = it->second;
  if (!created) {
    bucket.tokens = std::min(
        rate, bucket.tokens + rate * std::chrono::duration<double>(now - bucket.refilled).count());
    bucket.refilled = now;
  }
  const bool taken = bucket.tokens >= tokens;
  if (taken) bucket.tokens -= tokens;
  if (buckets_.size() > kMaxBuckets) {
    // A bucket idle for a second is full again, the same as none: those go.
    for (auto at = buckets_.begin(); at != buckets_.end();) {
      at =
          now - at->second.refilled >= std::chrono::seconds(1) ? buckets_.erase(at) : std::next(at);
    }
  }
  return taken;
}

size_t RateBuckets::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return buckets_.size();
}

}  // namespace rsp::server
