// Maps as files through the real gRPC stack: ExportMap, CreateSessionFromMap in LOCALIZATION
// and CONTINUE mode, the errors, and a localization session that outlives its server.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "proto/map_file.h"
#include "tests/support/test_server.h"

namespace rsp::testing {
namespace {

namespace pb = ::rsp::v1;
using clients::SensorStreamer;
using testing::SimulatedMessages;
using testing::StreamAll;
using testing::TestServer;
using testing::WaitApplied;

constexpr double kSeconds = 60.0;  // A lap of Case Study One and a bit.

pb::CreateSessionRequest FromMapRequest(const std::string& id, pb::SessionMode mode) {
  pb::CreateSessionRequest request;
  request.set_session_id(id);
  request.set_mode(mode);
  proto::ToProto(core::DefaultPipelineOptions(core::CaseStudyOne()), request.mutable_config());
  const core::Pose2 start = core::CaseStudyOne().initial_pose;
  request.mutable_initial_pose()->set_x(start.x);
  request.mutable_initial_pose()->set_y(start.y);
  return request;
}

// The robot's true pose after the first kSeconds (the course does not depend on the noise).
core::Pose2 TruePoseAtTheEnd() {
  core::Simulator simulator(core::CaseStudyOne(), {}, 3);
  core::SimulationStep step, last;
  while (simulator.Next(&step) && step.time < kSeconds) last = step;
  return last.true_pose;
}

// One mapping session's map file, shared by the tests.
class MapE2eTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(server_.Create("mapper").ok());
    const auto messages = SimulatedMessages(kSeconds);
    StreamAll(&server_, "mapper", messages);
    mapped_ = WaitApplied(&server_, "mapper", messages.size());
    ASSERT_TRUE(server_.client()->ExportMap("mapper", &file_).ok());
  }

  TestServer server_;
  pb::MapResponse mapped_;
  std::string file_;
};

TEST_F(MapE2eTest, TheExportedFileHoldsTheSessionsConfirmedMapInChunks) {
  pb::SavedMap saved;
  ASSERT_TRUE(proto::DecodeMapFile(file_, &saved).ok());
  EXPECT_EQ(saved.format_version(), proto::kMapFormatVersion);
  EXPECT_EQ(saved.source_session_id(), "mapper");
  EXPECT_EQ(saved.applied_messages(), mapped_.applied_messages());
  int confirmed = 0;
  for (const auto& landmark : mapped_.landmarks()) {
    if (landmark.status() != pb::LANDMARK_CONFIRMED) continue;
    ASSERT_LT(confirmed, saved.landmarks_size());
    EXPECT_EQ(saved.landmarks(confirmed).SerializeAsString(), landmark.SerializeAsString());
    ++confirmed;
  }
  EXPECT_EQ(confirmed, saved.landmarks_size());
  EXPECT_GE(confirmed, 8);
  // Small chunks: many of them, in order, adding up to the same file.
  grpc::ClientContext context;
  pb::ExportMapRequest request;
  request.set_session_id("mapper");
  request.set_chunk_bytes(100);
  auto reader = server_.stub()->ExportMap(&context, request);
  std::string joined;
  pb::MapChunk chunk;
  int chunks = 0;
  while (reader->Read(&chunk)) {
    EXPECT_EQ(chunk.offset(), joined.size());
    EXPECT_EQ(chunk.total_bytes(), file_.size());
    joined += chunk.data();
    ++chunks;
  }
  ASSERT_TRUE(reader->Finish().ok());
  EXPECT_EQ(joined, file_);
  EXPECT_EQ(chunks, static_cast<int>((file_.size() + 99) / 100));
}

