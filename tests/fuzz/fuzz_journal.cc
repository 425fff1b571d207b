// Journal segments as a restarting server reads them: the bytes as a whole file, plain
// (RSPJRNL1) or compressed (RSPJRNL2, each frame a zstd block of records). Whatever they
// hold, the scan ends with the good records before the damage and says where it is.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

#include "server/storage/journal_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace rsp::server;
  static const std::string path = "/tmp/rsp_fuzz_journal." + std::to_string(::getpid());
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  // The input as it is, and its tail behind each magic (most inputs lack one).
  for (const std::string& contents :
       {bytes, kJournalMagic + bytes, kCompressedJournalMagic + bytes}) {
    if (std::FILE* file = std::fopen(path.c_str(), "wb")) {
      std::fwrite(contents.data(), 1, contents.size(), file);
      std::fclose(file);
    }
    JournalScan scan;
    uint64_t records = 0;
    const rsp::core::Status status = ScanJournal(
        path,
        [&](uint64_t index, const std::string&) {
          if (index != records++) __builtin_trap();  // Records are handed on in order.
          return rsp::core::Status::Ok();
        },
        &scan);
    if (status.ok() && (scan.records != records || scan.valid_bytes > scan.file_bytes)) {
      __builtin_trap();
    }
  }
  std::remove(path.c_str());
  return 0;
}
