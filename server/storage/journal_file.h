#ifndef RSP_SERVER_STORAGE_JOURNAL_FILE_H_
#define RSP_SERVER_STORAGE_JOURNAL_FILE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "common/framing.h"
#include "core/common/status.h"

// The journal's file format (proto/rsp/storage/v1/storage.proto says it byte for byte): the
// magic, then records framed by their length and a masked CRC32C; in a compressed journal
// (RSPJRNL2) each such frame holds a zstd block of records framed the same way.
namespace rsp::server {

inline constexpr char kJournalMagic[] = "RSPJRNL1";  // The first 8 bytes of a journal.
// Since 2026-12-25: each frame is a block, one zstd frame of framed records (a commit's).
inline constexpr char kCompressedJournalMagic[] = "RSPJRNL2";
inline constexpr size_t kJournalMagicBytes = 8;
inline constexpr uint32_t kMaxRecordBytes = 64u << 20;  // Longer: the length is damage.
inline constexpr size_t kBlockTargetBytes = 1u << 20;   // A block closes past it (records whole).

enum class JournalFormat { kPlain, kCompressed };  // RSPJRNL1, RSPJRNL2.

// The records' frame (common/framing.h), shared with the map files.
using common::FrameInPlace;
using common::FrameRecord;
using common::GetUint32;
using common::kRecordHeaderBytes;
using common::MaskedCrc32c;
using common::PutUint32;

// What reading a journal found.
struct JournalScan {
  uint64_t records = 0;      // Good records, in order.
  uint64_t valid_bytes = 0;  // The file up to the end of the last good record.
  uint64_t file_bytes = 0;
  std::string damage;  // Empty when the file ends after its last record; else what is wrong.
  // Where a good record starts after the damage, 0 when none does. A torn tail (this server's
  // own unfinished write) has none; damage with good records after it is corruption.
  uint64_t intact_after = 0;
};

// Reads a journal, calling `record` with each good payload in order (its 0-based index too)
// until the file ends or a record does not hold. `record` may stop the scan with an error,
// which is returned. A missing file is NOT_FOUND.
core::Status ScanJournal(const std::string& path,
                         const std::function<core::Status(uint64_t, const std::string&)>& record,
                         JournalScan* scan);

// An open journal being appended to. Not thread-safe: one writer.
class JournalWriter {
 public:
  // Opens `path` for appending after its first `valid_bytes` (anything later is cut off); a
  // new file gets the magic of `format`, an existing one is appended in its own.
  static core::Status Open(const std::string& path, uint64_t valid_bytes,
                           std::unique_ptr<JournalWriter>* writer,
                           JournalFormat format = JournalFormat::kCompressed);
  ~JournalWriter();

  JournalWriter(const JournalWriter&) = delete;
  JournalWriter& operator=(const JournalWriter&) = delete;

  // Writes one record with one write(2): in the kernel when it returns.
  core::Status Append(const std::string& payload);
  // Records framed by FrameInPlace, `count` of them back to back, with one write(2).
  core::Status AppendFramed(const std::string& framed, uint64_t count);
  core::Status Sync();  // fdatasync(2).

  uint64_t bytes() const { return bytes_; }
  uint64_t records() const { return records_; }

 private:
  JournalWriter(int fd, uint64_t bytes) : fd_(fd), bytes_(bytes) {}
  // `framed` records as blocks of about kBlockTargetBytes, each compressed and framed.
  static std::string Blocks(const std::string& framed);

  int fd_;
  bool compressed_ = true;
  uint64_t bytes_;
  uint64_t records_ = 0;  // Appended by this writer.
  core::Status failed_;   // After a failed write or sync nothing more is written.
};

// Writes a whole file so that it is either there complete or not at all: a temporary file,
// fsync, rename, fsync of the folder. `midway` (fault injection) runs when half is written.
core::Status WriteFileAtomically(const std::string& path, const std::string& contents,
                                 const std::function<void()>& midway = nullptr);
core::Status ReadWholeFile(const std::string& path, std::string* contents);

// The status of a failed system call (errno): RESOURCE_EXHAUSTED "disk full: WHAT: ..." when the
// file system is full (space may return), UNAVAILABLE otherwise.
core::Status Errno(const std::string& what);

}  // namespace rsp::server

#endif  // RSP_SERVER_STORAGE_JOURNAL_FILE_H_
