// Batched sensor messages (SensorMessage.batch) through the real gRPC stack: a batch is its
// inputs one by one, for the estimate, the acks, a re-send and a rejection.
#include <gtest/gtest.h>

#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "clients/lib/rsp_client.h"
#include "proto/conversion.h"
#include "tests/support/test_server.h"

namespace rsp::testing {
namespace {

namespace pb = ::rsp::v1;
using clients::SensorStreamer;

struct RawStreamResult {
  uint64_t applied = 0;
  std::map<uint64_t, pb::Rejection> rejections;
  grpc::Status status;
};

// Writes `messages` as they are (their sequences set by the caller) on one stream.
RawStreamResult WriteRaw(TestServer* server, const std::string& id,
                         const std::vector<pb::SensorMessage>& messages) {
  grpc::ClientContext context;
  auto stream = server->stub()->StreamSensors(&context);
  pb::SensorMessage open;
  open.mutable_open()->set_session_id(id);
  open.mutable_open()->set_stream_id("robot");
  RawStreamResult result;
  bool written = stream->Write(open);
  for (const auto& message : messages) written = written && stream->Write(message);
  stream->WritesDone();
  pb::StreamAck ack;
  while (stream->Read(&ack)) {
    result.applied = ack.applied_sequence();
    for (const auto& rejection : ack.rejections())
      result.rejections[rejection.sequence()] = rejection;
  }
  result.status = stream->Finish();
  return result;
}

// messages[first, last) as one batch numbered from first + 1.
pb::SensorMessage Batch(const std::vector<pb::SensorMessage>& messages, size_t first, size_t last) {
  pb::SensorMessage batch;
  batch.set_sequence(first + 1);
  for (size_t k = first; k < last; ++k) *batch.mutable_batch()->add_inputs() = messages[k];
  return batch;
}

pb::SensorMessage Alone(const std::vector<pb::SensorMessage>& messages, size_t k) {
  pb::SensorMessage message = messages[k];
  message.set_sequence(k + 1);
  return message;
}

// The streamer's batches (the default) and its inputs one by one give the same session, bit
// for bit, with every input counted as applied.
TEST(BatchE2eTest, ABatchedStreamIsItsInputsOneByOne) {
  TestServer server;
  ASSERT_TRUE(server.Create("alone").ok());
  ASSERT_TRUE(server.Create("batched").ok());
  const auto messages = SimulatedMessages(20.0);
  clients::StreamerOptions alone_options{"alone", "robot"};
  alone_options.batch_ms = std::chrono::milliseconds(0);
  SensorStreamer alone(server.channel(), alone_options);
  SensorStreamer batched(server.channel(), {"batched", "robot"});
  for (const auto& message : messages) {
    ASSERT_TRUE(alone.Send(message).ok());
    ASSERT_TRUE(batched.Send(message).ok());
  }
  ASSERT_TRUE(alone.Finish().ok());
  ASSERT_TRUE(batched.Finish().ok());
  const pb::MapResponse one_by_one = WaitApplied(&server, "alone", messages.size());
  const pb::MapResponse in_batches = WaitApplied(&server, "batched", messages.size());
  EXPECT_EQ(in_batches.SerializeAsString(), one_by_one.SerializeAsString());
  EXPECT_EQ(server.Stats("batched").applied_messages(), messages.size());
  EXPECT_EQ(batched.acknowledged(), messages.size());
  // Case Study One's 20 s: 2,000 odometry samples and 200 scans in 200 messages or so.
  std::printf("%zu inputs: %llu messages alone, %llu batched\n", messages.size(),
              static_cast<unsigned long long>(alone.messages_sent()),
              static_cast<unsigned long long>(batched.messages_sent()));
  EXPECT_EQ(alone.messages_sent(), messages.size());
  EXPECT_LT(batched.messages_sent() * 8, messages.size());
}

// A batch re-sent from inside (an ack that ended in it), and inputs of a batch re-sent alone:
// the inputs already applied are duplicates, the rest applied once, the session the same as one
// clean stream's.
TEST(BatchE2eTest, ABatchResentFromInsideAppliesEachInputOnce) {
  TestServer server;
  ASSERT_TRUE(server.Create("clean").ok());
  ASSERT_TRUE(server.Create("resent").ok());
  const auto messages = SimulatedMessages(5.0);
  ASSERT_GT(messages.size(), 200u);
  StreamAll(&server, "clean", messages);
  std::vector<pb::SensorMessage> stream = {Batch(messages, 0, 40)};
  for (size_t k = 29; k < 45; ++k) stream.push_back(Alone(messages, k));  // 30-40 again.
  stream.push_back(Batch(messages, 43, 120));                             // 44-45 again.
  stream.push_back(Batch(messages, 100, 200));                            // 101-120 again.
  for (size_t k = 200; k < messages.size(); ++k) stream.push_back(Alone(messages, k));
  const RawStreamResult result = WriteRaw(&server, "resent", stream);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  EXPECT_EQ(result.applied, messages.size());
  EXPECT_TRUE(result.rejections.empty());
  const pb::MapResponse clean = WaitApplied(&server, "clean", messages.size());
  const pb::MapResponse resent = WaitApplied(&server, "resent", messages.size());
  EXPECT_EQ(resent.SerializeAsString(), clean.SerializeAsString());
  const pb::StatsResponse stats = server.Stats("resent");
  EXPECT_EQ(stats.applied_messages(), messages.size());
  EXPECT_EQ(stats.duplicate_messages(), 11u + 2u + 20u);
}

// A batch's wrong input is rejected alone, at its own sequence, and the inputs around it are
// applied; a batch past kMaxBatchInputs ends its stream with INVALID_ARGUMENT saying so, none
// of it applied.
TEST(BatchE2eTest, ABatchsBadInputIsRejectedAloneAndAnOversizedBatchEndsTheStream) {
  TestServer server;
  ASSERT_TRUE(server.Create("s").ok());
  const auto messages = SimulatedMessages(2.0);
  pb::SensorMessage batch = Batch(messages, 0, 10);
  batch.mutable_batch()->mutable_inputs(3)->set_sequence(77);  // Its own: refused.
  pb::SensorMessage join;
  join.set_time(messages[4].time());
  join.mutable_join_team()->set_unknown_start(true);
  *batch.mutable_batch()->mutable_inputs(4) = join;  // Joins go alone.
  const RawStreamResult first = WriteRaw(&server, "s", {batch});
  ASSERT_TRUE(first.status.ok()) << first.status.error_message();
  EXPECT_EQ(first.applied, 10u);
  ASSERT_EQ(first.rejections.size(), 2u);
  EXPECT_NE(first.rejections.at(4).message().find("sets its own sequence"), std::string::npos);
  EXPECT_NE(first.rejections.at(5).message().find("joins a team by a message of its own"),
            std::string::npos);
  pb::SensorMessage oversized;
  oversized.set_sequence(11);
  for (int k = 0; k <= proto::kMaxBatchInputs; ++k) {
    *oversized.mutable_batch()->add_inputs() = messages[10 + static_cast<size_t>(k) % 5];
  }
  const RawStreamResult second = WriteRaw(&server, "s", {oversized});
  EXPECT_EQ(second.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(second.status.error_message().find("a batch holds 1 to 256 inputs, got 257"),
            std::string::npos)
      << second.status.error_message();
  const pb::StatsResponse stats = server.Stats("s");
  EXPECT_EQ(stats.applied_messages(), 8u);
  EXPECT_EQ(stats.rejected_messages(), 2u);
}

}  // namespace
}  // namespace rsp::testing
