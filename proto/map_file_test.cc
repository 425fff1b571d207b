#include "proto/map_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>

#include "common/framing.h"

namespace rsp::proto {
namespace {

pb::SavedMap TwoLandmarks() {
  pb::SavedMap map;
  map.set_format_version(kMapFormatVersion);
  map.set_source_session_id("s");
  for (int k = 1; k <= 2; ++k) {
    pb::Landmark* landmark = map.add_landmarks();
    landmark->set_id(k);
    landmark->set_x(k);
    landmark->set_y(-k);
    for (double c : {0.01, 0.0, 0.0, 0.02}) landmark->add_covariance(c);
    landmark->set_sightings(5);
  }
  return map;
}

TEST(MapFileTest, AFileReadsBackAsWritten) {
  const std::string path = testing::TempDir() + "/map_file_test." + std::to_string(getpid());
  ASSERT_TRUE(WriteMapFile(path, TwoLandmarks()).ok());
  pb::SavedMap read;
  ASSERT_TRUE(ReadMapFile(path, &read).ok());
  EXPECT_EQ(read.SerializeAsString(), TwoLandmarks().SerializeAsString());
  core::StartingMap start;
  ASSERT_TRUE(ToStartingMap(read, core::MapMode::kContinue, false, &start).ok());
  ASSERT_EQ(start.landmarks.size(), 2u);
  EXPECT_EQ(start.landmarks[1].id, 2);
  EXPECT_EQ(start.landmarks[1].covariance(1, 1), 0.02);
  std::remove(path.c_str());
}

TEST(MapFileTest, EveryDamageIsRefusedNamingWhatIsWrong) {
  const std::string good = EncodeMapFile(TwoLandmarks());
  pb::SavedMap map;
  ASSERT_TRUE(DecodeMapFile(good, &map).ok());
  std::string bad = good;
  bad[0] = 'X';
  EXPECT_NE(DecodeMapFile(bad, &map).message().find("not a map file"), std::string::npos);
  EXPECT_NE(DecodeMapFile(good.substr(0, good.size() - 1), &map).message().find("truncated"),
            std::string::npos);
  // Every single flipped bit of the payload is caught by the CRC.
  for (size_t at = kMapMagicBytes + common::kRecordHeaderBytes; at < good.size(); ++at) {
    bad = good;
    bad[at] ^= 0x10;
    const core::Status status = DecodeMapFile(bad, &map);
    EXPECT_EQ(status.code(), core::StatusCode::kDataLoss) << at;
  }
  pb::SavedMap newer = TwoLandmarks();
  newer.set_format_version(kMapFormatVersion + 1);
  EXPECT_EQ(DecodeMapFile(EncodeMapFile(newer), &map).code(),
            core::StatusCode::kFailedPrecondition);
  EXPECT_EQ(ReadMapFile("/nonexistent/map", &map).code(), core::StatusCode::kNotFound);
}

TEST(MapFileTest, ABadLandmarkIsRefusedByName) {
  pb::SavedMap map = TwoLandmarks();
  map.mutable_landmarks(1)->set_id(1);
  core::StartingMap start;
  core::Status status = ToStartingMap(map, core::MapMode::kLocalization, false, &start);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("unique"), std::string::npos);
  map = TwoLandmarks();
  map.mutable_landmarks(0)->clear_covariance();
  EXPECT_EQ(ToStartingMap(map, core::MapMode::kLocalization, false, &start).code(),
            core::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rsp::proto
