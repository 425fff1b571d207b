#include "server/session/session_registry.h"

#include <algorithm>

namespace rsp::server {

bool SessionRegistry::IsValidId(const std::string& id) {
  return !id.empty() && id.size() <= 64 && std::all_of(id.begin(), id.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-';
  });
}

core::Status SessionRegistry::CheckId(const std::string& id) {
  if (IsValidId(id)) return core::Status::Ok();
  // Echo only a short id: a reply must not carry a client's megabytes back.
  const std::string got =
      id.size() <= 64 ? "'" + id + "'" : std::to_string(id.size()) + " characters";
  return core::Status::InvalidArgument(
      "session_id must be 1 to 64 characters of [A-Za-z0-9._-], got " + got);
}

namespace {

std::string MiB(size_t bytes) { return std::to_string((bytes + (1 << 19)) >> 20) + " MiB"; }

}  // namespace

core::Status SessionRegistry::Create(const std::string& id,
                                     const core::ValidPipelineOptions& options,
                                     const core::PoseEstimate& initial,
                                     std::shared_ptr<Session>* session, SessionOrigin origin) {
  const std::string stored = origin.stored;
  return Build(
      id, options, initial,
      [&](const std::string& chosen, SessionJournal* journal) {
        return storage_ ? storage_->Open(chosen, stored, &journal->journal) : core::Status::Ok();
      },
      /*created_now=*/true, std::move(origin), session);
}

core::Status SessionRegistry::Restore(const std::string& id,
                                      const core::ValidPipelineOptions& options,
                                      const core::PoseEstimate& initial, SessionJournal journal,
                                      std::shared_ptr<Session>* session, SessionOrigin origin) {
  if (id.empty()) return core::Status::InvalidArgument("a restored session needs its id");
  return Build(
      id, options, initial,
      [&](const std::string&, SessionJournal* opened) {
        *opened = std::move(journal);
        return core::Status::Ok();
      },
      /*created_now=*/false, std::move(origin), session);
}

core::Status SessionRegistry::Build(
    const std::string& id, const core::ValidPipelineOptions& valid,
    const core::PoseEstimate& initial,
    const std::function<core::Status(const std::string&, SessionJournal*)>& open_journal,
    bool created_now, SessionOrigin origin, std::shared_ptr<Session>* session) {
  if (!id.empty()) RSP_RETURN_IF_ERROR(CheckId(id));
  const core::PipelineOptions& options = *valid;  // Validated: the estimate trusts the sizes.
  if (options.maintenance.max_landmarks > limits_.max_landmarks) {
    return core::Status::ResourceExhausted(
        "maintenance.max_landmarks " + std::to_string(options.maintenance.max_landmarks) +
        " is over this server's maximum of " + std::to_string(limits_.max_landmarks) +
        " landmarks per session (--max-landmarks)");
  }
  const size_t memory =
      Session::EstimateMemoryBytes(options, limits_.session, origin.map.get(), origin.team.get());
  std::string chosen = id;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (limits_.max_memory_bytes > 0 && reserved_total_ + memory > limits_.max_memory_bytes) {
      return core::Status::ResourceExhausted(
          "the session would reserve up to " + MiB(memory) + " (" +
          core::AlgorithmName(options.algorithm) + ", " +
          std::to_string(options.maintenance.max_landmarks) + " landmarks, " +
          std::to_string(options.particles.pose_particles) + " particles); the server has " +
          MiB(limits_.max_memory_bytes - std::min(reserved_total_, limits_.max_memory_bytes)) +
          " of its " + MiB(limits_.max_memory_bytes) + " memory budget left");
    }
    if (static_cast<int>(sessions_.size()) >= limits_.max_sessions) {
      return core::Status::ResourceExhausted("server holds its maximum of " +
                                             std::to_string(limits_.max_sessions) + " sessions");
    }
    if (chosen.empty()) {
      do {
        chosen = "session-" + std::to_string(next_id_++);
      } while (sessions_.count(chosen));
    } else if (sessions_.count(chosen)) {
      return {core::StatusCode::kAlreadyExists, "session '" + chosen + "' already exists"};
    }
    sessions_[chosen] = nullptr;  // Reserves the id while the session is built unlocked.
    reserved_[chosen] = memory;
    reserved_total_ += memory;
  }
  std::shared_ptr<Session> created;
  SessionJournal journal;
  core::Status status = open_journal(chosen, &journal);
  if (status.ok()) {
    status =
        Session::Create(chosen, valid, initial, limits_.session, &created, std::move(journal),
                        std::move(origin.map), std::move(origin.owner), std::move(origin.team));
    // A new session that failed leaves nothing stored; a restored one keeps its data.
    if (!status.ok() && created_now && storage_) storage_->Remove(chosen);
  }
  std::lock_guard<std::mutex> lock(mutex_);
  if (!status.ok()) {
    sessions_.erase(chosen);
    Release(chosen);
    return status;
  }
  sessions_[chosen] = created;
  *session = created;
  return core::Status::Ok();
}

std::shared_ptr<Session> SessionRegistry::Find(const std::string& id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = sessions_.find(id);
  return it == sessions_.end() ? nullptr : it->second;
}

core::Status SessionRegistry::Delete(const std::string& id) {
  std::shared_ptr<Session> session;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = sessions_.find(id);
    if (it == sessions_.end() || !it->second) {
      return core::Status::NotFound("no session '" + id + "'");
    }
    session = std::move(it->second);  // The id stays taken until its data is gone.
  }
  session->Close();
  if (storage_) storage_->Remove(id);
  std::lock_guard<std::mutex> lock(mutex_);
  sessions_.erase(id);
  Release(id);  // Once closed: until then its worker may still hold the memory.
  return core::Status::Ok();
}

std::vector<std::shared_ptr<Session>> SessionRegistry::List() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::shared_ptr<Session>> sessions;
  for (const auto& [id, session] : sessions_) {
    if (session) sessions.push_back(session);
  }
  return sessions;
}

void SessionRegistry::Release(const std::string& id) {
  const auto it = reserved_.find(id);
  if (it == reserved_.end()) return;
  reserved_total_ -= it->second;
  reserved_.erase(it);
}

size_t SessionRegistry::reserved_memory_bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return reserved_total_;
}

void SessionRegistry::CloseAll() {
  closed_ = true;
  std::map<std::string, std::shared_ptr<Session>> sessions;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sessions.swap(sessions_);
  }
  for (auto& [id, session] : sessions) {
    if (session) session->Close();
  }
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& [id, session] : sessions) Release(id);
}

}  // namespace rsp::server
