#ifndef RSP_SERVER_API_RATE_BUCKETS_H_
#define RSP_SERVER_API_RATE_BUCKETS_H_

#include <chrono>
#include <map>
#include <mutex>
#include <string>
#include <utility>

// The ingest rate limit's token buckets, one per principal per session and shared by all of
// that principal's streams into it: a fresh stream id starts from the same bucket, so it
// cannot buy a new burst. Thread-safe.
namespace rsp::server {

class RateBuckets {
 public:
  using Clock = std::chrono::steady_clock;

  // Takes `tokens` (a message's inputs) from (session, principal)'s bucket of `rate` per second
  // with a burst of one second's worth; false, taking none, when it holds fewer. A rate of 0 or
  // less is no limit.
  bool Take(const std::string& session, const std::string& principal, double rate,
            Clock::time_point now = Clock::now(), int tokens = 1);

  size_t size() const;  // Buckets held (bounded: full ones are forgotten past kMaxBuckets).

  static constexpr size_t kMaxBuckets = 4096;

 private:
  struct Bucket {
    double tokens = 0.0;
    Clock::time_point refilled;
  };

  mutable std::mutex mutex_;  // Guards buckets_.
  std::map<std::pair<std::string, std::string>, Bucket> buckets_;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_API_RATE_BUCKETS_H_
