#ifndef RSP_SERVER_STORAGE_DATA_DIRECTORY_H_
#define RSP_SERVER_STORAGE_DATA_DIRECTORY_H_

#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "proto/rsp/storage/v1/storage.pb.h"
#include "server/session/input_journal.h"
#include "server/storage/journal_file.h"

// rsp-server's --data-dir: one folder per session holding its creation request and its input
// journal (proto/rsp/storage/v1/storage.proto), so that sessions outlive the process.
namespace rsp::server::storage {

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
  std::chrono::microseconds batch_interval{std::chrono::milliseconds(10)};
};

// Group commit for FsyncPolicy::kBatch: a thread runs one syncfs(2) per round, at most one
// round per interval, whenever someone waits.
class GroupCommit {
 public:
  GroupCommit(int fd, std::chrono::microseconds interval);
  ~GroupCommit();

  // Blocks until a round that started after this call has finished; its error if it failed.
  core::Status Wait();

 private:
  void Run();

  const int fd_;  // Any file of the file system to sync.
  const std::chrono::microseconds interval_;
  std::mutex mutex_;  // Guards the round counters, the error and stop_.
  std::condition_variable changed_;
  uint64_t requested_ = 0;  // The highest round someone waits for.
  uint64_t started_ = 0;
  uint64_t finished_ = 0;
  uint64_t failed_round_ = 0;
  core::Status failure_;
  bool stop_ = false;
  std::thread thread_;
};

// One session's journal file: appends records, commits them per the policy, and on restart
// replays the good ones and cuts a damaged tail.
class SessionJournalFile : public InputJournal {
 public:
  // Turns a stored record back into the input it was (the server's decoding of messages).
  using Decoder = std::function<core::Status(const spb::JournalRecord&, SensorInput*)>;

  SessionJournalFile(std::string path, FsyncPolicy policy, std::shared_ptr<GroupCommit> group);

  core::Status Append(const SensorInput& input) override;
  core::Status Commit() override;

  // A new journal (empty, its magic on disk).
  core::Status Start();
  // Applies every good record in order, then cuts what follows the last one and opens the
  // journal for appending. What was cut is in scan().damage.
  core::Status Replay(const Decoder& decode, const std::function<void(const SensorInput&)>& apply);

  const JournalScan& scan() const { return scan_; }

 private:
  const std::string path_;
  const FsyncPolicy policy_;
  const std::shared_ptr<GroupCommit> group_;
  std::unique_ptr<JournalWriter> writer_;
  spb::JournalRecord record_;  // Reused: no allocation per input.
  std::string payload_;
  JournalScan scan_;
};

// A stored session as found at start.
struct StoredSession {
  std::string id;
  spb::StoredSession stored;
  std::shared_ptr<SessionJournalFile> journal;  // Replay() it once.
};

class DataDirectory : public SessionStorage {
 public:
  // Creates the folder if need be and locks it: a second server on the same folder fails.
  static core::Status Open(const DataDirectoryOptions& options,
                           std::shared_ptr<DataDirectory>* directory);
  ~DataDirectory() override;

  core::Status Open(const std::string& id, const std::string& description,
                    std::shared_ptr<InputJournal>* journal) override;
  void Remove(const std::string& id) override;

  // Every stored session, in id order; folders that cannot be read are listed in `problems`
  // and left alone.
  std::vector<StoredSession> List(std::vector<std::string>* problems) const;

  const DataDirectoryOptions& options() const { return options_; }

 private:
  DataDirectory(const DataDirectoryOptions& options, int lock_fd);
  std::string SessionFolder(const std::string& id) const;

  const DataDirectoryOptions options_;
  const int lock_fd_;  // Holds the folder's lock; also the file group commit syncs through.
  std::shared_ptr<GroupCommit> group_;  // kBatch only.
};

}  // namespace rsp::server::storage

#endif  // RSP_SERVER_STORAGE_DATA_DIRECTORY_H_
