// Security end to end, through real TLS on loopback: an in-process rsp-server with the test
// CA of scripts/make-certs.sh, principals from a token-hash file and client certificates.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "clients/lib/channel_security.h"
#include "proto/grpc/health/v1/health.grpc.pb.h"
#include "server/security/principals.h"
#include "tests/support/child_process.h"
#include "tests/support/http_client.h"
#include "tests/support/test_server.h"
#include "tests/support/web_viewer.h"

namespace rsp::testing {
namespace {

namespace pb = ::rsp::v1;
using testing::SimulatedMessages;

// The test CA and certificates, made once for all tests of this binary.
const std::string& CertificateDir() {
  static testing::ScratchDir* dir = new testing::ScratchDir("rsp_security_test");
  static const bool made = [] {
    const std::string command =
        std::string(RSP_SOURCE_DIR) + "/scripts/make-certs.sh " + dir->path() + " > /dev/null";
    return std::system(command.c_str()) == 0;
  }();
  EXPECT_TRUE(made) << "scripts/make-certs.sh failed";
  return dir->path();
}

std::string Cert(const std::string& name) { return CertificateDir() + "/" + name; }

// Principals: an admin, two writers and a watcher by token; the writer also by certificate.
constexpr char kAdminToken[] = "admin-token-0123456789";
constexpr char kWriterToken[] = "writer-token-0123456789";
constexpr char kOtherToken[] = "other-token-0123456789";
constexpr char kWatcherToken[] = "watcher-token-0123456789";
constexpr char kStrangerToken[] = "watcher-token-forged";

std::string PrincipalsJson(const std::string& writer_extra = "") {
  using server::Sha256Hex;
  return R"({"principals": [
    {"name": "ops", "roles": ["admin"], "token_sha256": ")" +
         Sha256Hex(kAdminToken) + R"("},
    {"name": "robot-team", "roles": ["writer"], "certificate_cn": "writer", "token_sha256": ")" +
         Sha256Hex(kWriterToken) + "\"" + writer_extra + R"(},
    {"name": "other-team", "roles": ["writer"], "token_sha256": ")" +
         Sha256Hex(kOtherToken) + R"("},
    {"name": "viewer", "roles": ["watcher"], "token_sha256": ")" +
         Sha256Hex(kWatcherToken) + R"(", "sessions": ["shared-*"]}]})";
}

struct Options {
  std::string principals = PrincipalsJson();
  bool require_client_certificate = false;
  int max_sessions_per_principal = 0;
  int max_streams_per_session = 8;
  std::string data_dir;  // Empty: sessions in memory only.
};

// An authenticating TLS server on loopback, and channels into it as each principal.
class SecureServer {
 public:
  explicit SecureServer(const Options& options = {}) : scratch_("rsp_security_server") {
    const std::string principals = scratch_.path() + "/principals.json";
    std::ofstream(principals) << options.principals;
    server::ServerOptions server_options;
    server_options.listen = "127.0.0.1:0";
    server_options.tls.cert_file = Cert("server.pem");
    server_options.tls.key_file = Cert("server.key");
    server_options.tls.client_ca_file = Cert("ca.pem");
    server_options.tls.require_client_certificate = options.require_client_certificate;
    server_options.principals_file = principals;
    server_options.audit_log = audit_log();
    server_options.max_sessions_per_principal = options.max_sessions_per_principal;
    server_options.max_streams_per_session = options.max_streams_per_session;
    server_options.data_dir = options.data_dir;
    const core::Status status = server::RspServer::Start(server_options, &server_);
    EXPECT_TRUE(status.ok()) << status.message();
    address_ = "127.0.0.1:" + std::to_string(server_ ? server_->port() : 0);
  }