TEST_F(MapE2eTest, ALocalizationSessionTracksTheRobotOnTheMapAndLeavesItAsLoaded) {
  pb::Session session;
  ASSERT_TRUE(server_.client()
                  ->CreateSessionFromMap(FromMapRequest("loc", pb::SESSION_MODE_LOCALIZATION),
                                         file_, &session, 256)
                  .ok());
  EXPECT_EQ(session.mode(), pb::SESSION_MODE_LOCALIZATION);
  EXPECT_EQ(session.landmarks(), [&] {
    pb::SavedMap saved;
    EXPECT_TRUE(proto::DecodeMapFile(file_, &saved).ok());
    return saved.landmarks_size();
  }());
  const auto messages = SimulatedMessages(kSeconds, 5);  // Another run: other noise.
  StreamAll(&server_, "loc", messages);
  const pb::MapResponse map = WaitApplied(&server_, "loc", messages.size());
  const core::Pose2 truth = TruePoseAtTheEnd();
  EXPECT_LT(std::hypot(map.pose().pose().x() - truth.x, map.pose().pose().y() - truth.y), 0.1);
  pb::SavedMap saved;
  ASSERT_TRUE(proto::DecodeMapFile(file_, &saved).ok());
  ASSERT_EQ(map.landmarks_size(), saved.landmarks_size());  // None added, none tentative.
  for (int k = 0; k < map.landmarks_size(); ++k) {
    EXPECT_EQ(map.landmarks(k).x(), saved.landmarks(k).x());
    EXPECT_EQ(map.landmarks(k).y(), saved.landmarks(k).y());
  }
  const pb::StatsResponse stats = server_.Stats("loc");
  EXPECT_EQ(stats.localization().state(), pb::LOCALIZATION_LOCKED);
  EXPECT_EQ(stats.localization().lost_locks(), 0u) << stats.localization().last_event();
  EXPECT_GT(stats.matched_observations(), stats.observations() / 2);
}

TEST_F(MapE2eTest, AContinuedMapKeepsItsLandmarksAndGrowsWithoutDoubles) {
  pb::Session session;
  ASSERT_TRUE(
      server_.client()
          ->CreateSessionFromMap(FromMapRequest("more", pb::SESSION_MODE_CONTINUE), file_, &session)
          .ok());
  EXPECT_EQ(session.mode(), pb::SESSION_MODE_CONTINUE);
  const pb::MapResponse start = WaitApplied(&server_, "more", 0);
  int saved_confirmed = 0;
  for (const auto& landmark : mapped_.landmarks()) {
    saved_confirmed += landmark.status() == pb::LANDMARK_CONFIRMED;
  }
  ASSERT_EQ(start.landmarks_size(), saved_confirmed);
  const auto messages = SimulatedMessages(kSeconds, 5);
  StreamAll(&server_, "more", messages);
  const pb::MapResponse map = WaitApplied(&server_, "more", messages.size());
  int confirmed = 0;
  for (const auto& landmark : map.landmarks()) {
    confirmed += landmark.status() == pb::LANDMARK_CONFIRMED;
  }
  // The same posts, seen again: nothing doubled (Case Study One has 10 posts).
  EXPECT_GE(confirmed, saved_confirmed);
  EXPECT_LE(confirmed, 10);
  const core::Pose2 truth = TruePoseAtTheEnd();
  EXPECT_LT(std::hypot(map.pose().pose().x() - truth.x, map.pose().pose().y() - truth.y), 0.1);
}

