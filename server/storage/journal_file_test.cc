#include "server/storage/journal_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <vector>

#include "server/storage/compression.h"

namespace rsp::server {
namespace {

class JournalFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    folder_ = std::filesystem::temp_directory_path() /
              ("rsp_journal_test_" + std::to_string(::getpid()) + "_" +
               ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(folder_);
    std::filesystem::create_directories(folder_);
    path_ = (folder_ / "journal.log").string();
  }
  void TearDown() override { std::filesystem::remove_all(folder_); }

  void Write(const std::vector<std::string>& payloads,
             JournalFormat format = JournalFormat::kPlain) {
    std::unique_ptr<JournalWriter> writer;
    ASSERT_TRUE(JournalWriter::Open(path_, 0, &writer, format).ok());
    for (const auto& payload : payloads) ASSERT_TRUE(writer->Append(payload).ok());
    ASSERT_TRUE(writer->Sync().ok());
  }

  std::vector<std::string> Read(JournalScan* scan) {
    std::vector<std::string> payloads;
    const core::Status status = ScanJournal(
        path_,
        [&](uint64_t index, const std::string& payload) {
          EXPECT_EQ(index, payloads.size());
          payloads.push_back(payload);
          return core::Status::Ok();
        },
        scan);
    EXPECT_TRUE(status.ok()) << status.message();
    return payloads;
  }

