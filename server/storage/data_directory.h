#ifndef RSP_SERVER_STORAGE_DATA_DIRECTORY_H_
#define RSP_SERVER_STORAGE_DATA_DIRECTORY_H_

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "common/job_thread.h"
#include "proto/rsp/storage/v1/storage.pb.h"
#include "server/session/input_journal.h"
#include "server/storage/group_commit.h"
#include "server/storage/journal_file.h"
#include "server/storage/storage_health.h"

// rsp-server's --data-dir: one folder per session holding its creation request and its input
// journal (proto/rsp/storage/v1/storage.proto), so that sessions outlive the process.
namespace rsp::server {

namespace spb = ::rsp::storage::v1;

// When an acknowledged input is on disk. kAlways: every batch the worker takes is fdatasync'ed
// before its acks. kBatch: group commit: one syncfs(2) of the data directory's file system
// every batch_interval covers every session's journal written since (acks wait for it).
// kNever: written to the kernel before the ack (survives a killed process, not a power cut).
enum class FsyncPolicy { kAlways, kBatch, kNever };

std::optional<FsyncPolicy> ParseFsyncPolicy(const std::string& name);
std::string FsyncPolicyName(FsyncPolicy policy);

struct DataDirectoryOptions {
  std::string path;
  FsyncPolicy fsync = FsyncPolicy::kBatch;
  std::chrono::microseconds batch_interval{std::chrono::milliseconds(20)};
  uint64_t snapshot_records = 20000;  // A snapshot every this many journal records; 0: none.
};

// One session's journal, in segments, and its snapshots: appends records, commits them per the
// policy, starts a segment and writes a snapshot (in the background) every `snapshot_records`
// records; on restart loads the newest good snapshot and replays the records after it.
class SessionJournalFile : public InputJournal {
 public:
  // Turns a stored record back into the input it was (the server's decoding of messages).
  using Decoder = std::function<core::Status(const spb::JournalRecord&, SensorInput*)>;

  struct Options {
    FsyncPolicy fsync = FsyncPolicy::kBatch;
    uint64_t snapshot_records = 20000;  // 0: no snapshots.
  };

  SessionJournalFile(std::string folder, const Options& options, std::shared_ptr<GroupCommit> group,
                     std::shared_ptr<common::JobThread> background,
                     std::shared_ptr<StorageHealth> health);
  ~SessionJournalFile() override;

  core::Status Append(const SensorInput& input) override;
  void Commit(std::function<void(core::Status)> done) override;
  bool SnapshotDue(bool closing) const override;
  void Snapshot(std::string state) override;
  core::Status failure() const override;
  core::Status Retry() override;

  // A new journal (its first segment empty, on disk).
  core::Status Start();
  // Hands the newest snapshot that loads to `load` (older ones when it fails), applies every
  // good record after it in order, cuts what follows the last one and opens the journal for
  // appending. What it found wrong is in notes().
  core::Status Replay(const Decoder& decode,
                      const std::function<core::Status(const std::string&)>& load,
                      const std::function<void(const SensorInput&)>& apply);

  uint64_t records() const { return records_; }
  uint64_t snapshot_records() const { return base_; }  // Where the last replay started.
  const std::vector<std::string>& notes() const { return notes_; }

 private:
  core::Status OpenSegment(uint64_t start, uint64_t valid_bytes);
  // Under write_mutex_: a failed writer reopened at its last good size (what it wrote past
  // that is cut: it was this server's own partial write), and failure_ cleared.
  core::Status ReopenLocked();
  // Under write_mutex_: records `status` as the journal's failure (logged once).
  core::Status FailLocked(core::Status status);

  const std::string folder_;
  const Options options_;
  const std::shared_ptr<GroupCommit> group_;
  const std::shared_ptr<common::JobThread> background_;
  const std::shared_ptr<StorageHealth> health_;  // Told when failure_ sets and clears.
  core::Status Flush();                          // Writes the buffered records (kBatch).

  // kBatch buffers the framed records until the group commit's round writes them all with one
  // write(2): fewer writes, and an ack still follows both the write and the sync.
  mutable std::mutex write_mutex_;  // Guards writer_, buffer_ and failure_ (worker, commit thread).
  std::string buffer_;
  uint64_t buffered_ = 0;                  // Records in buffer_.
  std::unique_ptr<JournalWriter> writer_;  // The newest segment.
  uint64_t segment_start_ = 0;             // Its first record's number.
  // Set by a failed write or sync; buffer_ then holds every record not yet written (kBatch),
  // and nothing new is taken until Retry() writes them.
  core::Status failure_;
  uint64_t records_ = 0;        // Journaled so far, over all segments.
  uint64_t last_snapshot_ = 0;  // Records covered by the newest snapshot.
  uint64_t base_ = 0;
  spb::JournalRecord record_;  // Reused: no allocation per input.
  std::string payload_;        // The framed record being written (reused).
  std::vector<std::string> notes_;
  // The newest snapshot not yet written: a writer behind (a burst, a replay catching up)
  // writes only the newest one, never a queue of stale ones.
  struct PendingSnapshot {
    std::mutex mutex;      // Guards the fields below (the worker and the background writer).
    std::string contents;  // The session's state, as SaveState wrote it.
    uint64_t records = 0;
    bool queued = false;  // A write job is posted and has not taken `contents` yet.
  };
  std::shared_ptr<PendingSnapshot> pending_ = std::make_shared<PendingSnapshot>();
};

// A stored session as found at start.
struct StoredSession {
  std::string id;
  spb::StoredSession stored;
  std::shared_ptr<SessionJournalFile> journal;  // Replay() it once.
};

// Beside a quarantined folder (DataDirectory::Quarantine): its session id, then why.
inline constexpr char kQuarantineReasonSuffix[] = ".reason";

class DataDirectory : public SessionStorage {
 public:
  // Creates the folder if need be and locks it: a second server on the same folder fails.
  static core::Status Open(const DataDirectoryOptions& options,
                           std::shared_ptr<DataDirectory>* directory);
  ~DataDirectory() override;

  core::Status Open(const std::string& id, const std::string& description,
                    std::shared_ptr<InputJournal>* journal) override;
  void Remove(const std::string& id) override;
  std::vector<Quarantined> ListQuarantined() const override;

  // Every stored session, in id order. Folders that cannot be read are quarantined and said in
  // `problems`; a folder holding no more than an empty journal (a creation killed before its
  // description, so before any ack) is removed, and said there too.
  std::vector<StoredSession> List(std::vector<std::string>* problems) const;

  // Moves session `id`'s folder to quarantine/ with `reason` beside it (never deletes it):
  // the session is not restored, and its id cannot be created again until an admin removes
  // the quarantined folder (docs/operations.md). Returns where the data now is.
  std::string Quarantine(const std::string& id, const std::string& reason) const;

  const DataDirectoryOptions& options() const { return options_; }
  // Whether every journal writes (the server's health service reports it).
  StorageHealth* health() const { return health_.get(); }

 private:
  DataDirectory(const DataDirectoryOptions& options, int lock_fd);
  std::string SessionFolder(const std::string& id) const;
  std::string QuarantineFolder() const;

  const DataDirectoryOptions options_;
  const int lock_fd_;  // Holds the folder's lock; also the file group commit syncs through.
  std::shared_ptr<GroupCommit> group_;  // kBatch only.
  std::shared_ptr<common::JobThread> background_;
  std::shared_ptr<StorageHealth> health_ = std::make_shared<StorageHealth>();
};

}  // namespace rsp::server

#endif  // RSP_SERVER_STORAGE_DATA_DIRECTORY_H_
