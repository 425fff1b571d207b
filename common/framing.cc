#include "common/framing.h"

#include <boost/crc.hpp>
#include <cstring>

namespace rsp::common {
namespace {

// CRC-32C: polynomial 0x1EDC6F41, reflected, all ones in and out (RFC 3720).
using Crc32c = boost::crc_optimal<32, 0x1EDC6F41, 0xFFFFFFFF, 0xFFFFFFFF, true, true>;

}  // namespace

void PutUint32(uint32_t value, char* out) {
  for (int k = 0; k < 4; ++k) out[k] = static_cast<char>((value >> (8 * k)) & 0xff);
}

uint32_t GetUint32(const char* in) {
  uint32_t value = 0;
  for (int k = 3; k >= 0; --k) value = (value << 8) | static_cast<unsigned char>(in[k]);
  return value;
}

uint32_t MaskedCrc32c(const void* data, size_t bytes) {
  Crc32c crc;
  crc.process_bytes(data, bytes);
  const uint32_t value = crc.checksum();
  return ((value >> 15) | (value << 17)) + 0xa282ead8u;
}

void FrameInPlace(std::string* framed, size_t at) {
  const size_t length = framed->size() - at - kRecordHeaderBytes;
  PutUint32(static_cast<uint32_t>(length), &(*framed)[at]);
  PutUint32(MaskedCrc32c(framed->data() + at + kRecordHeaderBytes, length), &(*framed)[at + 4]);
}

std::string FrameRecord(const std::string& payload) {
  std::string framed(kRecordHeaderBytes + payload.size(), '\0');
  PutUint32(static_cast<uint32_t>(payload.size()), &framed[0]);
  PutUint32(MaskedCrc32c(payload.data(), payload.size()), &framed[4]);
  std::memcpy(&framed[kRecordHeaderBytes], payload.data(), payload.size());
  return framed;
}

}  // namespace rsp::common