  std::filesystem::path folder_;
  std::string path_;
};

TEST_F(JournalFileTest, RecordsComeBackInOrder) {
  const std::vector<std::string> payloads = {"a", "", std::string(100000, 'x'), "last"};
  Write(payloads);
  JournalScan scan;
  EXPECT_EQ(Read(&scan), payloads);
  EXPECT_EQ(scan.records, 4u);
  EXPECT_TRUE(scan.damage.empty());
  EXPECT_EQ(scan.valid_bytes, scan.file_bytes);
}

TEST_F(JournalFileTest, MaskedCrcIsCrc32cOfTheStandardCheckValue) {
  // CRC-32C("123456789") = 0xE3069283 (RFC 3720 check value), masked as LevelDB does.
  const uint32_t crc = 0xE3069283u;
  EXPECT_EQ(MaskedCrc32c("123456789", 9), ((crc >> 15) | (crc << 17)) + 0xa282ead8u);
}

TEST_F(JournalFileTest, TornTailIsCutAtTheLastGoodRecordAndAppendsFollowIt) {
  Write({"one", "two", "three"});
  const auto full = std::filesystem::file_size(path_);
  std::filesystem::resize_file(path_, full - 2);  // The last record loses two bytes.
  JournalScan scan;
  EXPECT_EQ(Read(&scan), (std::vector<std::string>{"one", "two"}));
  EXPECT_NE(scan.damage.find("record 2"), std::string::npos) << scan.damage;
  EXPECT_NE(scan.damage.find("announced"), std::string::npos) << scan.damage;
  EXPECT_EQ(scan.intact_after, 0u);  // Nothing good after it: a torn tail.

  std::unique_ptr<JournalWriter> writer;
  ASSERT_TRUE(JournalWriter::Open(path_, scan.valid_bytes, &writer).ok());
  ASSERT_TRUE(writer->Append("four").ok());
  writer.reset();
  EXPECT_EQ(Read(&scan), (std::vector<std::string>{"one", "two", "four"}));
  EXPECT_TRUE(scan.damage.empty());
}

TEST_F(JournalFileTest, FlippedPayloadByteFailsTheCrc) {
  Write({"first", "second", "third"});
  {
    std::fstream file(path_, std::ios::in | std::ios::out | std::ios::binary);
    // The magic (8), record 0 (8 + 5), record 1's header (8): its first payload byte.
    file.seekp(8 + 13 + 8);
    file.put('S');
  }
  JournalScan scan;
  EXPECT_EQ(Read(&scan), (std::vector<std::string>{"first"}));
  EXPECT_NE(scan.damage.find("CRC32C"), std::string::npos) << scan.damage;
  EXPECT_EQ(scan.valid_bytes, 8u + 13u);
  EXPECT_EQ(scan.intact_after, 8u + 13u + 14u);  // "third" is whole: corruption, not a tail.
}

TEST_F(JournalFileTest, AbsurdLengthIsDamageNotAnAllocation) {
  Write({"ok"});
  {
    std::ofstream file(path_, std::ios::app | std::ios::binary);
    file.write("\xff\xff\xff\xff\0\0\0\0", 8);
  }
  JournalScan scan;
  EXPECT_EQ(Read(&scan), (std::vector<std::string>{"ok"}));
  EXPECT_NE(scan.damage.find("length"), std::string::npos) << scan.damage;
}

TEST_F(JournalFileTest, AFileWithoutTheMagicIsRefusedNotCut) {
  {
    std::ofstream file(path_, std::ios::binary);
    file << "this is some other file";
  }
  JournalScan scan;
  const core::Status status = ScanJournal(
      path_, [](uint64_t, const std::string&) { return core::Status::Ok(); }, &scan);
  EXPECT_EQ(status.code(), core::StatusCode::kDataLoss);
  EXPECT_NE(status.message().find("RSPJRNL1 or RSPJRNL2"), std::string::npos);
}

// A compressed journal (RSPJRNL2): a commit's records go as one zstd block in one frame; they
// come back in order, a torn block is a torn tail, a damaged one is found by its CRC, and a
// plain journal reopened is appended plain.
TEST_F(JournalFileTest, CompressedBlocksComeBackInOrderAndTearOrBreakAsWholeFrames) {
  std::string commit;
  const std::vector<std::string> payloads = {"a", "", std::string(3u << 20, 'x'), "last"};
  for (const auto& payload : payloads) commit += FrameRecord(payload);
  {
    std::unique_ptr<JournalWriter> writer;
    ASSERT_TRUE(JournalWriter::Open(path_, 0, &writer, JournalFormat::kCompressed).ok());
    ASSERT_TRUE(writer->AppendFramed(commit, payloads.size()).ok());
    ASSERT_TRUE(writer->Append("alone").ok());
    EXPECT_EQ(writer->records(), 5u);
    EXPECT_LT(writer->bytes(), 10000u) << "3 MB of x, compressed";
  }
  std::vector<std::string> expected = payloads;
  expected.push_back("alone");
  JournalScan scan;
  EXPECT_EQ(Read(&scan), expected);
  EXPECT_EQ(scan.records, 5u);
  EXPECT_TRUE(scan.damage.empty()) << scan.damage;
  EXPECT_EQ(scan.valid_bytes, scan.file_bytes);

  // Torn: the last block loses a byte; it goes whole, and appending follows the one before.
  std::filesystem::resize_file(path_, scan.file_bytes - 1);
  expected.pop_back();
  EXPECT_EQ(Read(&scan), expected);
  EXPECT_NE(scan.damage.find("block of record 4"), std::string::npos) << scan.damage;
  EXPECT_EQ(scan.intact_after, 0u);
  {
    std::unique_ptr<JournalWriter> writer;
    ASSERT_TRUE(JournalWriter::Open(path_, scan.valid_bytes, &writer, JournalFormat::kPlain).ok());
    ASSERT_TRUE(writer->Append("again").ok());  // In the file's own format: compressed.
  }
  expected.push_back("again");
  EXPECT_EQ(Read(&scan), expected);
  EXPECT_TRUE(scan.damage.empty()) << scan.damage;

  // A byte of the first block flipped: nothing of it is handed on, and the good block after it
  // makes it corruption, not a tail.
  {
    std::fstream file(path_, std::ios::in | std::ios::out | std::ios::binary);
    file.seekp(8 + 8 + 2);
    file.put('\x5a');
  }
  EXPECT_TRUE(Read(&scan).empty());
  EXPECT_NE(scan.damage.find("CRC32C"), std::string::npos) << scan.damage;
  EXPECT_NE(scan.intact_after, 0u);

  // A plain journal is appended plain, whatever a new one would be.
  std::filesystem::remove(path_);
  Write({"plain"});
  {
    std::unique_ptr<JournalWriter> writer;
    ASSERT_TRUE(JournalWriter::Open(path_, std::filesystem::file_size(path_), &writer).ok());
    ASSERT_TRUE(writer->Append("still plain").ok());
  }
  EXPECT_EQ(Read(&scan), (std::vector<std::string>{"plain", "still plain"}));
  std::string contents;
  ASSERT_TRUE(ReadWholeFile(path_, &contents).ok());
  EXPECT_EQ(contents.substr(0, 8), "RSPJRNL1");
}

// A block whose CRC holds but whose contents are not records (a writer's bug, or an attack on
// the file) is damage with its reason, not a crash.
TEST_F(JournalFileTest, ABlockThatIsNotRecordsIsDamage) {
  {
    std::ofstream file(path_, std::ios::binary);
    file << "RSPJRNL2" << FrameRecord("not zstd at all")
         << FrameRecord(Compress(std::string("\x05\0\0\0\0\0\0\0ab", 10), 1));
  }
  JournalScan scan;
  EXPECT_TRUE(Read(&scan).empty());
  EXPECT_NE(scan.damage.find("zstd frame"), std::string::npos) << scan.damage;
  {
    std::ofstream file(path_, std::ios::binary);
    file << "RSPJRNL2" << FrameRecord(Compress(std::string("\x05\0\0\0\0\0\0\0ab", 10), 1));
  }
  EXPECT_TRUE(Read(&scan).empty());
  EXPECT_NE(scan.damage.find("inside it does not hold"), std::string::npos) << scan.damage;
}

TEST_F(JournalFileTest, AtomicWriteReplacesTheWholeFile) {
  const std::string path = (folder_ / "file.pb").string();
  ASSERT_TRUE(WriteFileAtomically(path, "first version").ok());
  ASSERT_TRUE(WriteFileAtomically(path, "second").ok());
  std::string contents;
  ASSERT_TRUE(ReadWholeFile(path, &contents).ok());
  EXPECT_EQ(contents, "second");
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
}

}  // namespace
}  // namespace rsp::server