  // A TLS channel trusting the test CA, with a token and/or a client certificate.
  std::shared_ptr<grpc::Channel> Channel(const std::string& token,
                                         const std::string& certificate = "",
                                         const std::string& ca = "ca.pem") const {
    clients::ChannelSecurity security;
    security.ca_file = Cert(ca);
    if (!certificate.empty()) {
      security.cert_file = Cert(certificate + ".pem");
      security.key_file = Cert(certificate + ".key");
    }
    clients::ChannelCredentials credentials;
    const core::Status status = clients::LoadChannelCredentials(security, {address_}, &credentials);
    EXPECT_TRUE(status.ok()) << status.message();
    credentials.token = token;
    return clients::MakeChannel(address_, credentials);
  }

  const std::string& address() const { return address_; }
  std::string audit_log() const { return scratch_.path() + "/audit.log"; }

 private:
  testing::ScratchDir scratch_;
  std::unique_ptr<server::RspServer> server_;
  std::string address_;
};

pb::SessionConfig CaseStudyConfig() {
  pb::SessionConfig config;
  proto::ToProto(core::DefaultPipelineOptions(core::CaseStudyOne()), &config);
  return config;
}

grpc::Status Create(const std::shared_ptr<grpc::Channel>& channel, const std::string& id) {
  clients::SlamClient client(channel);
  pb::Session session;
  return client.CreateSession(id, CaseStudyConfig(), core::CaseStudyOne().initial_pose, &session);
}

// Opens `stream_id` on a raw stream and sends `messages` numbered from `first`; returns the
// stream's final status and the acks' rejections.
grpc::Status RawStream(const std::shared_ptr<grpc::Channel>& channel, const std::string& session,
                       const std::string& stream_id, const std::vector<pb::SensorMessage>& messages,
                       uint64_t first, std::vector<pb::Rejection>* rejections = nullptr,
                       uint64_t* applied = nullptr) {
  auto stub = pb::SlamService::NewStub(channel);
  grpc::ClientContext context;
  auto stream = stub->StreamSensors(&context);
  pb::SensorMessage open;
  open.mutable_open()->set_session_id(session);
  open.mutable_open()->set_stream_id(stream_id);
  bool writing = stream->Write(open);
  for (size_t k = 0; k < messages.size() && writing; ++k) {
    pb::SensorMessage message = messages[k];
    message.set_sequence(first + k);
    writing = stream->Write(message);
  }
  stream->WritesDone();
  pb::StreamAck ack;
  while (stream->Read(&ack)) {
    if (applied) *applied = ack.applied_sequence();
    if (rejections) {
      for (const auto& rejection : ack.rejections()) rejections->push_back(rejection);
    }
  }
  return stream->Finish();
}

