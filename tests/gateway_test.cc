// Scale-out end to end: three rsp-server processes behind Debian's nginx as the gRPC gateway,
// configured by docker/gateway/render-config.sh, everything on loopback.
#include <gtest/gtest.h>
#include <signal.h>
#include <stdlib.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "clients/eval/remote_experiment.h"
#include "clients/lib/rsp_client.h"
#include "core/eval/experiment.h"
#include "core/sim/simulator.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "server/security/principals.h"
#include "tests/support/child_process.h"

namespace rsp::testing {
namespace {

namespace pb = ::rsp::v1;
using testing::ChildProcess;

constexpr char kNginx[] = "/usr/sbin/nginx";
constexpr int kSessions = 30;

std::string SessionName(int k) {
  char name[16];
  std::snprintf(name, sizeof(name), "robot-%02d", k);
  return name;
}

// One rsp-server process on a port it chose.
struct Replica {
  ChildProcess process;
  std::string address;
  std::shared_ptr<grpc::Channel> channel;  // Direct, bypassing the gateway.
};

// A replica keeps its sessions in its own data directory, as each pod of the StatefulSet does;
// `port` 0 picks one (a restarted replica takes its old one).
// `extra`: more flags (TLS, principals).
Replica StartReplica(const std::string& dir, int k, int port_wanted = 0,
                     const std::vector<std::string>& extra = {}) {
  const std::string port_file = dir + "/replica-" + std::to_string(k) + ".port";
  std::filesystem::remove(port_file);
  Replica replica;
  std::vector<std::string> argv = {RSP_SERVER_BINARY,
                                   "--listen",
                                   "127.0.0.1:" + std::to_string(port_wanted),
                                   "--port-file",
                                   port_file,
                                   "--log-level",
                                   "warn",
                                   "--data-dir",
                                   dir + "/replica-" + std::to_string(k) + ".data"};
  argv.insert(argv.end(), extra.begin(), extra.end());
  replica.process = ChildProcess(argv);
  const int port = testing::ReadPortFile(port_file, std::chrono::seconds(10));
  EXPECT_GT(port, 0) << "replica " << k << " did not start";
  replica.address = "127.0.0.1:" + std::to_string(port);
  replica.channel = clients::MakeChannel(replica.address);
  return replica;
}

// nginx with the repository's gateway config routing to `backends` (with TLS to both sides
// from the certificates in `tls_dir`, when set).
class Gateway {
 public:
  Gateway(const std::string& dir, const std::vector<std::string>& backends,
          const std::string& tls_dir = "")
      : dir_(dir) {
    std::filesystem::create_directories(dir_ + "/temp");
    for (int attempt = 0; attempt < 5 && !process_.running(); ++attempt) {
      const int port = testing::PickFreePort();
      std::string render =
          std::string("sh ") + RSP_SOURCE_DIR + "/docker/gateway/render-config.sh " +
          (tls_dir.empty() ? "" : "--tls " + tls_dir + " ") + "127.0.0.1:" + std::to_string(port);
      for (const auto& backend : backends) render += " " + backend;
      render += " > " + dir_ + "/nginx.conf";
      if (std::system(render.c_str()) != 0) {
        ADD_FAILURE() << "failed: " << render;
        return;
      }
      process_ =
          ChildProcess({kNginx, "-e", dir_ + "/error.log", "-p", dir_ + "/", "-c",
                        dir_ + "/nginx.conf", "-g", "daemon off; pid " + dir_ + "/nginx.pid;"},
                       SIGTERM);
      if (testing::WaitForListener(port, std::chrono::seconds(5))) {
        address_ = "127.0.0.1:" + std::to_string(port);
        channel_ = clients::MakeChannel(address_);
      } else {
        process_.Stop(SIGTERM);  // The port was taken meanwhile, or nginx failed: see the log.
      }
    }
    EXPECT_TRUE(process_.running()) << "nginx did not start; see " << dir_ << "/error.log";
  }

  std::shared_ptr<grpc::Channel> channel() const { return channel_; }
  const std::string& address() const { return address_; }

