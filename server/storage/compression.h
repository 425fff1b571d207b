#ifndef RSP_SERVER_STORAGE_COMPRESSION_H_
#define RSP_SERVER_STORAGE_COMPRESSION_H_

#include <cstdint>
#include <string>

#include "core/common/status.h"

// zstd (Debian's libzstd) for what the data directory stores: one frame per blob, its size in
// the frame, so that a reader allocates only what the frame says and checks it.
namespace rsp::server {

// The largest blob a reader inflates (a 20,000-landmark EKF's state is 6.4 GB).
inline constexpr uint64_t kMaxInflatedBytes = uint64_t{32} << 30;

std::string Compress(const std::string& raw, int level);
// The size `compressed` says it inflates to; DATA_LOSS naming `what` when it is not a zstd frame
// that says, or says more than `max_bytes`.
core::Status InflatedSize(const std::string& compressed, uint64_t max_bytes,
                          const std::string& what, uint64_t* bytes);
// DATA_LOSS naming `what` when `compressed` is not one whole zstd frame of `expected_bytes`.
core::Status Decompress(const std::string& compressed, uint64_t expected_bytes,
                        const std::string& what, std::string* raw);

}  // namespace rsp::server

#endif  // RSP_SERVER_STORAGE_COMPRESSION_H_
