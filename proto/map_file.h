#ifndef RSP_PROTO_MAP_FILE_H_
#define RSP_PROTO_MAP_FILE_H_

#include <string>

#include "core/common/status.h"
#include "core/map/starting_map.h"
#include "proto/rsp/v1/rsp.pb.h"

// Map files (format in proto/rsp/v1/rsp.proto, beside SavedMap): what ExportMap streams,
// CreateSessionFromMap takes and rsp-map reads and writes.
namespace rsp::proto {

namespace pb = ::rsp::v1;

inline constexpr char kMapMagic[] = "RSPMAP01";
inline constexpr size_t kMapMagicBytes = 8;
inline constexpr uint32_t kMapFormatVersion = 1;
// Larger files are refused unread (about four million landmarks).
inline constexpr size_t kMaxMapFileBytes = size_t{512} << 20;

std::string EncodeMapFile(const pb::SavedMap& map);
// DATA_LOSS naming what does not hold (magic, length, CRC, message); a newer format_version is
// FAILED_PRECONDITION.
core::Status DecodeMapFile(const std::string& bytes, pb::SavedMap* map);

core::Status ReadMapFile(const std::string& path, pb::SavedMap* map);
// Written whole to a temporary file beside `path`, then renamed over it.
core::Status WriteMapFile(const std::string& path, const pb::SavedMap& map);

// The saved landmarks as the pipeline takes them (validated: INVALID_ARGUMENT naming the bad
// landmark) for a session of `mode`.
core::Status ToStartingMap(const pb::SavedMap& map, core::MapMode mode, bool pose_unknown,
                           core::StartingMap* out);

}  // namespace rsp::proto

#endif  // RSP_PROTO_MAP_FILE_H_
