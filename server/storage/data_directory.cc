#include "server/storage/data_directory.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "core/common/enum_names.h"
#include "server/storage/compression.h"

namespace rsp::server {
namespace {

namespace fs = std::filesystem;

constexpr char kSessionsFolder[] = "sessions";
constexpr char kSessionFile[] = "session.pb";
// Session folders are "s-" and the id: an id may be "." or "..", a folder name may not.
constexpr char kFolderPrefix[] = "s-";

}  // namespace

namespace {

constexpr core::EnumName<FsyncPolicy> kFsyncPolicyNames[] = {{FsyncPolicy::kAlways, "always"},
                                                             {FsyncPolicy::kBatch, "batch"},
                                                             {FsyncPolicy::kNever, "never"}};

}  // namespace

std::optional<FsyncPolicy> ParseFsyncPolicy(const std::string& name) {
  return core::ParseName(kFsyncPolicyNames, name);
}

std::string FsyncPolicyName(FsyncPolicy policy) {
  return core::NameOf(kFsyncPolicyNames, policy, "?");
}

namespace {

constexpr char kSnapshotMagic[] = "RSPSNAP1";
constexpr uint32_t kSnapshotFormat = 2;  // Its state compressed.
constexpr int kSnapshotZstdLevel = 3;    // zstd's default: most of level 19's size, 20x faster.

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
  if (!snapshot->ParseFromString(contents.substr(header)) || snapshot->format_version() < 1 ||
      snapshot->format_version() > kSnapshotFormat) {
    return {core::StatusCode::kDataLoss, path.string() + " is not a Snapshot (format 1 to " +
                                             std::to_string(kSnapshotFormat) + ")"};
  }
  if (snapshot->format_version() == 2) {
    std::string state;
    RSP_RETURN_IF_ERROR(
        Decompress(snapshot->state(), snapshot->state_bytes(), path.string(), &state));
    snapshot->set_state(std::move(state));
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

// True when `folder` holds nothing but journal segments without a record (a creation's first
// moments: the journal is written before the session's description).
bool HoldsNoRecord(const fs::path& folder) {
  std::error_code error;
  for (const auto& entry : fs::directory_iterator(folder, error)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("journal-", 0) != 0 || entry.file_size(error) > kJournalMagicBytes) return false;
  }
  return !error;
}

}  // namespace

SessionJournalFile::SessionJournalFile(std::string folder, const Options& options,
                                       std::shared_ptr<GroupCommit> group,
                                       std::shared_ptr<common::JobThread> background,
                                       std::shared_ptr<StorageHealth> health)
    : folder_(std::move(folder)),
      options_(options),
      group_(std::move(group)),
      background_(std::move(background)),
      health_(std::move(health)) {}

SessionJournalFile::~SessionJournalFile() {
  if (!failure_.ok() && health_) health_->Recovered();  // Its session is gone.
}

core::Status SessionJournalFile::OpenSegment(uint64_t start, uint64_t valid_bytes) {
  std::lock_guard<std::mutex> lock(write_mutex_);
  writer_.reset();
  // Records written in commits (batch) compress as blocks; written one by one (always,
  // never), a record alone is too small to compress, so those segments stay plain.
  const JournalFormat format =
      options_.fsync == FsyncPolicy::kBatch ? JournalFormat::kCompressed : JournalFormat::kPlain;
  RSP_RETURN_IF_ERROR(JournalWriter::Open((fs::path(folder_) / SegmentName(start)).string(),
                                          valid_bytes, &writer_, format));
  segment_start_ = start;
  return core::Status::Ok();
}

core::Status SessionJournalFile::ReopenLocked() {
  if (!writer_) return {core::StatusCode::kUnavailable, "the journal is not open"};
  std::unique_ptr<JournalWriter> reopened;
  RSP_RETURN_IF_ERROR(JournalWriter::Open(
      (fs::path(folder_) / SegmentName(segment_start_)).string(), writer_->bytes(), &reopened));
  writer_ = std::move(reopened);
  return core::Status::Ok();
}

core::Status SessionJournalFile::FailLocked(core::Status status) {
  if (failure_.ok()) {
    if (health_) health_->Failed();
    spdlog::error(
        "{}: {}; this session takes no input until the journal can be written "
        "({} records held)",
        folder_, status.message(), buffered_);
  }
  failure_ = status;
  return status;
}

core::Status SessionJournalFile::failure() const {
  std::lock_guard<std::mutex> lock(write_mutex_);
  return failure_;
}

core::Status SessionJournalFile::Retry() {
  std::lock_guard<std::mutex> lock(write_mutex_);
  if (failure_.ok()) return failure_;
  core::Status status = ReopenLocked();
  if (status.ok() && buffered_ > 0) status = writer_->AppendFramed(buffer_, buffered_);
  if (status.ok()) status = writer_->Sync();
  if (!status.ok()) {
    failure_ = status;
    return status;
  }
  spdlog::info("{}: the journal is written again ({} held records)", folder_, buffered_);
  buffer_.clear();
  buffered_ = 0;
  failure_ = core::Status::Ok();
  if (health_) health_->Recovered();
  return failure_;
}

core::Status SessionJournalFile::Start() { return OpenSegment(0, 0); }

core::Status SessionJournalFile::Append(const SensorInput& input) {
  record_.Clear();
  record_.set_stream_id(input.stream_id);
  record_.set_sequence(input.sequence);
  record_.set_digest(input.digest);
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
  if (!failure_.ok()) return failure_;  // Held records first: none is written after a gap.
  std::string& framed = options_.fsync == FsyncPolicy::kBatch ? buffer_ : payload_;
  if (&framed == &payload_) payload_.clear();
  const size_t at = framed.size();
  framed.resize(at + kRecordHeaderBytes + size);
  record_.SerializeWithCachedSizesToArray(
      reinterpret_cast<uint8_t*>(&framed[at + kRecordHeaderBytes]));
  FrameInPlace(&framed, at);
  if (&framed == &buffer_) {
    ++buffered_;
  } else if (const core::Status written = writer_->AppendFramed(payload_, 1); !written.ok()) {
    return FailLocked(written);  // Not written, so neither applied nor acknowledged.
  }
  ++records_;
  return core::Status::Ok();
}

core::Status SessionJournalFile::Flush() {
  std::lock_guard<std::mutex> lock(write_mutex_);
  // A failed journal acknowledges nothing: what it holds is written by Retry() first.
  if (!failure_.ok()) return failure_;
  if (buffered_ == 0) return core::Status::Ok();
  if (!writer_) return {core::StatusCode::kUnavailable, "the journal is not open"};
  const core::Status status = writer_->AppendFramed(buffer_, buffered_);
  if (!status.ok()) return FailLocked(status);  // The records stay in buffer_.
  buffer_.clear();
  buffered_ = 0;
  return status;
}

void SessionJournalFile::Commit(std::function<void(core::Status)> done) {
  switch (options_.fsync) {
    case FsyncPolicy::kAlways: {
      core::Status synced;
      {
        std::lock_guard<std::mutex> lock(write_mutex_);
        if (!writer_) {
          synced = {core::StatusCode::kUnavailable, "the journal is not open"};
        } else if (synced = failure_; synced.ok()) {
          synced = writer_->Sync();
          if (!synced.ok()) FailLocked(synced);
        }
      }
      return done(synced);
    }
    case FsyncPolicy::kBatch:
      // The session waits for every commit before it goes: `this` outlives the round.
      return group_->Enqueue([this] { return Flush(); }, std::move(done));
    case FsyncPolicy::kNever:
      break;
  }
  done(failure());
}

bool SessionJournalFile::SnapshotDue(bool closing) const {
  if (options_.snapshot_records == 0 || !writer_ || records_ == last_snapshot_) return false;
  if (!failure().ok()) return false;  // Its segment could not start: later, after Retry().
  return closing || records_ - last_snapshot_ >= options_.snapshot_records;
}

void SessionJournalFile::Snapshot(std::string state) {
  // Records from here on go to a new segment, so that older segments can go with old snapshots.
  // A flush that fails keeps its records (Retry() writes them); the snapshot waits for that.
  bool synced = Flush().ok();
  {
    std::lock_guard<std::mutex> lock(write_mutex_);
    if (synced && writer_) {
      const core::Status status = writer_->Sync();
      if (!status.ok()) FailLocked(status);
      synced = status.ok();
    }
  }
  // A snapshot past the records on disk would make the session unrestorable: none until then.
  if (!synced) return;
  if (OpenSegment(records_, 0).ok()) last_snapshot_ = records_;
  if (!writer_) {
    notes_.push_back("cannot start a journal segment at record " + std::to_string(records_));
    return;
  }
  {  // Compressed and framed by the background writer: the worker only hands the state over.
    std::lock_guard<std::mutex> lock(pending_->mutex);
    pending_->contents = std::move(state);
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
    spb::Snapshot snapshot;
    snapshot.set_format_version(kSnapshotFormat);
    snapshot.set_journal_records(records);
    snapshot.set_state_bytes(contents.size());
    snapshot.set_state(Compress(contents, kSnapshotZstdLevel));
    contents = kSnapshotMagic + FrameRecord(snapshot.SerializeAsString());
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
    const std::string name = segments[k].second.filename().string();
    if (segments[k].first != next) {  // Records between were acknowledged and are gone.
      return {core::StatusCode::kDataLoss, "journal segment " + name + " does not follow record " +
                                               std::to_string(next) +
                                               ": segments are missing or emptied"};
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
          input.digest = record.digest();
          apply(input);
          return core::Status::Ok();
        },
        &scan);
    RSP_RETURN_IF_ERROR(scanned);
    next = start + scan.records;
    if (scan.damage.empty()) continue;
    // Only the newest segment's tail can be this server's own unfinished write; damage with
    // good records after it, in the file or in later segments, is corruption of acked data.
    if (scan.intact_after != 0 || k + 1 < segments.size()) {
      return {core::StatusCode::kDataLoss,
              "journal " + name + " is damaged in the middle: " + scan.damage + ", and " +
                  (scan.intact_after != 0
                       ? "good records follow at byte " + std::to_string(scan.intact_after)
                       : std::to_string(segments.size() - k - 1) + " later segment(s) follow")};
    }
    notes_.push_back("journal cut after record " + std::to_string(next) + " (" + name + ", " +
                     std::to_string(scan.valid_bytes) + " of " + std::to_string(scan.file_bytes) +
                     " bytes): a torn last write: " + scan.damage);
  }
  if (next < base_) {
    return {core::StatusCode::kDataLoss, "the journal ends at record " + std::to_string(next) +
                                             ", before its snapshot's " + std::to_string(base_)};
  }
  records_ = next;
  last_snapshot_ = base_;
  if (segments.empty()) return OpenSegment(0, 0);
  return OpenSegment(segments[last].first, scan.valid_bytes);
}

