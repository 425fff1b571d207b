#include "server/storage/journal_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <vector>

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

  void Write(const std::vector<std::string>& payloads) {
    std::unique_ptr<JournalWriter> writer;
    ASSERT_TRUE(JournalWriter::Open(path_, 0, &writer).ok());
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
  EXPECT_NE(status.message().find("RSPJRNL1"), std::string::npos);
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
