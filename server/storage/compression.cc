#include "server/storage/compression.h"

#include <zstd.h>

namespace rsp::server {

std::string Compress(const std::string& raw, int level) {
  std::string out(ZSTD_compressBound(raw.size()), '\0');
  const size_t size = ZSTD_compress(out.data(), out.size(), raw.data(), raw.size(), level);
  // Only a too small buffer fails, and compressBound rules that out.
  out.resize(ZSTD_isError(size) ? 0 : size);
  return out;
}

core::Status InflatedSize(const std::string& compressed, uint64_t max_bytes,
                          const std::string& what, uint64_t* bytes) {
  const unsigned long long frame = ZSTD_getFrameContentSize(compressed.data(), compressed.size());
  if (frame == ZSTD_CONTENTSIZE_ERROR || frame == ZSTD_CONTENTSIZE_UNKNOWN || frame > max_bytes) {
    return {core::StatusCode::kDataLoss,
            what + ": not a zstd frame of at most " + std::to_string(max_bytes) + " bytes"};
  }
  *bytes = frame;
  return core::Status::Ok();
}

core::Status Decompress(const std::string& compressed, uint64_t expected_bytes,
                        const std::string& what, std::string* raw) {
  uint64_t frame = 0;
  RSP_RETURN_IF_ERROR(InflatedSize(compressed, kMaxInflatedBytes, what, &frame));
  if (frame != expected_bytes) {
    return {core::StatusCode::kDataLoss, what + ": a zstd frame of " + std::to_string(frame) +
                                             " bytes where " + std::to_string(expected_bytes) +
                                             " were expected"};
  }
  raw->assign(expected_bytes, '\0');
  const size_t size =
      ZSTD_decompress(raw->data(), raw->size(), compressed.data(), compressed.size());
  if (ZSTD_isError(size) || size != expected_bytes) {
    raw->clear();
    return {core::StatusCode::kDataLoss,
            what + ": zstd: " + (ZSTD_isError(size) ? ZSTD_getErrorName(size) : "short frame")};
  }
  return core::Status::Ok();
}

}  // namespace rsp::server
