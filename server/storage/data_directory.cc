#include "server/storage/data_directory.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>

namespace rsp::server::storage {
namespace {

namespace fs = std::filesystem;

constexpr char kSessionsFolder[] = "sessions";
constexpr char kSessionFile[] = "session.pb";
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

void GroupCommit::Enqueue(std::function<core::Status()> flush,
                          std::function<void(core::Status)> done) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    waiting_.push_back({std::move(flush), std::move(done)});
  }
  changed_.notify_all();
}

void GroupCommit::Run() {
  auto last_start = std::chrono::steady_clock::now() - interval_;
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    changed_.wait(lock, [&] { return stop_ || !waiting_.empty(); });
    if (waiting_.empty()) return;  // Stopping, nothing waits.
    // At most one round per interval: the waiters of a few milliseconds share one sync.
    if (!stop_) changed_.wait_until(lock, last_start + interval_, [&] { return stop_; });
    last_start = std::chrono::steady_clock::now();
    // What waits now was written before this round starts: the sync covers it.
    std::vector<Waiter> round;
    round.swap(waiting_);
    lock.unlock();
    std::vector<core::Status> flushed(round.size());
    for (size_t k = 0; k < round.size(); ++k) {
      if (round[k].flush) flushed[k] = round[k].flush();
    }
    core::Status status;
    if (::syncfs(fd_) != 0) {
      status = {core::StatusCode::kUnavailable,
                std::string("syncfs of the data directory failed: ") + std::strerror(errno)};
    }
    for (size_t k = 0; k < round.size(); ++k) {
      round[k].done(flushed[k].ok() ? status : flushed[k]);
    }
    lock.lock();
  }
}

BackgroundWriter::BackgroundWriter()
    : thread_([this] {
        std::unique_lock<std::mutex> lock(mutex_);
        for (;;) {
          changed_.wait(lock, [&] { return stop_ || !jobs_.empty(); });
          if (jobs_.empty()) return;  // Stopping, and everything is done.
          std::function<void()> job = std::move(jobs_.front());
          jobs_.pop_front();
          lock.unlock();
          job();
          lock.lock();
        }
      }) {}

BackgroundWriter::~BackgroundWriter() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

void BackgroundWriter::Post(std::function<void()> job) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    jobs_.push_back(std::move(job));
  }
  changed_.notify_all();
}

