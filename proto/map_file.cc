#include "proto/map_file.h"

#include <cstdio>
#include <fstream>
#include <iterator>

#include "common/framing.h"
#include "proto/conversion.h"

namespace rsp::proto {

using common::FrameRecord;
using common::GetUint32;
using common::kRecordHeaderBytes;
using common::MaskedCrc32c;

std::string EncodeMapFile(const pb::SavedMap& map) {
  return std::string(kMapMagic, kMapMagicBytes) + FrameRecord(map.SerializeAsString());
}

core::Status DecodeMapFile(const std::string& bytes, pb::SavedMap* map) {
  const size_t header = kMapMagicBytes + kRecordHeaderBytes;
  if (bytes.size() < header || bytes.compare(0, kMapMagicBytes, kMapMagic) != 0) {
    return core::Status::DataLoss("not a map file: it does not start with " +
                                  std::string(kMapMagic));
  }
  const uint32_t length = GetUint32(&bytes[kMapMagicBytes]);
  const uint32_t crc = GetUint32(&bytes[kMapMagicBytes + 4]);
  if (bytes.size() - header != length) {
    return core::Status::DataLoss("the map file holds " + std::to_string(bytes.size() - header) +
                                  " bytes after its header, its header says " +
                                  std::to_string(length) + " (truncated or appended to)");
  }
  if (MaskedCrc32c(bytes.data() + header, length) != crc) {
    return core::Status::DataLoss("the map file's CRC32C does not match: it is damaged");
  }
  if (!map->ParseFromArray(bytes.data() + header, static_cast<int>(length))) {
    return core::Status::DataLoss("the map file's SavedMap message does not parse");
  }
  if (map->format_version() > kMapFormatVersion) {
    return core::Status::FailedPrecondition(
        "the map file has format version " + std::to_string(map->format_version()) +
        "; this build reads up to " + std::to_string(kMapFormatVersion));
  }
  return core::Status::Ok();
}

core::Status ReadMapFile(const std::string& path, pb::SavedMap* map) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return core::Status::NotFound("cannot open map file " + path);
  in.seekg(0, std::ios::end);
  const auto size = static_cast<size_t>(in.tellg());
  if (size > kMaxMapFileBytes) {
    return core::Status::InvalidArgument(path + " is larger than a map file may be");
  }
  in.seekg(0);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const core::Status status = DecodeMapFile(bytes, map);
  if (!status.ok()) return {status.code(), path + ": " + status.message()};
  return status;
}

core::Status WriteMapFile(const std::string& path, const pb::SavedMap& map) {
  const std::string temporary = path + ".tmp";
  {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    const std::string bytes = EncodeMapFile(map);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.flush();
    if (!out) return core::Status::Unavailable("cannot write " + temporary);
  }
  if (std::rename(temporary.c_str(), path.c_str()) != 0) {
    return core::Status::Unavailable("cannot rename " + temporary + " to " + path);
  }
  return core::Status::Ok();
}

core::Status ToStartingMap(const pb::SavedMap& map, core::MapMode mode, bool pose_unknown,
                           core::StartingMap* out) {
  out->mode = mode;
  out->pose_unknown = pose_unknown;
  out->landmarks.clear();
  out->landmarks.reserve(map.landmarks_size());
  for (const pb::Landmark& landmark : map.landmarks()) {
    if (landmark.covariance_size() != 4) {
      return core::Status::InvalidArgument("saved landmark " + std::to_string(landmark.id()) +
                                           ": the covariance must have 4 entries");
    }
    core::LandmarkEstimate estimate = FromProto(landmark);
    estimate.status = core::LandmarkStatus::kConfirmed;
    out->landmarks.push_back(estimate);
  }
  return core::ValidateSavedLandmarks(out->landmarks);
}

}  // namespace rsp::proto
