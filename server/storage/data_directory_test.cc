#include "server/storage/data_directory.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <future>
#include <thread>

#include "server/storage/compression.h"

namespace rsp::server {
namespace {

// Commits and waits for the answer.
core::Status CommitNow(InputJournal* journal) {
  std::promise<core::Status> result;
  journal->Commit([&](core::Status status) { result.set_value(std::move(status)); });
  return result.get_future().get();
}

class DataDirectoryTest : public ::testing::TestWithParam<FsyncPolicy> {
 protected:
  void SetUp() override {
    path_ = (std::filesystem::temp_directory_path() /
             ("rsp_data_dir_test_" + std::to_string(::getpid())))
                .string();
    std::filesystem::remove_all(path_);
  }
  void TearDown() override { std::filesystem::remove_all(path_); }

  DataDirectoryOptions Options() const {
    DataDirectoryOptions options;
    options.path = path_;
    options.fsync = GetParam();
    options.batch_interval = std::chrono::milliseconds(2);
    return options;
  }

  static std::string Description(const std::string& id) {
    ::rsp::storage::v1::StoredSession stored;
    stored.mutable_request()->set_session_id(id);
    stored.mutable_request()->mutable_initial_pose()->set_x(1.5);
    return stored.SerializeAsString();
  }

  static SensorInput Input(uint64_t sequence, const std::string& wire) {
    SensorInput input;
    input.stream_id = "robot";
    input.sequence = sequence;
    input.wire = wire;
    return input;
  }

