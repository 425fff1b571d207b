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

core::Status SessionRegistry::Create(const std::string& id, const core::PipelineOptions& options,
                                     const core::PoseEstimate& initial,
                                     std::shared_ptr<Session>* session) {
  if (!id.empty()) RSP_RETURN_IF_ERROR(CheckId(id));
  std::string chosen = id;
  {
    std::lock_guard<std::mutex> lock(mutex_);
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
  }
  std::shared_ptr<Session> created;
  const core::Status status = Session::Create(chosen, options, initial, limits_.session, &created);
  std::lock_guard<std::mutex> lock(mutex_);
  if (!status.ok()) {
    sessions_.erase(chosen);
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
    session = std::move(it->second);
    sessions_.erase(it);
  }
  session->Close();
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

void SessionRegistry::CloseAll() {
  std::map<std::string, std::shared_ptr<Session>> sessions;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sessions.swap(sessions_);
  }
  for (auto& [id, session] : sessions) {
    if (session) session->Close();
  }
}

}  // namespace rsp::server