 private:
  std::string dir_;
  ChildProcess process_;
  std::string address_;
  std::shared_ptr<grpc::Channel> channel_;
};

pb::SessionConfig CaseStudyOneConfig() {
  pb::SessionConfig config;
  proto::ToProto(core::DefaultPipelineOptions(core::CaseStudyOne()), &config);
  return config;
}

// Case Study One's robot from `from` to `to` seconds, as the sensor messages it sends.
std::vector<pb::SensorMessage> RobotMessages(double from, double to) {
  core::Simulator simulator(core::CaseStudyOne(), {}, 3);
  core::SimulationStep step;
  std::vector<pb::SensorMessage> messages;
  while (simulator.Next(&step) && step.time < to) {
    if (step.time < from) continue;
    if (step.scan) messages.push_back(proto::ToProto(0, *step.scan));
    messages.push_back(proto::ToProto(0, step.odometry));
  }
  return messages;
}

void Stream(const std::shared_ptr<grpc::Channel>& channel, const std::string& session,
            const std::vector<pb::SensorMessage>& messages, const std::string& stream = "robot") {
  clients::SensorStreamer streamer(channel, {session, stream});
  for (const auto& message : messages) ASSERT_TRUE(streamer.Send(message).ok()) << session;
  ASSERT_TRUE(streamer.Finish().ok()) << session;
}

// The session's map once it has applied `applied` messages.
pb::MapResponse MapAfter(clients::SlamClient* client, const std::string& session,
                         uint64_t applied) {
  pb::MapResponse map;
  for (int k = 0; k < 5000; ++k) {
    const grpc::Status status = client->GetMap(session, &map);
    EXPECT_TRUE(status.ok()) << session << ": " << status.error_message();
    if (!status.ok() || map.applied_messages() >= applied) return map;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ADD_FAILURE() << session << " never applied " << applied << " messages";
  return map;
}

void ExpectSameMap(const pb::MapResponse& expected, const pb::MapResponse& actual,
                   const std::string& session) {
  EXPECT_EQ(actual.pose().pose().x(), expected.pose().pose().x()) << session;
  EXPECT_EQ(actual.pose().pose().y(), expected.pose().pose().y()) << session;
  EXPECT_EQ(actual.pose().pose().theta(), expected.pose().pose().theta()) << session;
  ASSERT_EQ(actual.landmarks_size(), expected.landmarks_size()) << session;
  for (int i = 0; i < actual.landmarks_size(); ++i) {
    EXPECT_EQ(actual.landmarks(i).x(), expected.landmarks(i).x()) << session;
    EXPECT_EQ(actual.landmarks(i).y(), expected.landmarks(i).y()) << session;
  }
}

class GatewayTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(std::filesystem::exists(kNginx)) << kNginx << " missing: run scripts/setup.sh";
    for (int k = 0; k < 3; ++k) replicas_.push_back(StartReplica(scratch_.path(), k));
    gateway_ = std::make_unique<Gateway>(scratch_.path() + "/gateway", Backends());
    ASSERT_FALSE(HasFailure());
  }

  std::vector<std::string> Backends() const {
    std::vector<std::string> backends;
    for (const auto& replica : replicas_) backends.push_back(replica.address);
    return backends;
  }

  // Creates kSessions sessions through the gateway; returns the replica that holds each, found
  // by asking every replica directly.
  std::vector<int> CreateSessionsThroughGateway() {
    clients::SlamClient client(gateway_->channel());
    std::vector<int> owner(kSessions, -1);
    for (int k = 0; k < kSessions; ++k) {
      pb::Session session;
      const grpc::Status status =
          client.CreateSession(SessionName(k), CaseStudyOneConfig(), {}, &session);
      EXPECT_TRUE(status.ok()) << SessionName(k) << ": " << status.error_message();
      for (size_t r = 0; r < replicas_.size(); ++r) {
        clients::SlamClient direct(replicas_[r].channel);
        if (direct.GetSession(SessionName(k), &session).ok()) {
          EXPECT_EQ(owner[k], -1) << SessionName(k) << " exists on two replicas";
          owner[k] = static_cast<int>(r);
        }
      }
      EXPECT_NE(owner[k], -1) << SessionName(k) << " exists on no replica";
    }
    return owner;
  }

