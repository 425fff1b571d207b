#include "server/storage/data_directory.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <algorithm>
#include <filesystem>

namespace rsp::server::storage {
namespace {

namespace fs = std::filesystem;

constexpr char kSessionsFolder[] = "sessions";
constexpr char kSessionFile[] = "session.pb";
constexpr char kJournalFile[] = "journal.log";
// Session folders are "s-" and the id: an id may be "." or "..", a folder name may not.
constexpr char kFolderPrefix[] = "s-";

core::Status Errno(const std::string& what) {
  return {core::StatusCode::kUnavailable, what + ": " + std::strerror(errno)};
}

}  // namespace

std::optional<FsyncPolicy> ParseFsyncPolicy(const std::string& name) {
  if (name == "always") return FsyncPolicy::kAlways;
  if (name == "batch") return FsyncPolicy::kBatch;
  if (name == "never") return FsyncPolicy::kNever;
  return std::nullopt;
}

std::string FsyncPolicyName(FsyncPolicy policy) {
  switch (policy) {
    case FsyncPolicy::kAlways:
      return "always";
    case FsyncPolicy::kBatch:
      return "batch";
    case FsyncPolicy::kNever:
      return "never";
  }
  return "?";
}

GroupCommit::GroupCommit(int fd, std::chrono::microseconds interval)
    : fd_(fd), interval_(interval), thread_([this] { Run(); }) {}

GroupCommit::~GroupCommit() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

core::Status GroupCommit::Wait() {
  std::unique_lock<std::mutex> lock(mutex_);
  // Round started_ + 1 has not begun: what the caller wrote before now is in it.
  const uint64_t round = started_ + 1;
  if (requested_ < round) {
    requested_ = round;
    changed_.notify_all();
  }
  changed_.wait(lock, [&] { return finished_ >= round || stop_; });
  if (finished_ < round) return {core::StatusCode::kUnavailable, "the server is stopping"};
  return failed_round_ >= round ? failure_ : core::Status::Ok();
}

void GroupCommit::Run() {
  auto last_start = std::chrono::steady_clock::now() - interval_;
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    changed_.wait(lock, [&] { return stop_ || requested_ > started_; });
    if (stop_) {
      // Nobody is left to wait once the directory closes; sync what is written anyway.
      lock.unlock();
      ::syncfs(fd_);
      return;
    }
    // At most one round per interval: the waiters of a few milliseconds share one sync.
    changed_.wait_until(lock, last_start + interval_, [&] { return stop_; });
    last_start = std::chrono::steady_clock::now();
    const uint64_t round = ++started_;
    lock.unlock();
    const int result = ::syncfs(fd_);
    const int error = errno;
    lock.lock();
    finished_ = round;
    if (result != 0) {
      failed_round_ = round;
      failure_ = {core::StatusCode::kUnavailable,
                  std::string("syncfs of the data directory failed: ") + std::strerror(error)};
    }
    changed_.notify_all();
  }
}

SessionJournalFile::SessionJournalFile(std::string path, FsyncPolicy policy,
                                       std::shared_ptr<GroupCommit> group)
    : path_(std::move(path)), policy_(policy), group_(std::move(group)) {}

core::Status SessionJournalFile::Start() { return JournalWriter::Open(path_, 0, &writer_); }

core::Status SessionJournalFile::Append(const SensorInput& input) {
  if (!writer_) return {core::StatusCode::kUnavailable, "the journal is not open"};
  record_.Clear();
  record_.set_stream_id(input.stream_id);
  record_.set_sequence(input.sequence);
  if (!input.rejected.ok()) {
    record_.set_rejected_code(static_cast<int32_t>(input.rejected.code()));
    record_.set_rejected_message(input.rejected.message());
  } else if (input.wire.empty()) {
    return {core::StatusCode::kFailedPrecondition,
            "an input without its message as it arrived cannot be journaled"};
  } else {
    record_.set_message(input.wire);
  }
  record_.SerializeToString(&payload_);
  return writer_->Append(payload_);
}

core::Status SessionJournalFile::Commit() {
  if (!writer_) return {core::StatusCode::kUnavailable, "the journal is not open"};
  switch (policy_) {
    case FsyncPolicy::kAlways:
      return writer_->Sync();
    case FsyncPolicy::kBatch:
      return group_->Wait();
    case FsyncPolicy::kNever:
      break;
  }
  return core::Status::Ok();
}

core::Status SessionJournalFile::Replay(const Decoder& decode,
                                        const std::function<void(const SensorInput&)>& apply) {
  spb::JournalRecord record;
  SensorInput input;
  const core::Status scanned = ScanJournal(
      path_,
      [&](uint64_t index, const std::string& payload) {
        if (!record.ParseFromString(payload)) {
          return core::Status{core::StatusCode::kDataLoss,
                              "record " + std::to_string(index) + " of " + path_ +
                                  " passes its CRC but is not a JournalRecord"};
        }
        input = SensorInput();
        if (record.rejected_code() != 0) {
          input.stream_id = record.stream_id();
          input.sequence = record.sequence();
          input.rejected = {static_cast<core::StatusCode>(record.rejected_code()),
                            record.rejected_message()};
        } else {
          RSP_RETURN_IF_ERROR(decode(record, &input));
        }
        apply(input);
        return core::Status::Ok();
      },
      &scan_);
  // A session created but killed before its journal existed has none: it starts empty.
  if (!scanned.ok() && scanned.code() != core::StatusCode::kNotFound) return scanned;
  return JournalWriter::Open(path_, scan_.valid_bytes, &writer_);
}

