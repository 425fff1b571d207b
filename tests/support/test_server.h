#ifndef RSP_TESTS_SUPPORT_TEST_SERVER_H_
#define RSP_TESTS_SUPPORT_TEST_SERVER_H_

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "clients/lib/rsp_client.h"
#include "core/eval/experiment.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "server/rsp_server.h"
#include "tests/support/test_deadlines.h"

// An in-process rsp-server on loopback for end-to-end tests, and Case Study One's robot.
namespace rsp::testing {

namespace pb = ::rsp::v1;
using clients::SensorStreamer;

class TestServer {
 public:
  // On `port` when given (a restart on the same address), else on any free one.
  explicit TestServer(server::ServerOptions options = {}, int port = 0) {
    options.listen = "127.0.0.1:" + std::to_string(port);
    const core::Status status = server::RspServer::Start(options, &server_);
    EXPECT_TRUE(status.ok()) << status.message();
    address_ = "127.0.0.1:" + std::to_string(server_->port());
    channel_ = clients::MakeChannel(address_, 64 << 20);
    stub_ = pb::SlamService::NewStub(channel_);
    client_ = std::make_unique<clients::SlamClient>(channel_);
  }

  const std::string& address() const { return address_; }
  std::shared_ptr<grpc::Channel> channel() const { return channel_; }
  pb::SlamService::Stub* stub() { return stub_.get(); }
  server::RspServer* server() { return server_.get(); }

  grpc::Status Create(
      const std::string& id, pb::Session* session = nullptr,
      const core::PipelineOptions& options = core::DefaultPipelineOptions(core::CaseStudyOne())) {
    pb::CreateSessionRequest request;
    request.set_session_id(id);
    proto::ToProto(options, request.mutable_config());
    const core::Pose2 start = core::CaseStudyOne().initial_pose;
    request.mutable_initial_pose()->set_x(start.x);
    request.mutable_initial_pose()->set_y(start.y);
    grpc::ClientContext context;
    pb::Session response;
    return stub_->CreateSession(&context, request, session ? session : &response);
  }

  pb::MapResponse Map(const std::string& id, grpc::Status* status = nullptr) {
    pb::MapResponse response;
    const grpc::Status result = client_->GetMap(id, &response);
    if (status) *status = result;
    return response;
  }

  pb::StatsResponse Stats(const std::string& id) {
    pb::StatsResponse response;
    EXPECT_TRUE(client_->GetStats(id, &response).ok());
    return response;
  }

  grpc::Status Delete(const std::string& id) { return client_->DeleteSession(id); }
  clients::SlamClient* client() { return client_.get(); }

 private:
  std::unique_ptr<server::RspServer> server_;
  std::string address_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::SlamService::Stub> stub_;
  std::unique_ptr<clients::SlamClient> client_;
};

// The first `seconds` of Case Study One as sensor messages, in the order a robot sends them.
inline std::vector<pb::SensorMessage> SimulatedMessages(double seconds, uint64_t seed = 3) {
  core::Simulator simulator(core::CaseStudyOne(), {}, seed);
  core::SimulationStep step;
  std::vector<pb::SensorMessage> messages;
  while (simulator.Next(&step) && step.time < seconds) {
    if (step.scan) messages.push_back(proto::ToProto(0, *step.scan));
    messages.push_back(proto::ToProto(0, step.odometry));
  }
  return messages;
}

inline void StreamAll(TestServer* server, const std::string& id,
                      const std::vector<pb::SensorMessage>& messages,
                      const std::string& stream_id = "robot") {
  SensorStreamer streamer(server->channel(), {id, stream_id});
  for (const auto& message : messages) ASSERT_TRUE(streamer.Send(message).ok());
  ASSERT_TRUE(streamer.Finish().ok());
}

// Waits until the session has published the effect of `applied` messages.
inline pb::MapResponse WaitApplied(TestServer* server, const std::string& id, uint64_t applied) {
  pb::MapResponse map;
  if (WaitFor(
          [&] {
            map = server->Map(id);
            return map.applied_messages() >= applied;
          },
          std::chrono::seconds(10))) {
    return map;
  }
  ADD_FAILURE() << "session " << id << " never applied " << applied << " messages";
  return {};
}

}  // namespace rsp::testing

#endif  // RSP_TESTS_SUPPORT_TEST_SERVER_H_