// The session's map once it has applied `applied` messages.
pb::MapResponse MapAfter(const std::shared_ptr<grpc::Channel>& channel, const std::string& id,
                         uint64_t applied) {
  clients::SlamClient client(channel);
  pb::MapResponse map;
  for (int k = 0; k < 5000; ++k) {
    EXPECT_TRUE(client.GetMap(id, &map).ok());
    if (map.applied_messages() >= applied) return map;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ADD_FAILURE() << id << " never applied " << applied;
  return map;
}

TEST(SecurityTest, NoCredentialsIsUnauthenticatedAndHealthStaysOpen) {
  SecureServer server;
  const grpc::Status status = Create(server.Channel(""), "anyone");
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << status.error_message();
  EXPECT_NE(status.error_message().find("no credentials"), std::string::npos);
  const grpc::Status forged = Create(server.Channel(kStrangerToken), "anyone");
  EXPECT_EQ(forged.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_NE(forged.error_message().find("not known"), std::string::npos);

  auto health = grpc::health::v1::Health::NewStub(server.Channel(""));
  grpc::ClientContext context;
  grpc::health::v1::HealthCheckResponse response;
  EXPECT_TRUE(health->Check(&context, {}, &response).ok());
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);

  const std::string audit = testing::ReadFile(server.audit_log());
  EXPECT_NE(audit.find("method=CreateSession session='' outcome=UNAUTHENTICATED"),
            std::string::npos)
      << audit;
}

TEST(SecurityTest, AClientCertificateNamesItsPrincipal) {
  SecureServer server;
  ASSERT_TRUE(Create(server.Channel("", "writer"), "by-certificate").ok());
  clients::SlamClient client(server.Channel("", "writer"));
  pb::Session session;
  ASSERT_TRUE(client.GetSession("by-certificate", &session).ok());
  EXPECT_EQ(session.owner(), "robot-team");  // The certificate's CN "writer" maps to it.
  // A certificate whose CN names no principal authenticates nobody.
  const grpc::Status unknown = Create(server.Channel("", "admin"), "unknown-cn");
  EXPECT_EQ(unknown.error_code(), grpc::StatusCode::UNAUTHENTICATED);
}

TEST(SecurityTest, RolesAndOwnershipDecideEveryCall) {
  SecureServer server;
  const auto writer = server.Channel(kWriterToken);
  const auto other = server.Channel(kOtherToken);
  const auto watcher = server.Channel(kWatcherToken);
  const auto admin = server.Channel(kAdminToken);
  ASSERT_TRUE(Create(writer, "private-run").ok());
  ASSERT_TRUE(Create(writer, "shared-run").ok());
  ASSERT_TRUE(Create(other, "other-run").ok());

  // A watcher may not create, nor stream even into a session it may watch.
  EXPECT_EQ(Create(watcher, "mine").error_code(), grpc::StatusCode::PERMISSION_DENIED);
  const auto messages = SimulatedMessages(0.5);
  const grpc::Status streamed = RawStream(watcher, "shared-run", "robot", messages, 1);
  EXPECT_EQ(streamed.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_NE(streamed.error_message().find("'viewer' may not stream into session 'shared-run'"),
            std::string::npos)
      << streamed.error_message();

  // It reads and watches what it is granted (shared-*), nothing else; ListSessions shows so.
  clients::SlamClient watching(watcher);
  pb::Session session;
  EXPECT_TRUE(watching.GetSession("shared-run", &session).ok());
  EXPECT_EQ(watching.GetSession("private-run", &session).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  clients::MapWatcher denied_watch(watcher, "private-run");
  EXPECT_EQ(denied_watch.Run().error_code(), grpc::StatusCode::PERMISSION_DENIED);
  auto list = [](const std::shared_ptr<grpc::Channel>& channel) {
    auto stub = pb::SlamService::NewStub(channel);
    grpc::ClientContext context;
    pb::ListSessionsResponse response;
    EXPECT_TRUE(stub->ListSessions(&context, {}, &response).ok());
    std::vector<std::string> ids;
    for (const auto& listed : response.sessions()) ids.push_back(listed.session_id());
    std::sort(ids.begin(), ids.end());
    return ids;
  };
  EXPECT_EQ(list(watcher), std::vector<std::string>({"shared-run"}));
  EXPECT_EQ(list(writer), std::vector<std::string>({"private-run", "shared-run"}));
  EXPECT_EQ(list(admin), std::vector<std::string>({"other-run", "private-run", "shared-run"}));

  // Principal A deleting B's session, or streaming into it: PERMISSION_DENIED, and it lives on.
  clients::SlamClient other_client(other);
  const grpc::Status deleted = other_client.DeleteSession("private-run");
  EXPECT_EQ(deleted.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_NE(deleted.error_message().find("'other-team' may not delete session 'private-run'"),
            std::string::npos)
      << deleted.error_message();
  EXPECT_EQ(RawStream(other, "private-run", "robot", messages, 1).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(other_client.GetSession("private-run", &session).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  clients::SlamClient writer_client(writer);
  EXPECT_TRUE(writer_client.GetSession("private-run", &session).ok());
  EXPECT_EQ(session.applied_messages(), 0u);
  EXPECT_EQ(session.owner(), "robot-team");

  // The owner deletes its own; an admin deletes anyone's.
  EXPECT_TRUE(writer_client.DeleteSession("shared-run").ok());
  EXPECT_TRUE(clients::SlamClient(admin).DeleteSession("other-run").ok());

  const std::string audit = testing::ReadFile(server.audit_log());
  for (const std::string line :
       {"principal='robot-team' peer=ipv4:127.0.0.1",
        "method=CreateSession session='private-run' outcome=OK", "principal='viewer'",
        "method=StreamSensors session='shared-run' outcome=PERMISSION_DENIED",
        "principal='other-team'",
        "method=DeleteSession session='private-run' outcome="
        "PERMISSION_DENIED",
        "method=DeleteSession session='shared-run' outcome=OK", "principal='ops'",
        "method=DeleteSession session='other-run' outcome=OK"}) {
    EXPECT_NE(audit.find(line), std::string::npos) << line << " not in\n" << audit;
  }
}

// The takeover seen from outside: a stranger sent sequence 1,000,000 on a robot's stream id,
// moved the pose, and the robot's next 100 messages were dropped as "duplicates".
TEST(SecurityTest, AStreamCannotBeTakenOver) {
  SecureServer server;
  const auto robot = server.Channel(kWriterToken);
  ASSERT_TRUE(Create(robot, "robot-run").ok());
  const auto messages = SimulatedMessages(3.0);
  ASSERT_GT(messages.size(), 250u);
  const std::vector<pb::SensorMessage> first(messages.begin(), messages.begin() + 100);
  ASSERT_TRUE(RawStream(robot, "robot-run", "robot", first, 1).ok());
  const pb::MapResponse before = MapAfter(robot, "robot-run", 100);

  // A far-ahead forged odometry message, from another writer and from an admin.
  pb::SensorMessage forged = messages[100];
  forged.mutable_odometry()->mutable_pose()->set_x(70.7);
  for (const char* token : {kOtherToken, kAdminToken}) {
    const grpc::Status status =
        RawStream(server.Channel(token), "robot-run", "robot", {forged}, 1000000);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::PERMISSION_DENIED) << token;
  }
  // The robot's own principal on its stream: the jump is refused, not applied.
  std::vector<pb::Rejection> rejections;
  ASSERT_TRUE(RawStream(robot, "robot-run", "robot", {forged}, 1000000, &rejections).ok());
  ASSERT_EQ(rejections.size(), 1u);
  EXPECT_EQ(rejections[0].code(), grpc::StatusCode::OUT_OF_RANGE);
  EXPECT_NE(rejections[0].message().find("jumps 999900 ahead"), std::string::npos)
      << rejections[0].message();
  pb::MapResponse after = MapAfter(robot, "robot-run", 100);
  EXPECT_EQ(after.applied_messages(), 100u);
  EXPECT_EQ(after.pose().pose().x(), before.pose().pose().x());

  // The robot's next 100 messages are all applied.
  const std::vector<pb::SensorMessage> next(messages.begin() + 100, messages.begin() + 200);
  uint64_t applied = 0;
  rejections.clear();
  ASSERT_TRUE(RawStream(robot, "robot-run", "robot", next, 101, &rejections, &applied).ok());
  EXPECT_TRUE(rejections.empty());
  EXPECT_EQ(applied, 200u);
  after = MapAfter(robot, "robot-run", 200);
  EXPECT_EQ(after.applied_messages(), 200u);
  EXPECT_LT(std::abs(after.pose().pose().x() - before.pose().pose().x()), 5.0);
}

TEST(SecurityTest, OwnershipSurvivesARestart) {
  testing::ScratchDir data("rsp_security_data");
  Options options;
  options.data_dir = data.path();
  const auto messages = SimulatedMessages(1.0);
  {
    SecureServer server(options);
    ASSERT_TRUE(Create(server.Channel(kWriterToken), "durable-run").ok());
    ASSERT_TRUE(RawStream(server.Channel(kWriterToken), "durable-run", "robot", messages, 1).ok());
  }
  SecureServer restarted(options);
  clients::SlamClient other(restarted.Channel(kOtherToken));
  EXPECT_EQ(other.DeleteSession("durable-run").error_code(), grpc::StatusCode::PERMISSION_DENIED);
  clients::SlamClient writer(restarted.Channel(kWriterToken));
  pb::Session session;
  ASSERT_TRUE(writer.GetSession("durable-run", &session).ok());
  EXPECT_EQ(session.owner(), "robot-team");
  EXPECT_EQ(session.applied_messages(), messages.size());
  EXPECT_TRUE(writer.DeleteSession("durable-run").ok());
}

TEST(SecurityTest, HandshakesFailForAForeignOrExpiredCertificateAndForPlaintext) {
  Options options;
  options.require_client_certificate = true;
  SecureServer server(options);
  EXPECT_TRUE(Create(server.Channel(kWriterToken, "writer"), "with-certificate").ok());
  for (const std::string certificate : {"foreign", "expired", ""}) {
    const grpc::Status status = Create(server.Channel(kWriterToken, certificate), "refused");
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE)
        << certificate << ": " << status.error_message();
  }
  // A client that does not trust the server's CA.
  const grpc::Status untrusted =
      Create(server.Channel(kWriterToken, "writer", "foreign-ca.pem"), "refused");
  EXPECT_EQ(untrusted.error_code(), grpc::StatusCode::UNAVAILABLE);
  // Plaintext into the TLS port.
  clients::ChannelCredentials plaintext;
  plaintext.token = kWriterToken;
  const grpc::Status plain = Create(clients::MakeChannel(server.address(), plaintext), "refused");
  EXPECT_EQ(plain.error_code(), grpc::StatusCode::UNAVAILABLE);
  clients::SlamClient admin(server.Channel(kAdminToken, "admin"));
  pb::Session session;
  EXPECT_EQ(admin.GetSession("refused", &session).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST(SecurityTest, QuotasAreResourceExhaustedNamingTheLimit) {
  Options options;
  options.principals = PrincipalsJson(R"(, "max_messages_per_second": 50)");
  options.max_sessions_per_principal = 2;
  options.max_streams_per_session = 1;
  SecureServer server(options);
  const auto writer = server.Channel(kWriterToken);
  const auto other = server.Channel(kOtherToken);
  ASSERT_TRUE(Create(other, "a").ok());
  ASSERT_TRUE(Create(other, "b").ok());
  const grpc::Status third = Create(other, "c");
  EXPECT_EQ(third.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(third.error_message().find("maximum of 2 sessions (--max-sessions-per-principal)"),
            std::string::npos)
      << third.error_message();
  ASSERT_TRUE(clients::SlamClient(other).DeleteSession("b").ok());
  EXPECT_TRUE(Create(other, "c").ok());  // A quota, not a ban.

  // Streams per session: a second open stream is refused while the first is open.
  const auto messages = SimulatedMessages(4.0);
  clients::SensorStreamer open_stream(other, {"a", "first"});
  ASSERT_TRUE(open_stream.Send(messages[0]).ok());
  const grpc::Status second = RawStream(other, "a", "second", {messages[1]}, 1);
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(second.error_message().find("maximum of 1 open streams"), std::string::npos);
  ASSERT_TRUE(open_stream.Finish().ok());

  // Messages per second: the writer's own limit of 50 (a burst of 50, then 50 a second).
  ASSERT_TRUE(Create(writer, "fast").ok());
  std::vector<pb::Rejection> rejections;
  ASSERT_GT(messages.size(), 300u);
  const std::vector<pb::SensorMessage> burst(messages.begin(), messages.begin() + 300);
  const auto start = std::chrono::steady_clock::now();
  ASSERT_TRUE(RawStream(writer, "fast", "robot", burst, 1, &rejections).ok());
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // What got in: the burst, plus at most the refill over however long sending took.
  const double accepted = static_cast<double>(burst.size() - rejections.size());
  EXPECT_GE(accepted, 50.0);
  EXPECT_LE(accepted, 50.0 + 50.0 * seconds + 1.0) << seconds << " s";
  for (const auto& rejection : rejections) {
    EXPECT_EQ(rejection.code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  }
  EXPECT_NE(rejections.front().message().find("limit of 50"), std::string::npos);

  // Landmarks per session: the server's cap.
  pb::SessionConfig config = CaseStudyConfig();
  config.mutable_maintenance()->set_max_landmarks(20000);  // Valid, but over the server's 10000.
  clients::SlamClient client(writer);
  pb::Session session;
  const grpc::Status huge = client.CreateSession("huge", config, {}, &session);
  EXPECT_EQ(huge.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(huge.error_message().find("landmarks per session (--max-landmarks)"), std::string::npos)
      << huge.error_message();
}

// Fresh stream ids buy no new burst: the limit is one principal's into one session, all its
// streams together (it was per stream, and 30 ids of 10 messages each all got in).
TEST(SecurityTest, FreshStreamIdsShareTheRateLimit) {
  Options options;
  options.principals = PrincipalsJson(R"(, "max_messages_per_second": 50)");
  SecureServer server(options);
  const auto writer = server.Channel(kWriterToken);
  ASSERT_TRUE(Create(writer, "rotating").ok());
  const auto messages = SimulatedMessages(4.0);
  ASSERT_GT(messages.size(), 300u);
  size_t accepted = 0;
  const auto start = std::chrono::steady_clock::now();
  for (int k = 0; k < 30; ++k) {
    std::vector<pb::Rejection> rejections;
    const std::vector<pb::SensorMessage> part(messages.begin() + 10 * k,
                                              messages.begin() + 10 * k + 10);
    const grpc::Status streamed =
        RawStream(writer, "rotating", "id-" + std::to_string(k), part, 1, &rejections);
    ASSERT_TRUE(streamed.ok()) << "stream " << k << ": " << streamed.error_code() << " "
                               << streamed.error_message();
    accepted += part.size() - rejections.size();
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_GE(accepted, 50u);
  EXPECT_LE(static_cast<double>(accepted), 50.0 + 50.0 * seconds + 1.0)
      << accepted << " of 300 in " << seconds << " s";
  // Another session's bucket is its own.
  ASSERT_TRUE(Create(writer, "other").ok());
  std::vector<pb::Rejection> rejections;
  ASSERT_TRUE(
      RawStream(writer, "other", "robot", {messages.begin(), messages.begin() + 10}, 1, &rejections)
          .ok());
  EXPECT_TRUE(rejections.empty());
}

TEST(SecurityTest, OffLoopbackTheServerNeedsTlsAndPrincipals) {
  server::ServerOptions options;
  options.listen = "0.0.0.0:0";
  std::unique_ptr<server::RspServer> server;
  core::Status status = server::RspServer::Start(options, &server);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("in plaintext"), std::string::npos) << status.message();
  options.tls.cert_file = Cert("server.pem");
  options.tls.key_file = Cert("server.key");
  status = server::RspServer::Start(options, &server);
  EXPECT_NE(status.message().find("--principals"), std::string::npos) << status.message();

  // And a client will not send plaintext off loopback without --insecure.
  clients::ChannelCredentials credentials;
  status = clients::LoadChannelCredentials({}, {"10.1.2.3:50051"}, &credentials);
  EXPECT_NE(status.message().find("use --tls-ca"), std::string::npos) << status.message();
  clients::ChannelSecurity insecure;
  insecure.insecure = true;
  EXPECT_TRUE(clients::LoadChannelCredentials(insecure, {"10.1.2.3:50051"}, &credentials).ok());

  // A token a header cannot carry is refused before any call (gRPC would abort on it).
  testing::ScratchDir scratch("rsp_token_file");
  clients::ChannelSecurity odd;
  odd.token_file = scratch.path() + "/token";
  std::ofstream(odd.token_file) << "caf\xc3\xa9-token\n";
  status = clients::LoadChannelCredentials(odd, {"127.0.0.1:50051"}, &credentials);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("--token-file"), std::string::npos) << status.message();
}

TEST(SecurityTest, MalformedPrincipalsFilesAreClearErrors) {
  const std::string hash(64, 'a');
  const std::pair<const char*, std::string> cases[] = {
      {"not valid JSON", "{"},
      {"unknown role 'root'",
       R"({"principals": [{"name": "x", "roles": ["root"], "token_sha256": ")" + hash + "\"}]}"},
      {"64 lowercase hex",
       R"({"principals": [{"name": "x", "roles": ["admin"], "token_sha256": "abc"}]})"},
      {"needs \"token_sha256\" or \"certificate_cn\"",
       R"({"principals": [{"name": "x", "roles": ["admin"]}]})"},
      {"unknown field 'token'",
       R"({"principals": [{"name": "x", "roles": ["admin"], "token": "plain"}]})"},
      {"the name is used twice", R"({"principals": [{"name": "x", "roles": ["admin"],
         "certificate_cn": "a"}, {"name": "x", "roles": ["admin"], "certificate_cn": "b"}]})"},
  };
  for (const auto& [expected, json] : cases) {
    server::Principals principals;
    const core::Status status = server::Principals::Parse(json, &principals);
    EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument) << json;
    EXPECT_NE(status.message().find(expected), std::string::npos) << status.message();
  }
  server::Principals principals;
  ASSERT_TRUE(server::Principals::Parse(PrincipalsJson(), &principals).ok());
  ASSERT_NE(principals.ByToken(kWriterToken), nullptr);
  EXPECT_EQ(principals.ByToken(kWriterToken)->name, "robot-team");
  EXPECT_EQ(principals.ByToken(kStrangerToken), nullptr);
  EXPECT_EQ(principals.ByCertificateName("writer")->name, "robot-team");
}

// rsp-web in front of the authenticating server: a person's token decides what the page may
// show, and the viewer's own certificate (no principal here) shows nothing.
TEST(SecurityTest, TheWebViewerShowsEachTokenOnlyWhatTheServerLetsItWatch) {
  SecureServer server;
  ASSERT_TRUE(Create(server.Channel(kWriterToken), "shared-lab").ok());
  ASSERT_TRUE(Create(server.Channel(kWriterToken), "private-lab").ok());
  clients::ChannelSecurity security;
  security.ca_file = Cert("ca.pem");
  security.cert_file = Cert("watcher.pem");  // CN "watcher": not a principal of this server.
  security.key_file = Cert("watcher.key");
  clients::ChannelCredentials own;
  ASSERT_TRUE(clients::LoadChannelCredentials(security, {server.address()}, &own).ok());
  testing::WebViewer viewer(server.address(), own);
  const auto sessions = [&](const std::string& token) {
    const auto response = testing::HttpRequest(viewer.port(), "/api/sessions", token);
    std::vector<std::string> ids;
    if (response.status != 200) return std::make_pair(response.status, ids);
    const nlohmann::json list = nlohmann::json::parse(response.body);
    for (const auto& session : list["sessions"]) {
      ids.push_back(session["id"]);
    }
    return std::make_pair(response.status, ids);
  };
  EXPECT_EQ(sessions("").first, 401);  // The viewer's own identity is nobody here.
  EXPECT_EQ(sessions(kStrangerToken).first, 401);
  EXPECT_EQ(sessions(kWatcherToken), std::make_pair(200, std::vector<std::string>{"shared-lab"}));
  EXPECT_EQ(sessions(kWriterToken),
            std::make_pair(200, std::vector<std::string>{"private-lab", "shared-lab"}));

  for (const std::string view : {"map", "stats", "trajectory", "trajectory.tum", "map.csv"}) {
    EXPECT_EQ(testing::HttpRequest(viewer.port(), "/api/sessions/shared-lab/" + view, kWatcherToken)
                  .status,
              200)
        << view;
    const auto denied =
        testing::HttpRequest(viewer.port(), "/api/sessions/private-lab/" + view, kWatcherToken);
    EXPECT_EQ(denied.status, 403) << view;
    EXPECT_EQ(denied.body.find("\"x\""), std::string::npos);  // An error, not the map.
  }
  int status = 0;
  const auto events = testing::ReadEvents(viewer.port(), "/api/sessions/private-lab/events", 1,
                                          std::chrono::seconds(2), &status, kWatcherToken);
  EXPECT_EQ(status, 403);
  EXPECT_TRUE(events.empty());
  testing::ReadEvents(viewer.port(), "/api/sessions/shared-lab/events", 1, std::chrono::seconds(5),
                      &status, kWatcherToken);
  EXPECT_EQ(status, 200);
}

}  // namespace
}  // namespace rsp::testing
