#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstring>
#include <filesystem>

#include "server/storage/data_directory.h"

// Damaged session data moved aside, never deleted: DataDirectory's quarantine/.
namespace rsp::server {
namespace {

namespace fs = std::filesystem;

constexpr char kQuarantineFolder[] = "quarantine";

}  // namespace

std::string DataDirectory::QuarantineFolder() const {
  return (fs::path(options_.path) / kQuarantineFolder).string();
}

std::string DataDirectory::Quarantine(const std::string& id, const std::string& reason) const {
  const fs::path from = SessionFolder(id);
  std::error_code error;
  fs::create_directories(QuarantineFolder(), error);
  fs::path to = fs::path(QuarantineFolder()) / from.filename();
  for (int k = 1; fs::exists(to, error) || fs::exists(to.string() + kQuarantineReasonSuffix, error);
       ++k) {
    to = fs::path(QuarantineFolder()) / (from.filename().string() + "." + std::to_string(k));
  }
  // The reason first: a folder in quarantine/ always says whose it is and why.
  const core::Status written =
      WriteFileAtomically(to.string() + kQuarantineReasonSuffix, id + "\n" + reason);
  fs::rename(from, to, error);
  if (!written.ok() || error) {
    spdlog::error("session '{}': {}; cannot move {} to quarantine ({}): left where it is", id,
                  reason, from.string(), error ? error.message() : written.message());
    return from.string();
  }
  spdlog::error("session '{}' quarantined in {}: {}", id, to.string(), reason);
  return to.string();
}

std::vector<SessionStorage::Quarantined> DataDirectory::ListQuarantined() const {
  std::vector<Quarantined> found;
  std::error_code error;
  for (const auto& entry : fs::directory_iterator(QuarantineFolder(), error)) {
    const std::string name = entry.path().string();
    if (name.size() <= std::strlen(kQuarantineReasonSuffix) ||
        name.compare(name.size() - std::strlen(kQuarantineReasonSuffix), std::string::npos,
                     kQuarantineReasonSuffix) != 0) {
      continue;
    }
    const std::string folder = name.substr(0, name.size() - std::strlen(kQuarantineReasonSuffix));
    if (!fs::exists(folder, error)) continue;  // Removed by an admin: the id is free again.
    std::string contents;
    if (!ReadWholeFile(name, &contents).ok()) continue;
    const size_t newline = contents.find('\n');
    found.push_back({contents.substr(0, newline), folder,
                     newline == std::string::npos ? "" : contents.substr(newline + 1)});
  }
  std::sort(found.begin(), found.end(),
            [](const auto& a, const auto& b) { return a.folder < b.folder; });
  return found;
}

}  // namespace rsp::server
