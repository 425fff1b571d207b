#ifndef RSP_SERVER_SECURITY_PRINCIPALS_H_
#define RSP_SERVER_SECURITY_PRINCIPALS_H_

#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"

// Who may call the server: principals with roles, known by a bearer token's hash or by the
// common name of a client certificate's subject (--principals FILE, JSON).
namespace rsp::server {

// admin: everything. writer: creates sessions, streams into and deletes its own, reads its
// own. watcher: reads and watches the sessions it is granted.
struct Principal {
  std::string name;
  bool admin = false;
  bool writer = false;
  bool watcher = false;
  // Other principals' sessions it may read and watch: fnmatch(3) patterns of session ids.
  std::vector<std::string> sessions;
  // Quota overrides; -1: the server's default.
  int max_sessions = -1;
  double max_messages_per_second = -1.0;  // Per session, all streams; 0: no limit.

  bool MayRead(const std::string& session_id, const std::string& owner) const;
};

// The lowercase hex SHA-256 of `text`: what the principals file holds of a token.
std::string Sha256Hex(std::string_view text);

// The principals file:
//   {"principals": [
//     {"name": "ops", "roles": ["admin"], "token_sha256": "<64 hex digits>"},
//     {"name": "robot-7", "roles": ["writer"], "certificate_cn": "robot-7",
//      "max_sessions": 4, "max_messages_per_second": 500},
//     {"name": "viewer", "roles": ["watcher"], "token_sha256": "...", "sessions": ["demo-*"]}]}
// Each principal has a token hash, a certificate name, or both. The file never holds a token:
// `printf %s TOKEN | sha256sum` gives its hash.
class Principals {
 public:
  // INVALID_ARGUMENT naming the principal and field for anything malformed or repeated.
  static core::Status Parse(const std::string& json, Principals* principals);
  static core::Status Load(const std::string& path, Principals* principals);

  const Principal* ByToken(std::string_view token) const;  // Null: no principal has it.
  const Principal* ByCertificateName(const std::string& common_name) const;
  size_t size() const { return principals_.size(); }

 private:
  std::vector<Principal> principals_;
  std::map<std::string, size_t> by_token_hash_;
  std::map<std::string, size_t> by_certificate_;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SECURITY_PRINCIPALS_H_