namespace {

constexpr char kSnapshotMagic[] = "RSPSNAP1";

std::string SegmentName(uint64_t start) {
  char name[40];
  std::snprintf(name, sizeof(name), "journal-%020llu.log", static_cast<unsigned long long>(start));
  return name;
}

std::string SnapshotName(uint64_t records) {
  char name[40];
  std::snprintf(name, sizeof(name), "snapshot-%020llu.pb",
                static_cast<unsigned long long>(records));
  return name;
}

// The numbered files of a session folder ("journal-N.log", "snapshot-N.pb"), by number.
std::vector<std::pair<uint64_t, fs::path>> Numbered(const std::string& folder,
                                                    const std::string& prefix,
                                                    const std::string& suffix) {
  std::vector<std::pair<uint64_t, fs::path>> files;
  std::error_code error;
  for (const auto& entry : fs::directory_iterator(folder, error)) {
    const std::string name = entry.path().filename().string();
    if (name.size() != prefix.size() + 20 + suffix.size() || name.rfind(prefix, 0) != 0 ||
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0) {
      continue;
    }
    const std::string digits = name.substr(prefix.size(), 20);
    if (digits.find_first_not_of("0123456789") != std::string::npos) continue;
    files.emplace_back(std::stoull(digits), entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

// Fault injection for tests that kill the server during a snapshot write: with
// RSP_FAULT_SNAPSHOT_PAUSE_MS set, every snapshot write pauses that long half way through.
std::function<void()> SnapshotFault() {
  static const int pause_ms = [] {
    const char* value = std::getenv("RSP_FAULT_SNAPSHOT_PAUSE_MS");
    return value ? std::atoi(value) : 0;
  }();
  if (pause_ms <= 0) return nullptr;
  return [] { std::this_thread::sleep_for(std::chrono::milliseconds(pause_ms)); };
}

core::Status ReadSnapshot(const fs::path& path, spb::Snapshot* snapshot) {
  std::string contents;
  RSP_RETURN_IF_ERROR(ReadWholeFile(path.string(), &contents));
  const size_t header = kJournalMagicBytes + kRecordHeaderBytes;
  if (contents.size() < header || contents.compare(0, kJournalMagicBytes, kSnapshotMagic) != 0) {
    return {core::StatusCode::kDataLoss, path.string() + " has no RSPSNAP1 magic"};
  }
  const std::string framed = FrameRecord(contents.substr(header));
  if (contents.compare(kJournalMagicBytes, framed.size(), framed) != 0 ||
      contents.size() != kJournalMagicBytes + framed.size()) {
    return {core::StatusCode::kDataLoss, path.string() + ": its length or CRC32C does not match"};
  }
  if (!snapshot->ParseFromString(contents.substr(header)) || snapshot->format_version() != 1) {
    return {core::StatusCode::kDataLoss, path.string() + " is not a Snapshot (format 1)"};
  }
  return core::Status::Ok();
}

// After snapshot `records` is on disk: keeps it and the one before, and the segments from that
// one on; with a single snapshot, everything (a full replay is its fallback).
void Prune(const std::string& folder, uint64_t records) {
  std::error_code error;
  auto snapshots = Numbered(folder, "snapshot-", ".pb");
  std::vector<uint64_t> kept;
  for (auto it = snapshots.rbegin(); it != snapshots.rend(); ++it) {
    if (it->first > records) continue;  // A newer one, written meanwhile.
    if (kept.size() < 2) {
      kept.push_back(it->first);
    } else {
      fs::remove(it->second, error);
    }
  }
  if (kept.size() < 2) return;
  const uint64_t oldest = kept.back();
  const auto segments = Numbered(folder, "journal-", ".log");
  for (size_t k = 0; k + 1 < segments.size(); ++k) {
    if (segments[k + 1].first <= oldest) fs::remove(segments[k].second, error);
  }
}

}  // namespace

SessionJournalFile::SessionJournalFile(std::string folder, const Options& options,
                                       std::shared_ptr<GroupCommit> group,
                                       std::shared_ptr<BackgroundWriter> background)
    : folder_(std::move(folder)),
      options_(options),
      group_(std::move(group)),
      background_(std::move(background)) {}

core::Status SessionJournalFile::OpenSegment(uint64_t start, uint64_t valid_bytes) {
  std::lock_guard<std::mutex> lock(write_mutex_);
  writer_.reset();
  RSP_RETURN_IF_ERROR(JournalWriter::Open((fs::path(folder_) / SegmentName(start)).string(),
                                          valid_bytes, &writer_));
  return core::Status::Ok();
}

core::Status SessionJournalFile::Start() { return OpenSegment(0, 0); }

core::Status SessionJournalFile::Append(const SensorInput& input) {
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
  // Framed where it is written from: no copy of the message beyond the record's own.
  const size_t size = record_.ByteSizeLong();
  std::lock_guard<std::mutex> lock(write_mutex_);
  if (!writer_) return {core::StatusCode::kUnavailable, "the journal is not open"};
  std::string& framed = options_.fsync == FsyncPolicy::kBatch ? buffer_ : payload_;
  if (&framed == &payload_) payload_.clear();
  const size_t at = framed.size();
  framed.resize(at + kRecordHeaderBytes + size);
  record_.SerializeWithCachedSizesToArray(
      reinterpret_cast<uint8_t*>(&framed[at + kRecordHeaderBytes]));
  FrameInPlace(&framed, at);
  if (&framed == &buffer_) {
    ++buffered_;
  } else {
    RSP_RETURN_IF_ERROR(writer_->AppendFramed(payload_, 1));
  }
  ++records_;
  return core::Status::Ok();
}

core::Status SessionJournalFile::Flush() {
  std::lock_guard<std::mutex> lock(write_mutex_);
  if (buffered_ == 0) return core::Status::Ok();
  if (!writer_) return {core::StatusCode::kUnavailable, "the journal is not open"};
  const core::Status status = writer_->AppendFramed(buffer_, buffered_);
  buffer_.clear();
  buffered_ = 0;
  return status;
}

void SessionJournalFile::Commit(std::function<void(core::Status)> done) {
  switch (options_.fsync) {
    case FsyncPolicy::kAlways: {
      std::lock_guard<std::mutex> lock(write_mutex_);
      if (!writer_) return done({core::StatusCode::kUnavailable, "the journal is not open"});
      return done(writer_->Sync());
    }
    case FsyncPolicy::kBatch:
      // The session waits for every commit before it goes: `this` outlives the round.
      return group_->Enqueue([this] { return Flush(); }, std::move(done));
    case FsyncPolicy::kNever:
      break;
  }
  done(core::Status::Ok());
}

bool SessionJournalFile::SnapshotDue(bool closing) const {
  if (options_.snapshot_records == 0 || !writer_ || records_ == last_snapshot_) return false;
  return closing || records_ - last_snapshot_ >= options_.snapshot_records;
}

void SessionJournalFile::Snapshot(std::string state) {
  // Records from here on go to a new segment, so that older segments can go with old snapshots.
  bool synced = Flush().ok();
  {
    std::lock_guard<std::mutex> lock(write_mutex_);
    synced = synced && writer_ && writer_->Sync().ok();
  }
  if (synced && OpenSegment(records_, 0).ok()) last_snapshot_ = records_;
  if (!writer_) {
    notes_.push_back("cannot start a journal segment at record " + std::to_string(records_));
    return;
  }
  spb::Snapshot snapshot;
  snapshot.set_format_version(1);
  snapshot.set_journal_records(records_);
  snapshot.set_state(std::move(state));
  {
    std::lock_guard<std::mutex> lock(pending_->mutex);
    pending_->contents = kSnapshotMagic + FrameRecord(snapshot.SerializeAsString());
    pending_->records = records_;
    if (pending_->queued) return;  // The posted job will write this newer one instead.
    pending_->queued = true;
  }
  background_->Post([folder = folder_, pending = pending_] {
    std::string contents;
    uint64_t records = 0;
    {
      std::lock_guard<std::mutex> lock(pending->mutex);
      contents.swap(pending->contents);
      records = pending->records;
      pending->queued = false;
    }
    const std::string path = (fs::path(folder) / SnapshotName(records)).string();
    // A session deleted meanwhile has no folder any more: nothing to keep.
    if (WriteFileAtomically(path, contents, SnapshotFault()).ok()) Prune(folder, records);
  });
}

core::Status SessionJournalFile::Replay(const Decoder& decode,
                                        const std::function<core::Status(const std::string&)>& load,
                                        const std::function<void(const SensorInput&)>& apply) {
  std::error_code error;
  for (const auto& entry : fs::directory_iterator(folder_, error)) {
    if (entry.path().extension() == ".tmp") fs::remove(entry.path(), error);  // A torn write.
  }
  const auto segments = Numbered(folder_, "journal-", ".log");
  const auto snapshots = Numbered(folder_, "snapshot-", ".pb");
  base_ = 0;
  bool loaded = false;
  for (auto it = snapshots.rbegin(); it != snapshots.rend() && !loaded; ++it) {
    spb::Snapshot snapshot;
    core::Status status = ReadSnapshot(it->second, &snapshot);
    if (status.ok() && snapshot.journal_records() != it->first) {
      status = {core::StatusCode::kDataLoss, it->second.string() + " names another record"};
    }
    if (status.ok()) status = load(snapshot.state());
    if (status.ok()) {
      base_ = it->first;
      loaded = true;
    } else {
      notes_.push_back("snapshot " + it->second.filename().string() +
                       " not used: " + status.message());
    }
  }
  // The segments from the last one starting at or before base_, gapless.
  size_t first = 0;
  while (first + 1 < segments.size() && segments[first + 1].first <= base_) ++first;
  if (segments.empty() ? base_ != 0 || !snapshots.empty() : segments[first].first > base_) {
    return {core::StatusCode::kDataLoss,
            "no snapshot loads and the journal before record " +
                std::to_string(segments.empty() ? 0 : segments[first].first) + " is gone"};
  }
  uint64_t next = segments.empty() ? 0 : segments[first].first;
  size_t last = first;
  JournalScan scan;
  spb::JournalRecord record;
  SensorInput input;
  for (size_t k = first; k < segments.size(); ++k) {
    if (segments[k].first != next) {
      notes_.push_back("journal segment " + segments[k].second.filename().string() +
                       " does not follow record " + std::to_string(next) +
                       ": it and later "
                       "ones are not replayed");
      break;
    }
    last = k;
    const uint64_t start = segments[k].first;
    const core::Status scanned = ScanJournal(
        segments[k].second.string(),
        [&](uint64_t index, const std::string& payload) {
          if (start + index < base_) return core::Status::Ok();
          if (!record.ParseFromString(payload)) {
            return core::Status{core::StatusCode::kDataLoss,
                                "record " + std::to_string(start + index) +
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
        &scan);
    RSP_RETURN_IF_ERROR(scanned);
    next = start + scan.records;
    if (!scan.damage.empty()) {
      notes_.push_back("journal cut after record " + std::to_string(next) + " (" +
                       segments[k].second.filename().string() + ", " +
                       std::to_string(scan.valid_bytes) + " of " + std::to_string(scan.file_bytes) +
                       " bytes): " + scan.damage);
      if (k + 1 < segments.size()) {
        notes_.push_back("the " + std::to_string(segments.size() - k - 1) +
                         " later journal segment(s) cannot follow the cut: not replayed");
      }
      break;
    }
  }
  if (next < base_) {
    return {core::StatusCode::kDataLoss, "the journal ends at record " + std::to_string(next) +
                                             ", before its snapshot's " + std::to_string(base_)};
  }
  // Later segments that cannot follow are set aside (kept, renamed), never appended after.
  for (size_t k = last + 1; k < segments.size(); ++k) {
    fs::rename(segments[k].second, segments[k].second.string() + ".unreplayed", error);
  }
  records_ = next;
  last_snapshot_ = base_;
  if (segments.empty()) return OpenSegment(0, 0);
  return OpenSegment(segments[last].first, scan.valid_bytes);
}

DataDirectory::DataDirectory(const DataDirectoryOptions& options, int lock_fd)
    : options_(options), lock_fd_(lock_fd), background_(std::make_shared<BackgroundWriter>()) {
  if (options_.fsync == FsyncPolicy::kBatch) {
    group_ = std::make_shared<GroupCommit>(lock_fd_, options_.batch_interval);
  }
}

DataDirectory::~DataDirectory() {
  background_.reset();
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
  if (!stored.ParseFromString(description)) {
    return core::Status::InvalidArgument("the session's description is not a StoredSession");
  }
  stored.set_format_version(1);
  stored.set_session_id(id);
  const std::string folder = SessionFolder(id);
  std::error_code error;
  fs::remove_all(folder, error);  // A failed creation's remains.
  if (!fs::create_directory(folder, error)) {
    return {core::StatusCode::kUnavailable,
            "cannot create " + folder + ": " + (error ? error.message() : "it exists")};
  }
  // The journal exists before the description: a session found on start always has both.
  auto file = std::make_shared<SessionJournalFile>(
      folder, SessionJournalFile::Options{options_.fsync, options_.snapshot_records}, group_,
      background_);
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
    session.journal = std::make_shared<SessionJournalFile>(
        folder.string(), SessionJournalFile::Options{options_.fsync, options_.snapshot_records},
        group_, background_);
    sessions.push_back(std::move(session));
  }
  return sessions;
}

}  // namespace rsp::server::storage