DataDirectory::DataDirectory(const DataDirectoryOptions& options, int lock_fd)
    : options_(options), lock_fd_(lock_fd) {
  if (options_.fsync == FsyncPolicy::kBatch) {
    group_ = std::make_shared<GroupCommit>(lock_fd_, options_.batch_interval);
  }
}

DataDirectory::~DataDirectory() {
  group_.reset();
  ::close(lock_fd_);  // Releases the lock.
}

core::Status DataDirectory::Open(const DataDirectoryOptions& options,
                                 std::shared_ptr<DataDirectory>* directory) {
  std::error_code error;
  fs::create_directories(fs::path(options.path) / kSessionsFolder, error);
  if (error) {
    return {core::StatusCode::kUnavailable,
            "cannot create the data directory " + options.path + ": " + error.message()};
  }
  const std::string lock_path = (fs::path(options.path) / "LOCK").string();
  const int fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) return Errno("cannot open " + lock_path);
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd);
    return {core::StatusCode::kFailedPrecondition,
            "the data directory " + options.path + " is in use by another rsp-server"};
  }
  directory->reset(new DataDirectory(options, fd));
  return core::Status::Ok();
}

std::string DataDirectory::SessionFolder(const std::string& id) const {
  return (fs::path(options_.path) / kSessionsFolder / (kFolderPrefix + id)).string();
}

core::Status DataDirectory::Open(const std::string& id, const std::string& description,
                                 std::shared_ptr<InputJournal>* journal) {
  spb::StoredSession stored;
  stored.set_format_version(1);
  stored.set_session_id(id);
  if (!stored.mutable_request()->ParseFromString(description)) {
    return core::Status::InvalidArgument("the session's description is not a request");
  }
  const std::string folder = SessionFolder(id);
  std::error_code error;
  fs::remove_all(folder, error);  // A failed creation's remains.
  if (!fs::create_directory(folder, error)) {
    return {core::StatusCode::kUnavailable,
            "cannot create " + folder + ": " + (error ? error.message() : "it exists")};
  }
  // The journal exists before the description: a session found on start always has both.
  auto file = std::make_shared<SessionJournalFile>(
      (fs::path(folder) / kJournalFile).string(), options_.fsync, group_);
  RSP_RETURN_IF_ERROR(file->Start());
  RSP_RETURN_IF_ERROR(
      WriteFileAtomically((fs::path(folder) / kSessionFile).string(), stored.SerializeAsString()));
  *journal = std::move(file);
  return core::Status::Ok();
}

void DataDirectory::Remove(const std::string& id) {
  // Renamed first (atomic): a half-removed folder is never taken for a session on start.
  const fs::path folder = SessionFolder(id);
  const fs::path removed = fs::path(options_.path) / ("removed-" + folder.filename().string());
  std::error_code error;
  fs::remove_all(removed, error);
  fs::rename(folder, removed, error);
  fs::remove_all(error ? folder : removed, error);
}

std::vector<StoredSession> DataDirectory::List(std::vector<std::string>* problems) const {
  std::vector<StoredSession> sessions;
  std::error_code error;
  for (const auto& entry : fs::directory_iterator(fs::path(options_.path), error)) {
    // Remains of a removal the server did not finish.
    if (entry.path().filename().string().rfind("removed-", 0) == 0) {
      fs::remove_all(entry.path(), error);
    }
  }
  std::vector<fs::path> folders;
  for (const auto& entry :
       fs::directory_iterator(fs::path(options_.path) / kSessionsFolder, error)) {
    if (entry.is_directory()) folders.push_back(entry.path());
  }
  std::sort(folders.begin(), folders.end());
  for (const auto& folder : folders) {
    std::string contents;
    StoredSession session;
    const fs::path session_file = folder / kSessionFile;
    if (!fs::exists(session_file)) {
      // Killed while being created, before anything was acknowledged: nothing to keep.
      fs::remove_all(folder, error);
      continue;
    }
    if (!ReadWholeFile(session_file.string(), &contents).ok() ||
        !session.stored.ParseFromString(contents) || session.stored.format_version() != 1 ||
        kFolderPrefix + session.stored.session_id() != folder.filename().string()) {
      problems->push_back(session_file.string() + " is not a stored session (format 1)");
      continue;
    }
    session.id = session.stored.session_id();
    session.journal = std::make_shared<SessionJournalFile>((folder / kJournalFile).string(),
                                                           options_.fsync, group_);
    sessions.push_back(std::move(session));
  }
  return sessions;
}

}  // namespace rsp::server::storage
