#include "server/security/principals.h"

#include <fnmatch.h>
#include <openssl/evp.h>

#include <nlohmann/json.hpp>
#include <set>

#include "common/text_file.h"

namespace rsp::server {

bool Principal::MayRead(const std::string& session_id, const std::string& owner) const {
  if (admin || (!owner.empty() && owner == name && (writer || watcher))) return true;
  if (!writer && !watcher) return false;
  for (const auto& pattern : sessions) {
    if (fnmatch(pattern.c_str(), session_id.c_str(), 0) == 0) return true;
  }
  return false;
}

std::string Sha256Hex(std::string_view text) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(text.data(), text.size(), digest, &length, EVP_sha256(), nullptr);
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex;
  for (unsigned int k = 0; k < length; ++k) {
    hex += kHex[digest[k] >> 4];
    hex += kHex[digest[k] & 15];
  }
  return hex;
}

namespace {

using Json = nlohmann::json;

core::Status Invalid(const std::string& where, const std::string& what) {
  return core::Status::InvalidArgument("principals file: " + where + ": " + what);
}

bool IsHexDigest(const std::string& text) {
  return text.size() == 64 && text.find_first_not_of("0123456789abcdef") == std::string::npos;
}

core::Status ParsePrincipal(const Json& entry, const std::string& where, Principal* principal) {
  static const std::set<std::string> kKeys = {
      "name",     "roles",        "token_sha256",           "certificate_cn",
      "sessions", "max_sessions", "max_messages_per_second"};
  if (!entry.is_object()) return Invalid(where, "must be an object");
  for (const auto& [key, value] : entry.items()) {
    if (!kKeys.count(key)) return Invalid(where, "unknown field '" + key + "'");
  }
  if (!entry.contains("name") || !entry["name"].is_string() ||
      entry["name"].get<std::string>().empty()) {
    return Invalid(where, "needs a non-empty string \"name\"");
  }
  principal->name = entry["name"].get<std::string>();
  const std::string named = where + " ('" + principal->name + "')";
  if (!entry.contains("roles") || !entry["roles"].is_array() || entry["roles"].empty()) {
    return Invalid(named, "needs \"roles\": a list of admin, writer, watcher");
  }
  for (const auto& role : entry["roles"]) {
    const std::string name = role.is_string() ? role.get<std::string>() : role.dump();
    if (name == "admin") {
      principal->admin = true;
    } else if (name == "writer") {
      principal->writer = true;
    } else if (name == "watcher") {
      principal->watcher = true;
    } else {
      return Invalid(named, "unknown role '" + name + "' (admin, writer or watcher)");
    }
  }
  if (entry.contains("sessions")) {
    if (!entry["sessions"].is_array()) return Invalid(named, "\"sessions\" must be a list");
    for (const auto& pattern : entry["sessions"]) {
      if (!pattern.is_string()) return Invalid(named, "\"sessions\" must hold strings");
      principal->sessions.push_back(pattern.get<std::string>());
    }
  }
  if (entry.contains("max_sessions")) {
    const Json& value = entry["max_sessions"];
    if (!value.is_number_integer() || value.get<int64_t>() < 0 || value.get<int64_t>() > 1000000) {
      return Invalid(named, "\"max_sessions\" must be an integer in [0, 1000000]");
    }
    principal->max_sessions = value.get<int>();
  }
  if (entry.contains("max_messages_per_second")) {
    const Json& value = entry["max_messages_per_second"];
    if (!value.is_number() || !(value.get<double>() >= 0.0)) {
      return Invalid(named, "\"max_messages_per_second\" must be a number >= 0 (0: no limit)");
    }
    principal->max_messages_per_second = value.get<double>();
  }
  return core::Status::Ok();
}

}  // namespace

core::Status Principals::Parse(const std::string& text, Principals* principals) {
  const Json json = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (json.is_discarded()) return Invalid("the file", "is not valid JSON");
  if (!json.is_object() || !json.contains("principals") || !json["principals"].is_array()) {
    return Invalid("the file", "must be an object with a \"principals\" list");
  }
  for (const auto& [key, value] : json.items()) {
    if (key != "principals") return Invalid("the file", "unknown field '" + key + "'");
  }
  Principals parsed;
  std::set<std::string> names;
  for (size_t k = 0; k < json["principals"].size(); ++k) {
    const Json& entry = json["principals"][k];
    const std::string where = "principal " + std::to_string(k);
    Principal principal;
    RSP_RETURN_IF_ERROR(ParsePrincipal(entry, where, &principal));
    const std::string named = where + " ('" + principal.name + "')";
    if (!names.insert(principal.name).second) return Invalid(named, "the name is used twice");
    bool known = false;
    if (entry.contains("token_sha256")) {
      const Json& hash = entry["token_sha256"];
      if (!hash.is_string() || !IsHexDigest(hash.get<std::string>())) {
        return Invalid(named, "\"token_sha256\" must be 64 lowercase hex digits (sha256sum)");
      }
      if (!parsed.by_token_hash_.emplace(hash.get<std::string>(), k).second) {
        return Invalid(named, "its token is another principal's");
      }
      known = true;
    }
    if (entry.contains("certificate_cn")) {
      const Json& cn = entry["certificate_cn"];
      if (!cn.is_string() || cn.get<std::string>().empty()) {
        return Invalid(named, "\"certificate_cn\" must be a non-empty string");
      }
      if (!parsed.by_certificate_.emplace(cn.get<std::string>(), k).second) {
        return Invalid(named, "its certificate_cn is another principal's");
      }
      known = true;
    }
    if (!known) return Invalid(named, "needs \"token_sha256\" or \"certificate_cn\"");
    parsed.principals_.push_back(std::move(principal));
  }
  *principals = std::move(parsed);
  return core::Status::Ok();
}

core::Status Principals::Load(const std::string& path, Principals* principals) {
  std::string text;
  if (const core::Status read = common::ReadTextFile(path, "the principals file", &text);
      !read.ok()) {
    return core::Status::InvalidArgument(read.message());
  }
  const core::Status status = Parse(text, principals);
  if (status.ok()) return status;
  return core::Status::InvalidArgument(path + ": " + status.message());
}

const Principal* Principals::ByToken(std::string_view token) const {
  const auto found = by_token_hash_.find(Sha256Hex(token));
  return found == by_token_hash_.end() ? nullptr : &principals_[found->second];
}

const Principal* Principals::ByCertificateName(const std::string& common_name) const {
  const auto found = by_certificate_.find(common_name);
  return found == by_certificate_.end() ? nullptr : &principals_[found->second];
}

}  // namespace rsp::server
