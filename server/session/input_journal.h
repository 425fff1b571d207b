#ifndef RSP_SERVER_SESSION_INPUT_JOURNAL_H_
#define RSP_SERVER_SESSION_INPUT_JOURNAL_H_

#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/common/status.h"
#include "server/session/session_types.h"

// What makes sessions durable, seen from the session layer; server/storage implements it.
namespace rsp::server {

// Where a durable session writes every input it handles (applied or rejected; not duplicates),
// in order, before applying it: replayed in the same order, the inputs rebuild the same state.
// Called from the session's worker thread only.
class InputJournal {
 public:
  virtual ~InputJournal() = default;
  // Appends one input, handed to the operating system before it returns (a killed process
  // loses none). An error: the input is neither applied nor acknowledged.
  virtual core::Status Append(const SensorInput& input) = 0;
  // Makes everything appended so far durable as the server's fsync policy says, then calls
  // `done` with the result: at once, or later from another thread (a group commit), never
  // under a lock of the caller's. Commits complete in the order they were asked for. The
  // outcomes (acknowledgements) of the inputs go out from `done`.
  virtual void Commit(std::function<void(core::Status)> done) = 0;

  // OK while every input appended so far can still become durable. After a failed write (a
  // full disk) the journal keeps the inputs it could not write and refuses new ones with this
  // status until Retry() has written them. Any thread.
  virtual core::Status failure() const { return core::Status::Ok(); }
  // Writes and syncs what a failed write left behind; OK when the journal takes input again.
  virtual core::Status Retry() { return core::Status::Ok(); }

  // Whether the session should take a snapshot now (asked after each commit; `closing`: the
  // session is being closed, the last chance).
  virtual bool SnapshotDue(bool /*closing*/) const { return false; }
  // The session's whole state after every input appended so far (Session::SaveState); kept
  // in the background, so that a restart replays only the inputs after it.
  virtual void Snapshot(std::string /*state*/) {}
};

// A stored session read back on restart: hands its newest good snapshot (if any) to `load`,
// then every input journaled after it to `apply`, in order.
using JournalReplay =
    std::function<core::Status(const std::function<core::Status(const std::string&)>& load,
                               const std::function<void(const SensorInput&)>& apply)>;

// Where a registry keeps its sessions.
class SessionStorage {
 public:
  virtual ~SessionStorage() = default;
  // Stores what recreates a new session (`description`, opaque here) before it takes input,
  // and opens its journal.
  virtual core::Status Open(const std::string& id, const std::string& description,
                            std::shared_ptr<InputJournal>* journal) = 0;
  // Forgets a deleted session's data.
  virtual void Remove(const std::string& id) = 0;

  // Damaged session data moved aside, kept for an admin (an id here cannot be created again).
  struct Quarantined {
    std::string session_id;
    std::string folder;
    std::string reason;
  };
  virtual std::vector<Quarantined> ListQuarantined() const { return {}; }
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_INPUT_JOURNAL_H_
