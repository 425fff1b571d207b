#include "clients/player/xdr.h"

#include <cstring>

namespace rsp::clients {

void XdrWriter::U32(uint32_t value) {
  for (int shift = 24; shift >= 0; shift -= 8)
    bytes_.push_back(static_cast<uint8_t>(value >> shift));
}

void XdrWriter::F32(float value) {
  uint32_t bits;
  std::memcpy(&bits, &value, sizeof(bits));
  U32(bits);
}

void XdrWriter::F64(double value) {
  uint64_t bits;
  std::memcpy(&bits, &value, sizeof(bits));
  U32(static_cast<uint32_t>(bits >> 32));
  U32(static_cast<uint32_t>(bits));
}

void XdrWriter::PaddedBytes(const uint8_t* data, size_t size) {
  bytes_.insert(bytes_.end(), data, data + size);
  bytes_.resize(bytes_.size() + PadTo4(size) - size, 0);
}

void XdrWriter::Opaque(const uint8_t* data, size_t size) {
  U32(static_cast<uint32_t>(size));
  PaddedBytes(data, size);
}

bool XdrReader::U32(uint32_t* value) {
  if (remaining() < 4) return false;
  const uint8_t* p = data_ + offset_;
  *value = (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3];
  offset_ += 4;
  return true;
}

bool XdrReader::I32(int32_t* value) {
  uint32_t bits;
  if (!U32(&bits)) return false;
  *value = static_cast<int32_t>(bits);
  return true;
}

bool XdrReader::F32(float* value) {
  uint32_t bits;
  if (!U32(&bits)) return false;
  std::memcpy(value, &bits, sizeof(bits));
  return true;
}

bool XdrReader::F64(double* value) {
  if (remaining() < 8) return false;
  uint32_t high = 0, low = 0;
  U32(&high);
  U32(&low);
  const uint64_t bits = (uint64_t{high} << 32) | low;
  std::memcpy(value, &bits, sizeof(bits));
  return true;
}

bool XdrReader::PaddedBytes(size_t size, std::vector<uint8_t>* bytes) {
  if (remaining() < PadTo4(size)) return false;
  bytes->assign(data_ + offset_, data_ + offset_ + size);
  offset_ += PadTo4(size);
  return true;
}

bool XdrReader::Opaque(size_t max_size, std::vector<uint8_t>* bytes) {
  const size_t start = offset_;
  uint32_t size;
  if (!U32(&size) || size > max_size || !PaddedBytes(size, bytes)) {
    offset_ = start;
    return false;
  }
  return true;
}

}  // namespace rsp::clients