  std::string path_;
};

TEST_P(DataDirectoryTest, StoredSessionsAndTheirInputsComeBackAfterReopening) {
  {
    std::shared_ptr<DataDirectory> directory;
    ASSERT_TRUE(DataDirectory::Open(Options(), &directory).ok());
    std::shared_ptr<InputJournal> journal;
    ASSERT_TRUE(directory->Open("b", Description("b"), &journal).ok());
    ASSERT_TRUE(journal->Append(Input(1, "first")).ok());
    SensorInput rejected = Input(2, "");
    rejected.rejected = core::Status::InvalidArgument("too big");
    ASSERT_TRUE(journal->Append(rejected).ok());
    ASSERT_TRUE(CommitNow(journal.get()).ok());
    ASSERT_TRUE(directory->Open("..", Description(".."), &journal).ok());  // Not a path.
    // An input without its message cannot be journaled (and so must not be applied).
    EXPECT_EQ(journal->Append(Input(1, "")).code(), core::StatusCode::kFailedPrecondition);
  }
  std::shared_ptr<DataDirectory> directory;
  ASSERT_TRUE(DataDirectory::Open(Options(), &directory).ok());
  std::vector<std::string> problems;
  auto stored = directory->List(&problems);
  EXPECT_TRUE(problems.empty());
  ASSERT_EQ(stored.size(), 2u);
  EXPECT_EQ(stored[0].id, "..");
  EXPECT_EQ(stored[1].id, "b");
  EXPECT_EQ(stored[1].stored.request().initial_pose().x(), 1.5);

  std::vector<SensorInput> replayed;
  const auto decode = [](const spb::JournalRecord& record, SensorInput* input) {
    input->stream_id = record.stream_id();
    input->sequence = record.sequence();
    input->wire = record.message();
    return core::Status::Ok();
  };
  const auto no_snapshot = [](const std::string&) {
    ADD_FAILURE() << "no snapshot was taken";
    return core::Status::Ok();
  };
  ASSERT_TRUE(
      stored[1]
          .journal
          ->Replay(decode, no_snapshot, [&](const SensorInput& in) { replayed.push_back(in); })
          .ok());
  ASSERT_EQ(replayed.size(), 2u);
  EXPECT_EQ(replayed[0].wire, "first");
  EXPECT_TRUE(replayed[0].rejected.ok());
  EXPECT_EQ(replayed[1].sequence, 2u);
  EXPECT_EQ(replayed[1].rejected.code(), core::StatusCode::kInvalidArgument);
  EXPECT_EQ(replayed[1].rejected.message(), "too big");
  // Appends go on after the replayed records.
  ASSERT_TRUE(stored[1].journal->Append(Input(3, "third")).ok());
  ASSERT_TRUE(CommitNow(stored[1].journal.get()).ok());

  directory->Remove("b");
  EXPECT_EQ(directory->List(&problems).size(), 1u);
}

TEST_P(DataDirectoryTest, ASecondServerOnTheSameFolderIsRefused) {
  std::shared_ptr<DataDirectory> first, second;
  ASSERT_TRUE(DataDirectory::Open(Options(), &first).ok());
  const core::Status status = DataDirectory::Open(Options(), &second);
  EXPECT_EQ(status.code(), core::StatusCode::kFailedPrecondition);
  EXPECT_NE(status.message().find("in use"), std::string::npos);
  first.reset();
  EXPECT_TRUE(DataDirectory::Open(Options(), &second).ok());
}

TEST_P(DataDirectoryTest, ACreationCutOffIsDroppedAndDamagedFoldersAreQuarantinedNotDeleted) {
  std::shared_ptr<DataDirectory> directory;
  ASSERT_TRUE(DataDirectory::Open(Options(), &directory).ok());
  std::shared_ptr<InputJournal> journal;
  ASSERT_TRUE(directory->Open("kept", Description("kept"), &journal).ok());
  ASSERT_TRUE(journal->Append(Input(1, "acknowledged")).ok());
  ASSERT_TRUE(CommitNow(journal.get()).ok());
  journal.reset();
  // "kept" loses its description: its record must survive; "half" has only an empty journal.
  std::filesystem::remove(path_ + "/sessions/s-kept/session.pb");
  std::filesystem::create_directories(path_ + "/sessions/s-half");
  { std::ofstream(path_ + "/sessions/s-half/journal-00000000000000000000.log") << "RSPJRNL1"; }
  std::filesystem::create_directories(path_ + "/sessions/s-odd");
  ASSERT_TRUE(WriteFileAtomically(path_ + "/sessions/s-odd/session.pb", "garbage").ok());
  std::vector<std::string> problems;
  EXPECT_TRUE(directory->List(&problems).empty());
  EXPECT_EQ(problems.size(), 3u);
  EXPECT_FALSE(std::filesystem::exists(path_ + "/sessions/s-half"));
  EXPECT_FALSE(std::filesystem::exists(path_ + "/sessions/s-kept"));
  EXPECT_TRUE(
      std::filesystem::exists(path_ + "/quarantine/s-kept/journal-00000000000000000000.log"));
  EXPECT_TRUE(std::filesystem::exists(path_ + "/quarantine/s-odd/session.pb"));

  const auto quarantined = directory->ListQuarantined();
  ASSERT_EQ(quarantined.size(), 2u);
  EXPECT_EQ(quarantined[0].session_id, "kept");
  EXPECT_NE(quarantined[0].reason.find("session.pb"), std::string::npos) << quarantined[0].reason;
  EXPECT_EQ(quarantined[1].session_id, "odd");

  // Its id is refused (the data is not overwritten) until an admin removes the folder.
  core::Status status = directory->Open("odd", Description("odd"), &journal);
  EXPECT_EQ(status.code(), core::StatusCode::kFailedPrecondition);
  EXPECT_NE(status.message().find("quarantine/s-odd"), std::string::npos) << status.message();
  std::filesystem::remove_all(path_ + "/quarantine/s-odd");
  EXPECT_TRUE(directory->Open("odd", Description("odd"), &journal).ok());
  EXPECT_EQ(directory->ListQuarantined().size(), 1u);

  // A folder this server did not write is never taken over by a creation.
  std::filesystem::create_directories(path_ + "/sessions/s-stranger");
  { std::ofstream(path_ + "/sessions/s-stranger/notes.txt") << "someone's"; }
  status = directory->Open("stranger", Description("stranger"), &journal);
  EXPECT_EQ(status.code(), core::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(std::filesystem::exists(path_ + "/quarantine/s-stranger/notes.txt"));
}

// One flipped byte in the middle of a journal is corruption, not a torn tail: the replay
// refuses, and the file is left exactly as it was (no cut, no rename).
TEST_P(DataDirectoryTest, AFlippedByteMidJournalRefusesTheReplayAndCutsNothing) {
  const std::string segment = path_ + "/sessions/s-a/journal-00000000000000000000.log";
  {
    std::shared_ptr<DataDirectory> directory;
    ASSERT_TRUE(DataDirectory::Open(Options(), &directory).ok());
    std::shared_ptr<InputJournal> journal;
    ASSERT_TRUE(directory->Open("a", Description("a"), &journal).ok());
    for (uint64_t k = 1; k <= 20; ++k) ASSERT_TRUE(journal->Append(Input(k, "message")).ok());
    ASSERT_TRUE(CommitNow(journal.get()).ok());
  }
  std::string before;
  ASSERT_TRUE(ReadWholeFile(segment, &before).ok());
  {
    std::fstream file(segment, std::ios::in | std::ios::out | std::ios::binary);
    file.seekp(static_cast<std::streamoff>(before.size() / 2));
    file.put(static_cast<char>(before[before.size() / 2] ^ 0x40));
  }
  ASSERT_TRUE(ReadWholeFile(segment, &before).ok());
  std::shared_ptr<DataDirectory> directory;
  ASSERT_TRUE(DataDirectory::Open(Options(), &directory).ok());
  std::vector<std::string> problems;
  auto stored = directory->List(&problems);
  ASSERT_EQ(stored.size(), 1u);
  int applied = 0;
  const core::Status status = stored[0].journal->Replay(
      [](const spb::JournalRecord&, SensorInput*) { return core::Status::Ok(); },
      [](const std::string&) { return core::Status::Ok(); },
      [&](const SensorInput&) { ++applied; });
  EXPECT_EQ(status.code(), core::StatusCode::kDataLoss);
  EXPECT_NE(status.message().find("good records follow"), std::string::npos) << status.message();
  EXPECT_LT(applied, 20);
  std::string after;
  ASSERT_TRUE(ReadWholeFile(segment, &after).ok());
  EXPECT_EQ(after, before);

  directory->Quarantine("a", status.message());
  EXPECT_TRUE(directory->List(&problems).empty());
  ASSERT_TRUE(
      ReadWholeFile(path_ + "/quarantine/s-a/journal-00000000000000000000.log", &after).ok());
  EXPECT_EQ(after, before);
}

// Snapshots every 3 records: a restart loads the newest that reads back and replays only what
// follows it; a damaged one falls back to the one before; old segments go.
TEST_P(DataDirectoryTest, RestartLoadsTheNewestGoodSnapshotAndReplaysOnlyTheRecordsAfterIt) {
  DataDirectoryOptions options = Options();
  options.snapshot_records = 3;
  const std::string folder = path_ + "/sessions/s-a";
  {
    std::shared_ptr<DataDirectory> directory;
    ASSERT_TRUE(DataDirectory::Open(options, &directory).ok());
    std::shared_ptr<InputJournal> journal;
    ASSERT_TRUE(directory->Open("a", Description("a"), &journal).ok());
    for (uint64_t k = 1; k <= 10; ++k) {
      ASSERT_TRUE(journal->Append(Input(k, "m" + std::to_string(k))).ok());
      ASSERT_TRUE(CommitNow(journal.get()).ok());
      // The session snapshots when asked: its "state" is here the records so far. Each is
      // waited for (a writer behind would write only the newest of several).
      if (journal->SnapshotDue(false)) {
        journal->Snapshot("after " + std::to_string(k));
        char name[40];
        std::snprintf(name, sizeof(name), "/snapshot-%020llu.pb",
                      static_cast<unsigned long long>(k));
        for (int wait = 0; wait < 5000 && !std::filesystem::exists(folder + name); ++wait) {
          std::this_thread::sleep_for(std::chrono::milliseconds(1));
        }
      }
    }
    EXPECT_TRUE(journal->SnapshotDue(/*closing=*/true));  // Record 10 is after the last one.
  }  // Closing the directory finishes the snapshot writes.
  const auto names = [&] {
    std::vector<std::string> found;
    for (const auto& entry : std::filesystem::directory_iterator(folder)) {
      found.push_back(entry.path().filename().string());
    }
    std::sort(found.begin(), found.end());
    return found;
  };
  // Snapshots after 3, 6 and 9: the newest two kept, and the segments from 6 on.
  EXPECT_EQ(names(), (std::vector<std::string>{"journal-00000000000000000006.log",
                                               "journal-00000000000000000009.log", "session.pb",
                                               "snapshot-00000000000000000006.pb",
                                               "snapshot-00000000000000000009.pb"}));

  const auto replay = [&](std::string* loaded, std::vector<uint64_t>* sequences) {
    std::shared_ptr<DataDirectory> directory;
    EXPECT_TRUE(DataDirectory::Open(options, &directory).ok());
    std::vector<std::string> problems;
    auto stored = directory->List(&problems);
    EXPECT_EQ(stored.size(), 1u);
    const core::Status status = stored[0].journal->Replay(
        [](const spb::JournalRecord& record, SensorInput* input) {
          input->sequence = record.sequence();
          return core::Status::Ok();
        },
        [&](const std::string& state) {
          if (state == "after 9" && loaded->empty()) {
            *loaded = "refused";
            return core::Status{core::StatusCode::kDataLoss, "refused by the test"};
          }
          *loaded = state;
          return core::Status::Ok();
        },
        [&](const SensorInput& input) { sequences->push_back(input.sequence); });
    EXPECT_TRUE(status.ok()) << status.message();
    return stored[0].journal;
  };
  std::string loaded = "first";  // Not empty: the newest snapshot is taken.
  std::vector<uint64_t> sequences;
  replay(&loaded, &sequences);
  EXPECT_EQ(loaded, "after 9");
  EXPECT_EQ(sequences, (std::vector<uint64_t>{10}));

  // The newest snapshot refused (as a damaged one is): the one before, and more replay.
  loaded.clear();
  sequences.clear();
  const auto journal = replay(&loaded, &sequences);
  EXPECT_EQ(loaded, "after 6");
  EXPECT_EQ(sequences, (std::vector<uint64_t>{7, 8, 9, 10}));
  ASSERT_EQ(journal->notes().size(), 1u);
  EXPECT_NE(journal->notes()[0].find("refused by the test"), std::string::npos);

  // A damaged snapshot file is found by its CRC.
  {
    std::fstream file(folder + "/snapshot-00000000000000000009.pb",
                      std::ios::in | std::ios::out | std::ios::binary);
    file.seekp(-1, std::ios::end);
    file.put('X');
  }
  loaded = "first";
  sequences.clear();
  const auto damaged = replay(&loaded, &sequences);
  EXPECT_EQ(loaded, "after 6");
  ASSERT_EQ(damaged->notes().size(), 1u);
  EXPECT_NE(damaged->notes()[0].find("CRC32C"), std::string::npos) << damaged->notes()[0];

  // A snapshot as the previous release wrote it (format 1: the state not compressed) loads; a
  // compressed one whose size does not match its frame is refused by name.
  const auto write_snapshot = [&](uint32_t format, const std::string& state, uint64_t bytes) {
    ::rsp::storage::v1::Snapshot snapshot;
    snapshot.set_format_version(format);
    snapshot.set_journal_records(9);
    snapshot.set_state(state);
    snapshot.set_state_bytes(bytes);
    ASSERT_TRUE(WriteFileAtomically(folder + "/snapshot-00000000000000000009.pb",
                                    "RSPSNAP1" + FrameRecord(snapshot.SerializeAsString()))
                    .ok());
  };
  write_snapshot(1, "after 9, format 1", 0);
  loaded = "first";
  sequences.clear();
  replay(&loaded, &sequences);
  EXPECT_EQ(loaded, "after 9, format 1");
  EXPECT_EQ(sequences, (std::vector<uint64_t>{10}));
  write_snapshot(2, Compress("after 9, format 2", 3), 18);  // It holds 17.
  loaded = "first";
  const auto short_frame = replay(&loaded, &sequences);
  EXPECT_EQ(loaded, "after 6");
  ASSERT_EQ(short_frame->notes().size(), 1u);
  EXPECT_NE(short_frame->notes()[0].find("zstd frame"), std::string::npos)
      << short_frame->notes()[0];
  write_snapshot(2, Compress("after 9, format 2", 3), 17);
  loaded = "first";
  replay(&loaded, &sequences);
  EXPECT_EQ(loaded, "after 9, format 2");
}

INSTANTIATE_TEST_SUITE_P(EveryPolicy, DataDirectoryTest,
                         ::testing::Values(FsyncPolicy::kAlways, FsyncPolicy::kBatch,
                                           FsyncPolicy::kNever),
                         [](const auto& info) { return FsyncPolicyName(info.param); });

}  // namespace
}  // namespace rsp::server
