#ifndef RSP_CLIENTS_PLAYER_XDR_H_
#define RSP_CLIENTS_PLAYER_XDR_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

// Sun XDR (RFC 4506) as Player 2.x/3.x uses it on the wire: big-endian, every item padded to
// four bytes (../shared/player/PROTOCOL.md, "Transport").
namespace rsp::clients {

class XdrWriter {
 public:
  void U32(uint32_t value);
  void I32(int32_t value) { U32(static_cast<uint32_t>(value)); }
  void F32(float value);
  void F64(double value);
  // u32 length, the bytes, zero padding to four.
  void Opaque(const uint8_t* data, size_t size);
  // The bytes only, padded to four (Player's uint8 arrays after their two counts).
  void PaddedBytes(const uint8_t* data, size_t size);

  const std::vector<uint8_t>& bytes() const { return bytes_; }

 private:
  std::vector<uint8_t> bytes_;
};

// Reads XDR items; every call returns false (and reads nothing) past the end.
class XdrReader {
 public:
  XdrReader(const uint8_t* data, size_t size) : data_(data), size_(size) {}

  bool U32(uint32_t* value);
  bool I32(int32_t* value);
  bool F32(float* value);
  bool F64(double* value);
  bool PaddedBytes(size_t size, std::vector<uint8_t>* bytes);
  bool Opaque(size_t max_size, std::vector<uint8_t>* bytes);

  size_t remaining() const { return size_ - offset_; }

 private:
  const uint8_t* data_;
  size_t size_;
  size_t offset_ = 0;
};

constexpr size_t PadTo4(size_t size) { return (size + 3) & ~static_cast<size_t>(3); }

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_PLAYER_XDR_H_
