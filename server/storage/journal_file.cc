#include "server/storage/journal_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <vector>

#include "server/storage/compression.h"

namespace rsp::server {

core::Status Errno(const std::string& what) {
  if (errno == ENOSPC || errno == EDQUOT) {  // Space may return: the caller says what to do.
    return core::Status::ResourceExhausted("disk full: " + what + ": " + std::strerror(errno));
  }
  return {core::StatusCode::kUnavailable, what + ": " + std::strerror(errno)};
}

namespace {

constexpr int kJournalZstdLevel = 1;  // The fastest: a commit's block is compressed inline.

// write(2) until everything is written (a signal or a full pipe may write less).
bool WriteAll(int fd, const char* data, size_t bytes) {
  while (bytes > 0) {
    const ssize_t written = ::write(fd, data, bytes);
    if (written < 0 && errno == EINTR) continue;
    if (written <= 0) return false;
    data += written;
    bytes -= static_cast<size_t>(written);
  }
  return true;
}

std::string Folder(const std::string& path) {
  const size_t slash = path.rfind('/');
  return slash == std::string::npos ? "." : path.substr(0, slash == 0 ? 1 : slash);
}

// The first offset after `from` where a whole record with a matching CRC starts; 0: none.
uint64_t NextIntactRecord(const std::string& contents, size_t from) {
  for (size_t at = from; at + kRecordHeaderBytes <= contents.size(); ++at) {
    const uint32_t length = GetUint32(&contents[at]);
    if (length > contents.size() - at - kRecordHeaderBytes) continue;
    if (MaskedCrc32c(&contents[at + kRecordHeaderBytes], length) == GetUint32(&contents[at + 4])) {
      return at;
    }
  }
  return 0;
}

// A compressed block's records into `records`; what is wrong with it, or "".
std::string Unblock(const std::string& block, std::vector<std::string>* records) {
  uint64_t size = 0;
  std::string framed;
  core::Status status = InflatedSize(block, kMaxRecordBytes, "the block", &size);
  if (status.ok()) status = Decompress(block, size, "the block", &framed);
  if (!status.ok()) return status.message();
  for (size_t at = 0; at < framed.size();) {
    if (framed.size() - at < kRecordHeaderBytes) return "a record's header is cut off inside it";
    const uint32_t length = GetUint32(&framed[at]);
    if (length > framed.size() - at - kRecordHeaderBytes ||
        MaskedCrc32c(&framed[at + kRecordHeaderBytes], length) != GetUint32(&framed[at + 4])) {
      return "record " + std::to_string(records->size()) + " inside it does not hold";
    }
    records->emplace_back(framed, at + kRecordHeaderBytes, length);
    at += kRecordHeaderBytes + length;
  }
  return "";
}

}  // namespace

core::Status ScanJournal(const std::string& path,
                         const std::function<core::Status(uint64_t, const std::string&)>& record,
                         JournalScan* scan) {
  *scan = JournalScan();
  std::ifstream in(path, std::ios::binary);
  if (!in) return core::Status::NotFound("no journal " + path);
  std::string contents((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  scan->file_bytes = contents.size();
  if (contents.size() < kJournalMagicBytes) {
    if (!contents.empty()) scan->damage = "the file is shorter than its magic (a torn creation)";
    return core::Status::Ok();
  }
  const bool compressed = contents.compare(0, kJournalMagicBytes, kCompressedJournalMagic) == 0;
  if (!compressed && contents.compare(0, kJournalMagicBytes, kJournalMagic) != 0) {
    return {core::StatusCode::kDataLoss,
            path + " is not an RSP journal (no RSPJRNL1 or RSPJRNL2 magic)"};
  }
  size_t at = kJournalMagicBytes;
  scan->valid_bytes = at;
  std::string payload;
  std::vector<std::string> records;  // A block's, all checked before the first is handed on.
  while (at < contents.size()) {
    std::ostringstream where;
    where << (compressed ? "the block of record " : "record ") << scan->records << " at byte "
          << at;
    if (contents.size() - at < kRecordHeaderBytes) {
      scan->damage = where.str() + ": its header is cut off";
      break;
    }
    const uint32_t length = GetUint32(&contents[at]);
    const uint32_t crc = GetUint32(&contents[at + 4]);
    if (length > kMaxRecordBytes) {
      scan->damage = where.str() + ": a length of " + std::to_string(length) + " bytes";
      break;
    }
    if (contents.size() - at - kRecordHeaderBytes < length) {
      scan->damage = where.str() + ": " + std::to_string(length) + " bytes announced, " +
                     std::to_string(contents.size() - at - kRecordHeaderBytes) + " there";
      break;
    }
    if (MaskedCrc32c(&contents[at + kRecordHeaderBytes], length) != crc) {
      scan->damage = where.str() + ": its CRC32C does not match";
      break;
    }
    payload.assign(contents, at + kRecordHeaderBytes, length);
    records.clear();
    if (!compressed) {
      records.push_back(std::move(payload));
    } else if (const std::string bad = Unblock(payload, &records); !bad.empty()) {
      scan->damage = where.str() + ": " + bad;  // Its CRC held: written so, not torn.
      break;
    }
    for (const std::string& good : records) {
      RSP_RETURN_IF_ERROR(record(scan->records, good));
      ++scan->records;
    }
    at += kRecordHeaderBytes + length;
    scan->valid_bytes = at;
  }
  if (!scan->damage.empty()) scan->intact_after = NextIntactRecord(contents, at + 1);
  return core::Status::Ok();
}

core::Status JournalWriter::Open(const std::string& path, uint64_t valid_bytes,
                                 std::unique_ptr<JournalWriter>* writer, JournalFormat format) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) return Errno("cannot open " + path);
  std::unique_ptr<JournalWriter> opened(new JournalWriter(fd, valid_bytes));
  char magic[kJournalMagicBytes] = {};
  if (valid_bytes >= kJournalMagicBytes) {  // Appended in the format it was started in.
    if (::pread(fd, magic, kJournalMagicBytes, 0) != static_cast<ssize_t>(kJournalMagicBytes)) {
      return Errno("cannot read the magic of " + path);
    }
    opened->compressed_ = std::memcmp(magic, kCompressedJournalMagic, kJournalMagicBytes) == 0;
  } else {
    opened->compressed_ = format == JournalFormat::kCompressed;
  }
  if (::ftruncate(fd, static_cast<off_t>(valid_bytes)) != 0) return Errno("cannot cut " + path);
  if (::lseek(fd, static_cast<off_t>(valid_bytes), SEEK_SET) < 0) {
    return Errno("cannot seek in " + path);
  }
  if (valid_bytes < kJournalMagicBytes) {
    if (::ftruncate(fd, 0) != 0 || ::lseek(fd, 0, SEEK_SET) < 0 ||
        !WriteAll(fd, opened->compressed_ ? kCompressedJournalMagic : kJournalMagic,
                  kJournalMagicBytes)) {
      return Errno("cannot start " + path);
    }
    opened->bytes_ = kJournalMagicBytes;
  }
  // The cut (or the new file) must be on disk before records follow it.
  if (::fdatasync(fd) != 0) return Errno("cannot sync " + path);
  *writer = std::move(opened);
  return core::Status::Ok();
}

JournalWriter::~JournalWriter() { ::close(fd_); }

core::Status JournalWriter::Append(const std::string& payload) {
  return AppendFramed(FrameRecord(payload), 1);
}

std::string JournalWriter::Blocks(const std::string& framed) {
  std::string blocks;
  for (size_t start = 0; start < framed.size();) {
    size_t end = start;
    do {  // Whole records, at least one.
      end += kRecordHeaderBytes + GetUint32(&framed[end]);
    } while (end < framed.size() && end - start < kBlockTargetBytes);
    blocks += FrameRecord(Compress(framed.substr(start, end - start), kJournalZstdLevel));
    start = end;
  }
  return blocks;
}

core::Status JournalWriter::AppendFramed(const std::string& records, uint64_t count) {
  if (!failed_.ok()) return failed_;
  const std::string blocks = compressed_ ? Blocks(records) : std::string();
  const std::string& framed = compressed_ ? blocks : records;
  if (!WriteAll(fd_, framed.data(), framed.size())) {
    failed_ = Errno("cannot write the journal");
    // A partial record would be cut at the next start; later ones must not follow it.
    if (::ftruncate(fd_, static_cast<off_t>(bytes_)) == 0) {
      ::lseek(fd_, static_cast<off_t>(bytes_), SEEK_SET);
    }
    return failed_;
  }
  bytes_ += framed.size();
  records_ += count;
  return core::Status::Ok();
}

core::Status JournalWriter::Sync() {
  if (!failed_.ok()) return failed_;
  // After a failed fdatasync the kernel may have dropped the pages: retrying proves nothing.
  if (::fdatasync(fd_) != 0) failed_ = Errno("cannot sync the journal");
  return failed_;
}

core::Status WriteFileAtomically(const std::string& path, const std::string& contents,
                                 const std::function<void()>& midway) {
  const std::string temporary = path + ".tmp";
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Errno("cannot create " + temporary);
  const size_t half = contents.size() / 2;
  bool written = WriteAll(fd, contents.data(), half);
  if (written && midway) midway();
  written =
      written && WriteAll(fd, contents.data() + half, contents.size() - half) && ::fsync(fd) == 0;
  const int saved = errno;
  ::close(fd);
  errno = saved;
  if (!written) return Errno("cannot write " + temporary);
  if (::rename(temporary.c_str(), path.c_str()) != 0) return Errno("cannot rename " + temporary);
  const int folder = ::open(Folder(path).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (folder < 0) return Errno("cannot open the folder of " + path);
  const bool synced = ::fsync(folder) == 0;
  ::close(folder);
  if (!synced) return Errno("cannot sync the folder of " + path);
  return core::Status::Ok();
}

core::Status ReadWholeFile(const std::string& path, std::string* contents) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return core::Status::NotFound("cannot read " + path);
  contents->assign((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return core::Status::Ok();
}

}  // namespace rsp::server