DataDirectory::DataDirectory(const DataDirectoryOptions& options, int lock_fd)
    : options_(options), lock_fd_(lock_fd), background_(std::make_shared<common::JobThread>()) {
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
  for (const auto& quarantined : ListQuarantined()) {
    if (quarantined.session_id == id) {
      return {core::StatusCode::kFailedPrecondition,
              "session '" + id + "' has damaged data quarantined in " + quarantined.folder + " (" +
                  quarantined.reason + "): remove that folder and " + quarantined.folder +
                  kQuarantineReasonSuffix + " to use the id again"};
    }
  }
  const std::string folder = SessionFolder(id);
  std::error_code error;
  if (fs::exists(folder, error)) {  // Not this server's: kept, never overwritten.
    const std::string moved = Quarantine(id, "its folder was there before CreateSession");
    return {core::StatusCode::kFailedPrecondition,
            "session '" + id + "' had a folder this server did not write: quarantined in " + moved};
  }
  if (!fs::create_directory(folder, error)) {
    return {core::StatusCode::kUnavailable, "cannot create " + folder + ": " + error.message()};
  }
  // The journal exists before the description: a session found on start always has both.
  auto file = std::make_shared<SessionJournalFile>(
      folder, SessionJournalFile::Options{options_.fsync, options_.snapshot_records}, group_,
      background_, health_);
  core::Status status = file->Start();
  if (status.ok()) {
    status =
        WriteFileAtomically((fs::path(folder) / kSessionFile).string(), stored.SerializeAsString());
  }
  if (!status.ok()) {
    file.reset();
    fs::remove_all(folder, error);  // Just written by this call, and nothing acknowledged.
    return status;
  }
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
    if (entry.is_directory() && entry.path().filename().string().rfind(kFolderPrefix, 0) == 0) {
      folders.push_back(entry.path());
    }
  }
  std::sort(folders.begin(), folders.end());
  for (const auto& folder : folders) {
    std::string contents;
    StoredSession session;
    const fs::path session_file = folder / kSessionFile;
    const std::string id = folder.filename().string().substr(std::strlen(kFolderPrefix));
    if (!fs::exists(session_file)) {
      if (HoldsNoRecord(folder)) {
        // Killed while being created, before anything was acknowledged: nothing to keep.
        fs::remove_all(folder, error);
        problems->push_back(folder.string() + " removed: a creation cut off before any input");
      } else {
        problems->push_back(folder.string() + " has records but no " + kSessionFile +
                            ": quarantined in " +
                            Quarantine(id, "records without a " + std::string(kSessionFile)));
      }
      continue;
    }
    if (!ReadWholeFile(session_file.string(), &contents).ok() ||
        !session.stored.ParseFromString(contents) || session.stored.format_version() != 1 ||
        kFolderPrefix + session.stored.session_id() != folder.filename().string()) {
      problems->push_back(
          session_file.string() + " is not a stored session (format 1): quarantined in " +
          Quarantine(id, std::string(kSessionFile) + " is not a stored session (format 1)"));
      continue;
    }
    session.id = session.stored.session_id();
    session.journal = std::make_shared<SessionJournalFile>(
        folder.string(), SessionJournalFile::Options{options_.fsync, options_.snapshot_records},
        group_, background_, health_);
    sessions.push_back(std::move(session));
  }
  return sessions;
}

}  // namespace rsp::server
