#ifndef RSP_SERVER_SESSION_STREAM_SEQUENCES_H_
#define RSP_SERVER_SESSION_STREAM_SEQUENCES_H_

#include <cstdint>
#include <deque>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>

#include "core/common/state_io.h"

namespace rsp::server {

// FNV-1a over a message's bytes as they arrived, fed in pieces (a gRPC buffer's slices): what a
// re-send is compared with. Not a defence against a forger: only the stream's own client can
// send on it.
class MessageDigest {
 public:
  void Add(std::string_view bytes) {
    for (const char c : bytes) {
      value_ = (value_ ^ static_cast<unsigned char>(c)) * 0x100000001b3ull;
    }
  }
  // Never 0: that stands for "not known" (a journal written before digests).
  uint64_t value() const { return value_ == 0 ? 1 : value_; }

 private:
  uint64_t value_ = 0xcbf29ce484222325ull;
};

// One session's sequence bookkeeping per stream: the last sequence handled and the digests of
// the most recent messages. It tells a message's place apart: the next one (perhaps past a jump,
// whose range it reports), an exact re-send of a handled one (a duplicate), a different message
// that reuses a handled number, or one it cannot compare (older than the digests kept, or a
// number the stream jumped over). Not thread-safe: the session guards it.
class StreamSequences {
 public:
  // Per stream; more than a client has in flight when its link drops.
  static constexpr size_t kRecentDigests = 4096;

  enum class Place { kNext, kResend, kReused, kUnknown };
  struct Verdict {
    Place place = Place::kNext;
    uint64_t last = 0;  // The stream's last sequence.
    // kNext past a jump: the numbers [skipped_first, skipped_last] never arrived.
    uint64_t skipped_first = 0;
    uint64_t skipped_last = 0;
    bool skipped() const { return skipped_last >= skipped_first && skipped_first > 0; }
  };

  // Where `sequence` with `digest` (0: not known) stands on `stream`.
  Verdict Check(const std::string& stream, uint64_t sequence, uint64_t digest) const;
  // `sequence` was handled (applied or rejected for good): it is the stream's last.
  void Record(const std::string& stream, uint64_t sequence, uint64_t digest);

  uint64_t Last(const std::string& stream) const;
  uint64_t skipped() const { return skipped_; }  // Numbers jumped over, all streams.

  // Snapshots: the last sequences as every layout holds them, and from layout 4 on the
  // skipped count and the digests.
  void SaveLast(core::StateWriter* out) const;
  bool LoadLast(core::StateReader* in);
  void SaveRecent(core::StateWriter* out) const;
  bool LoadRecent(core::StateReader* in);

 private:
  struct Stream {
    uint64_t last = 0;
    std::deque<std::pair<uint64_t, uint64_t>> recent;  // (sequence, digest), increasing.
  };
  std::unordered_map<std::string, Stream> streams_;
  uint64_t skipped_ = 0;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_STREAM_SEQUENCES_H_
