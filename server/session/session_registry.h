#ifndef RSP_SERVER_SESSION_SESSION_REGISTRY_H_
#define RSP_SERVER_SESSION_SESSION_REGISTRY_H_

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "server/session/session.h"

namespace rsp::server {

struct RegistryLimits {
  int max_sessions = 100;
  SessionLimits session;
};

// All sessions of a server by id. Thread-safe; mutex_ guards sessions_ and next_id_ only, so
// closing a session (which joins its worker) never happens under it.
class SessionRegistry {
 public:
  explicit SessionRegistry(const RegistryLimits& limits) : limits_(limits) {}
  ~SessionRegistry() { CloseAll(); }

  // Creates a session under `id`, or a fresh id when empty. INVALID_ARGUMENT for a malformed
  // id or invalid options, ALREADY_EXISTS, RESOURCE_EXHAUSTED past max_sessions.
  core::Status Create(const std::string& id, const core::PipelineOptions& options,
                      const core::PoseEstimate& initial, std::shared_ptr<Session>* session);

  std::shared_ptr<Session> Find(const std::string& id) const;  // nullptr when unknown.
  core::Status Delete(const std::string& id);                  // NOT_FOUND when unknown.
  std::vector<std::shared_ptr<Session>> List() const;

  // Closes every session (each drains its queue and tells its watchers), then forgets them.
  void CloseAll();

  static bool IsValidId(const std::string& id);
  // INVALID_ARGUMENT unless IsValidId; echoes the id only when it is short.
  static core::Status CheckId(const std::string& id);

 private:
  const RegistryLimits limits_;
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<Session>> sessions_;
  uint64_t next_id_ = 1;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_SESSION_REGISTRY_H_
