#ifndef RSP_COMMON_FRAMING_H_
#define RSP_COMMON_FRAMING_H_

#include <cstddef>
#include <cstdint>
#include <string>

// Records framed by their length and a masked CRC32C: the journal's records and the map file's
// one record share this frame (their formats are in storage.proto and rsp.proto).
namespace rsp::common {

inline constexpr size_t kRecordHeaderBytes = 8;  // u32 length, u32 masked CRC32C (little-endian).

// CRC32C (Castagnoli), masked as LevelDB masks stored CRCs: a CRC of data holding CRCs stays
// meaningful.
uint32_t MaskedCrc32c(const void* data, size_t bytes);

// A record's header and payload as one buffer, ready for a single write.
std::string FrameRecord(const std::string& payload);
// Fills in the header of the record at `framed[at:]`: kRecordHeaderBytes of room, then the
// payload up to the end of `framed`.
void FrameInPlace(std::string* framed, size_t at);

void PutUint32(uint32_t value, char* out);  // Little-endian.
uint32_t GetUint32(const char* in);

}  // namespace rsp::common

#endif  // RSP_COMMON_FRAMING_H_