TEST_F(MapE2eTest, BadMapsAndModesAreRefusedWithPreciseStatusesAndLeaveNoSession) {
  const auto create = [&](const pb::CreateSessionRequest& request, const std::string& file) {
    pb::Session session;
    return server_.client()->CreateSessionFromMap(request, file, &session, 64);
  };
  std::string damaged = file_;
  damaged[damaged.size() / 2] ^= 0x01;
  grpc::Status status = create(FromMapRequest("x", pb::SESSION_MODE_LOCALIZATION), damaged);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DATA_LOSS) << status.error_message();
  EXPECT_NE(status.error_message().find("CRC32C"), std::string::npos);
  status = create(FromMapRequest("x", pb::SESSION_MODE_LOCALIZATION), file_.substr(0, 40));
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DATA_LOSS) << status.error_message();
  status = create(FromMapRequest("x", pb::SESSION_MODE_MAPPING), file_);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  pb::CreateSessionRequest relocalize = FromMapRequest("x", pb::SESSION_MODE_CONTINUE);
  relocalize.set_relocalize(true);
  status = create(relocalize, file_);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  {  // Chunks that do not follow each other.
    grpc::ClientContext context;
    pb::Session session;
    auto writer = server_.stub()->CreateSessionFromMap(&context, &session);
    pb::CreateFromMapMessage message;
    *message.mutable_request() = FromMapRequest("x", pb::SESSION_MODE_LOCALIZATION);
    writer->Write(message);
    message.mutable_chunk()->set_offset(10);
    message.mutable_chunk()->set_total_bytes(file_.size());
    message.mutable_chunk()->set_data(file_.substr(10, 20));
    writer->Write(message);
    writer->WritesDone();
    status = writer->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
    EXPECT_NE(status.error_message().find("does not follow"), std::string::npos);
  }
  {  // Chunks before the request.
    grpc::ClientContext context;
    pb::Session session;
    auto writer = server_.stub()->CreateSessionFromMap(&context, &session);
    pb::CreateFromMapMessage message;
    message.mutable_chunk()->set_data(file_.substr(0, 10));
    writer->Write(message);
    writer->WritesDone();
    EXPECT_EQ(writer->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  }
  {  // A map mode through CreateSession.
    grpc::ClientContext context;
    pb::Session session;
    status = server_.stub()->CreateSession(
        &context, FromMapRequest("x", pb::SESSION_MODE_LOCALIZATION), &session);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(status.error_message().find("CreateSessionFromMap"), std::string::npos);
  }
  std::string file;
  EXPECT_EQ(server_.client()->ExportMap("nobody", &file).error_code(), grpc::StatusCode::NOT_FOUND);
  pb::Session session;
  EXPECT_EQ(server_.client()->GetSession("x", &session).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(MapE2eTest, ARelocalizingSessionOutlivesItsServerAndEndsAsAnUninterruptedRun) {
  pb::CreateSessionRequest request = FromMapRequest("loc", pb::SESSION_MODE_LOCALIZATION);
  request.set_relocalize(true);
  const auto messages = SimulatedMessages(kSeconds, 5);
  pb::Session session;
  ASSERT_TRUE(server_.client()->CreateSessionFromMap(request, file_, &session).ok());
  StreamAll(&server_, "loc", messages);
  const pb::MapResponse reference = WaitApplied(&server_, "loc", messages.size());
  const pb::StatsResponse reference_stats = server_.Stats("loc");

  char pattern[] = "/tmp/rsp_map_e2e.XXXXXX";
  const std::string dir = mkdtemp(pattern);
  server::ServerOptions options;
  options.data_dir = dir;
  options.snapshot_records = 500;
  const size_t half = messages.size() / 2;
  {
    TestServer first(options);
    ASSERT_TRUE(first.client()->CreateSessionFromMap(request, file_, &session).ok());
    SensorStreamer streamer(first.channel(), {"loc", "robot"});
    for (size_t k = 0; k < half; ++k) ASSERT_TRUE(streamer.Send(messages[k]).ok());
    ASSERT_TRUE(streamer.Finish().ok());
  }
  TestServer second(options);
  EXPECT_EQ(second.server()->restored().sessions, 1);
  EXPECT_TRUE(second.server()->restored().problems.empty());
  ASSERT_TRUE(second.client()->GetSession("loc", &session).ok());
  EXPECT_EQ(session.mode(), pb::SESSION_MODE_LOCALIZATION);
  EXPECT_TRUE(session.relocalize());
  SensorStreamer streamer(second.channel(), {"loc", "robot"});
  for (size_t k = half; k < messages.size(); ++k) ASSERT_TRUE(streamer.Send(messages[k]).ok());
  ASSERT_TRUE(streamer.Finish().ok());
  const pb::MapResponse map = WaitApplied(&second, "loc", messages.size());
  EXPECT_EQ(map.SerializeAsString(), reference.SerializeAsString());
  EXPECT_EQ(second.Stats("loc").localization().SerializeAsString(),
            reference_stats.localization().SerializeAsString());
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace rsp::testing