  testing::ScratchDir scratch_{"rsp_gateway_test"};
  std::vector<Replica> replicas_;
  std::unique_ptr<Gateway> gateway_;
};

TEST_F(GatewayTest, RoutesEveryCallOfASessionToItsOwnerWithTheDirectResult) {
  const std::vector<int> owner = CreateSessionsThroughGateway();
  std::vector<int> per_replica(replicas_.size(), 0);
  for (const int r : owner) per_replica[std::max(r, 0)]++;
  for (size_t r = 0; r < replicas_.size(); ++r) {
    EXPECT_GT(per_replica[r], 0) << "replica " << r << " got no session";
    std::printf("replica %zu owns %d of %d sessions\n", r, per_replica[r], kSessions);
  }

  // The reference: the same robot streamed straight into one replica.
  const std::vector<pb::SensorMessage> messages = RobotMessages(0.0, 4.0);
  clients::SlamClient direct(replicas_[0].channel);
  pb::Session reference_session;
  ASSERT_TRUE(direct.CreateSession("direct", CaseStudyOneConfig(), {}, &reference_session).ok());
  Stream(replicas_[0].channel, "direct", messages);
  const pb::MapResponse reference = MapAfter(&direct, "direct", messages.size());
  ASSERT_GT(reference.landmarks_size(), 0);

  // Each session through the gateway: a watcher, the stream, GetMap, then delete (which ends
  // the watcher with its final update).
  clients::SlamClient client(gateway_->channel());
  for (int k = 0; k < kSessions; ++k) {
    const std::string name = SessionName(k);
    clients::MapWatcher watcher(gateway_->channel(), name);
    grpc::Status watch_status;
    std::thread watching([&] { watch_status = watcher.Run(); });
    Stream(gateway_->channel(), name, messages);
    const pb::MapResponse map = MapAfter(&client, name, messages.size());
    ExpectSameMap(reference, map, name);
    ASSERT_TRUE(client.DeleteSession(name).ok()) << name;
    watching.join();
    EXPECT_TRUE(watch_status.ok()) << name << ": " << watch_status.error_message();
    EXPECT_TRUE(watcher.map().final) << name;
    EXPECT_EQ(watcher.map().applied_messages, messages.size()) << name;
    EXPECT_EQ(watcher.map().landmarks.size(), static_cast<size_t>(map.landmarks_size())) << name;
  }
}

TEST_F(GatewayTest, StoppingAReplicaFailsOnlyItsOwnSessions) {
  const std::vector<int> owner = CreateSessionsThroughGateway();
  const std::vector<pb::SensorMessage> first = RobotMessages(0.0, 2.0);
  for (int k = 0; k < kSessions; ++k) Stream(gateway_->channel(), SessionName(k), first);

  // A watcher on every session, through the gateway, open across the crash.
  std::vector<std::unique_ptr<clients::MapWatcher>> watchers;
  std::vector<grpc::Status> watch_status(kSessions);
  std::vector<std::thread> watching;
  for (int k = 0; k < kSessions; ++k) {
    watchers.push_back(std::make_unique<clients::MapWatcher>(gateway_->channel(), SessionName(k)));
    watching.emplace_back([&, k] { watch_status[k] = watchers[k]->Run(); });
  }

  const int stopped = owner[0];
  replicas_[stopped].process.Stop(SIGKILL);  // As a crash or a lost node would.

  clients::SlamClient client(gateway_->channel(), std::chrono::seconds(5));
  const std::vector<pb::SensorMessage> more = RobotMessages(2.0, 3.0);
  int failed = 0;
  for (int k = 0; k < kSessions; ++k) {
    const std::string name = SessionName(k);
    pb::MapResponse map;
    const grpc::Status status = client.GetMap(name, &map);
    if (owner[k] == stopped) {
      ++failed;
      EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << name;
      EXPECT_NE(status.error_message().find("is unavailable"), std::string::npos)
          << name << ": " << status.error_message();
      continue;
    }
    // The others run on: they take more data and apply all of it.
    ASSERT_TRUE(status.ok()) << name << ": " << status.error_message();
    Stream(gateway_->channel(), name, more, "robot-after");
    EXPECT_EQ(MapAfter(&client, name, first.size() + more.size()).applied_messages(),
              first.size() + more.size())
        << name;
  }
  // The survivors' watchers saw all of it and end normally when their session does; the lost
  // sessions' watchers ended with an error, not a final map.
  for (int k = 0; k < kSessions; ++k) {
    if (owner[k] != stopped) {
      EXPECT_TRUE(client.DeleteSession(SessionName(k)).ok());
    }
  }
  for (auto& thread : watching) thread.join();
  for (int k = 0; k < kSessions; ++k) {
    const std::string name = SessionName(k);
    if (owner[k] == stopped) {
      EXPECT_FALSE(watch_status[k].ok()) << name;
      EXPECT_FALSE(watchers[k]->map().final) << name;
      continue;
    }
    EXPECT_TRUE(watch_status[k].ok()) << name << ": " << watch_status[k].error_message();
    EXPECT_TRUE(watchers[k]->map().final) << name;
    EXPECT_EQ(watchers[k]->map().applied_messages, first.size() + more.size()) << name;
  }
  EXPECT_GT(failed, 0);
  EXPECT_LT(failed, kSessions);
  std::printf(
      "replica %d stopped: %d of %d sessions UNAVAILABLE (their watchers ended with "
      "code %d, '%s'), the rest served\n",
      stopped, failed, kSessions, watch_status[0].error_code(),
      watch_status[0].error_message().c_str());  // owner[0] == stopped.
}

TEST_F(GatewayTest, AKilledReplicaRestartedOnItsDataGetsItsSessionsBackAndItsRobotsResume) {
  const std::vector<int> owner = CreateSessionsThroughGateway();
  const std::vector<pb::SensorMessage> messages = RobotMessages(0.0, 6.0);
  clients::SlamClient direct(replicas_[0].channel);
  pb::Session reference_session;
  ASSERT_TRUE(direct.CreateSession("direct", CaseStudyOneConfig(), {}, &reference_session).ok());
  Stream(replicas_[0].channel, "direct", messages);
  const pb::MapResponse reference = MapAfter(&direct, "direct", messages.size());

  // Session 0's robot streams through the gateway, paced over 2 s, while its replica is
  // SIGKILLed and restarted on its data directory and port.
  const std::string name = SessionName(0);
  grpc::Status streamed;
  std::thread robot([&] {
    clients::StreamerOptions options{name, "robot"};
    options.max_reconnects = 1000;
    options.max_backoff = std::chrono::milliseconds(100);
    clients::SensorStreamer streamer(gateway_->channel(), options);
    for (size_t k = 0; k < messages.size() && streamed.ok(); ++k) {
      streamed = streamer.Send(messages[k]);
      std::this_thread::sleep_for(std::chrono::microseconds(2000000 / messages.size()));
    }
    if (streamed.ok()) streamed = streamer.Finish();
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  const int killed = owner[0];
  const std::string port =
      replicas_[killed].address.substr(replicas_[killed].address.rfind(':') + 1);
  replicas_[killed].process.Stop(SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // The robot finds it gone.
  replicas_[killed] = StartReplica(scratch_.path(), killed, std::stoi(port));
  robot.join();
  ASSERT_TRUE(streamed.ok()) << streamed.error_message();

  clients::SlamClient client(gateway_->channel());
  ExpectSameMap(reference, MapAfter(&client, name, messages.size()), name);
  // The replica's other sessions are back too.
  for (int k = 1; k < kSessions; ++k) {
    if (owner[k] != killed) continue;
    pb::Session session;
    EXPECT_TRUE(client.GetSession(SessionName(k), &session).ok()) << SessionName(k);
  }
}

TEST_F(GatewayTest, AddingAReplicaMovesFewSessions) {
  const std::vector<int> owner = CreateSessionsThroughGateway();
  replicas_.push_back(StartReplica(scratch_.path(), 3));
  Gateway wider(scratch_.path() + "/gateway-4", Backends());
  // A session that moved is now routed to the new replica, which does not hold it.
  clients::SlamClient client(wider.channel());
  int moved = 0;
  for (int k = 0; k < kSessions; ++k) {
    pb::Session session;
    const grpc::Status status = client.GetSession(SessionName(k), &session);
    if (status.error_code() == grpc::StatusCode::NOT_FOUND) {
      ++moved;
    } else {
      EXPECT_TRUE(status.ok()) << SessionName(k) << ": " << status.error_message();
    }
  }
  std::printf("a 4th replica takes %d of %d sessions\n", moved, kSessions);
  // Consistent hashing moves about a quarter; rehashing modulo N would move three quarters.
  EXPECT_GT(moved, 0);
  EXPECT_LE(moved, kSessions * 6 / 10);
}

// The whole Case Study One run (rsp-eval's remote experiment: create, stream, watch, score)
// through the gateway: in plaintext, then with TLS from client to gateway to replicas and
// bearer tokens checked by the replicas. The figures must be the same.
TEST(GatewayTlsTest, CaseStudyOneThroughATlsGatewayGivesThePlaintextFigures) {
  ASSERT_TRUE(std::filesystem::exists(kNginx)) << kNginx << " missing: run scripts/setup.sh";
  testing::ScratchDir scratch("rsp_gateway_tls_test");
  const std::string certs = scratch.path() + "/certs";
  ASSERT_EQ(
      std::system((std::string(RSP_SOURCE_DIR) + "/scripts/make-certs.sh " + certs + " > /dev/null")
                      .c_str()),
      0);
  const std::string token = "case-study-writer-token";
  const std::string principals = scratch.path() + "/principals.json";
  std::ofstream(principals) << R"({"principals": [{"name": "eval", "roles": ["writer"], )"
                            << R"("token_sha256": ")" << server::Sha256Hex(token) << "\"}]}";
  const std::vector<std::string> tls_flags = {
      "--tls-cert",      certs + "/server.pem", "--tls-key",    certs + "/server.key",
      "--tls-client-ca", certs + "/ca.pem",     "--principals", principals};

  const core::Scenario scenario = core::CaseStudyOne();
  const core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  auto run = [&](const std::string& dir, bool tls, core::ExperimentResult* result) {
    clients::ChannelCredentials credentials;
    if (tls) {
      clients::ChannelSecurity security;
      security.ca_file = certs + "/ca.pem";
      ASSERT_TRUE(clients::LoadChannelCredentials(security, {}, &credentials).ok());
      credentials.token = token;
    }
    clients::SetDefaultChannelCredentials(credentials);  // rsp-eval's channels use these.
    std::vector<Replica> replicas;
    std::vector<std::string> backends;
    for (int k = 0; k < 2; ++k) {
      replicas.push_back(StartReplica(dir, k, 0, tls ? tls_flags : std::vector<std::string>{}));
      backends.push_back(replicas.back().address);
    }
    Gateway gateway(dir + "/gateway", backends, tls ? certs : "");
    clients::RemoteOptions remote;
    remote.server = gateway.address();
    remote.session_id = "case-study-one";
    clients::RemoteFacts facts;
    const core::Status status =
        clients::RunRemoteExperiment(remote, scenario, {}, options, 1, result, &facts);
    ASSERT_TRUE(status.ok()) << status.message();
    EXPECT_EQ(facts.rejected, 0u);
    clients::SetDefaultChannelCredentials({});
  };
  core::ExperimentResult plaintext, tls;
  std::filesystem::create_directories(scratch.path() + "/plain");
  std::filesystem::create_directories(scratch.path() + "/tls");
  run(scratch.path() + "/plain", false, &plaintext);
  run(scratch.path() + "/tls", true, &tls);
  // The filter saw the same inputs in the same order: the same map and final pose, bit for
  // bit. The trajectory is scored from the poses the watcher heard, and a watcher that falls
  // behind is conflated, so its sample count varies from run to run (plaintext too).
  ASSERT_GT(plaintext.samples.size(), 100u);
  EXPECT_EQ(tls.map.landmarks_mapped, plaintext.map.landmarks_mapped);
  EXPECT_EQ(tls.map.rmse_m, plaintext.map.rmse_m);
  EXPECT_EQ(tls.map.max_error_m, plaintext.map.max_error_m);
  EXPECT_EQ(tls.final_estimate.pose.pose.x, plaintext.final_estimate.pose.pose.x);
  EXPECT_EQ(tls.final_estimate.pose.pose.y, plaintext.final_estimate.pose.pose.y);
  EXPECT_EQ(tls.counts.matched, plaintext.counts.matched);
  EXPECT_NEAR(tls.trajectory.mean_abs_error_m, plaintext.trajectory.mean_abs_error_m, 2e-3);
  EXPECT_NEAR(tls.trajectory.max_abs_error_m, plaintext.trajectory.max_abs_error_m, 1e-2);
  std::printf(
      "Case Study One through the gateway: mean position error %.4f m plaintext, %.4f m TLS; "
      "%d landmarks each\n",
      plaintext.trajectory.mean_abs_error_m, tls.trajectory.mean_abs_error_m,
      tls.map.landmarks_mapped);
}

}  // namespace
}  // namespace rsp::testing
