#ifndef RSP_SERVER_SESSION_SESSION_REGISTRY_H_
#define RSP_SERVER_SESSION_SESSION_REGISTRY_H_

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "server/session/session.h"

namespace rsp::server {

// Where a session comes from, beside its options and start.
struct SessionOrigin {
  std::string stored;  // What the storage keeps to recreate the session (the API's record).
  StartingMapPtr map;  // The saved map it starts from (null: mapping).
  std::string owner;   // The principal it belongs to.
  std::shared_ptr<const core::TeamSetup> team;  // The robots it hosts (null: one robot).
};

struct RegistryLimits {
  int max_sessions = 100;
  // Every session reserves Session::EstimateMemoryBytes from this budget while it lives; a
  // session that would not fit is refused (RESOURCE_EXHAUSTED). 0: no budget.
  size_t max_memory_bytes = 0;
  int max_landmarks = 10000;  // The largest maintenance.max_landmarks a session may ask for.
  SessionLimits session;
};

// All sessions of a server by id. Thread-safe; mutex_ guards sessions_ and next_id_ only, so
// closing a session (which joins its worker) never happens under it.
class SessionRegistry {
 public:
  // With `storage`, every session is stored there when created and removed when deleted.
  explicit SessionRegistry(const RegistryLimits& limits,
                           std::shared_ptr<SessionStorage> storage = nullptr)
      : limits_(limits), storage_(std::move(storage)) {}
  ~SessionRegistry() { CloseAll(); }

  // Creates a session under `id`, or a fresh id when empty. INVALID_ARGUMENT for a malformed
  // id or invalid options, ALREADY_EXISTS, RESOURCE_EXHAUSTED for max_landmarks over the
  // server's, past max_sessions or the memory budget.
  core::Status Create(const std::string& id, const core::ValidPipelineOptions& options,
                      const core::PoseEstimate& initial, std::shared_ptr<Session>* session,
                      SessionOrigin origin = {});
  // A stored session back after a restart, under its id: checked like Create, then rebuilt by
  // replaying its journal before it takes input.
  core::Status Restore(const std::string& id, const core::ValidPipelineOptions& options,
                       const core::PoseEstimate& initial, SessionJournal journal,
                       std::shared_ptr<Session>* session, SessionOrigin origin = {});

  std::shared_ptr<Session> Find(const std::string& id) const;  // nullptr when unknown.
  core::Status Delete(const std::string& id);                  // NOT_FOUND when unknown.
  std::vector<std::shared_ptr<Session>> List() const;
  // The storage's quarantined sessions (none without storage).
  std::vector<SessionStorage::Quarantined> ListQuarantined() const {
    return storage_ ? storage_->ListQuarantined() : std::vector<SessionStorage::Quarantined>();
  }

  // Closes every session (each drains its queue and tells its watchers), then forgets them.
  void CloseAll();
  // CloseAll has begun: a session not found may live on in the next server over the same data
  // directory, so callers say UNAVAILABLE (retry), not NOT_FOUND (a reconnecting watcher took a
  // stopping server's NOT_FOUND for the session's deletion and ended).
  bool closed() const { return closed_; }

  size_t reserved_memory_bytes() const;  // By the live sessions, against max_memory_bytes.
  const RegistryLimits& limits() const { return limits_; }

  static bool IsValidId(const std::string& id);
  // INVALID_ARGUMENT unless IsValidId; echoes the id only when it is short.
  static core::Status CheckId(const std::string& id);

 private:
  void Release(const std::string& id);  // Under mutex_: gives back an id's reservation.
  // Create and Restore: checks and reserves the id, then builds the session over the journal
  // that `open_journal` gives; a session that fails to build is stored no more when `created_now`.
  core::Status Build(
      const std::string& id, const core::ValidPipelineOptions& valid,
      const core::PoseEstimate& initial,
      const std::function<core::Status(const std::string&, SessionJournal*)>& open_journal,
      bool created_now, SessionOrigin origin, std::shared_ptr<Session>* session);

  const RegistryLimits limits_;
  const std::shared_ptr<SessionStorage> storage_;  // Null: sessions live in memory only.
  mutable std::mutex mutex_;
  // Null while a session is built or deleted: its id is taken, the session not there.
  std::map<std::string, std::shared_ptr<Session>> sessions_;
  std::map<std::string, size_t> reserved_;  // Memory reserved by each id, built or being built.
  size_t reserved_total_ = 0;
  uint64_t next_id_ = 1;
  std::atomic<bool> closed_{false};
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_SESSION_REGISTRY_H_
