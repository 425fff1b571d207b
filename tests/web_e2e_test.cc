// rsp-web and rsp-server's /metrics end to end: real gRPC and real HTTP on loopback, and the
// viewer's page in Debian's headless chromium, fed by the simulated Player robot through the
// bridge.
#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <future>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "clients/map/map_formats.h"
#include "clients/player/bridge.h"
#include "clients/player/player_sim_server.h"
#include "clients/web/web_gateway.h"
#include "proto/config_file.h"
#include "tests/support/child_process.h"
#include "tests/support/headless_chromium.h"
#include "tests/support/http_client.h"
#include "tests/support/team_run.h"
#include "tests/support/test_server.h"
#include "tests/support/web_viewer.h"

namespace rsp::testing {
namespace {

namespace pb = ::rsp::v1;
using nlohmann::json;
using testing::HttpRequest;

using testing::WebViewer;

json Json(const testing::HttpResponse& response) {
  return json::parse(response.body, nullptr, false);
}

int Lines(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
}

TEST(WebViewerTest, ServesThePageAndItsAssetsFromTheBinary) {
  testing::TestServer server;
  WebViewer viewer(server.address());
  const auto page = HttpRequest(viewer.port(), "/");
  EXPECT_EQ(page.status, 200);
  EXPECT_EQ(page.content_type, "text/html; charset=utf-8");
  EXPECT_NE(page.body.find("<script src=\"/app.js\"></script>"), std::string::npos);
  const auto script = HttpRequest(viewer.port(), "/app.js");
  EXPECT_EQ(script.status, 200);
  EXPECT_NE(script.body.find("class SessionView"), std::string::npos);
  EXPECT_EQ(HttpRequest(viewer.port(), "/style.css").status, 200);
  // Nothing else: no directory to wander in, no method but GET.
  EXPECT_EQ(HttpRequest(viewer.port(), "/../CMakeLists.txt").status, 404);
  EXPECT_EQ(HttpRequest(viewer.port(), "/", "", "POST", "x").status, 405);
  EXPECT_EQ(HttpRequest(viewer.port(), "/api/sessions/x/nothing").status, 404);
}

TEST(WebViewerTest, ReadsSessionsMapsTrajectoriesAndExportsThroughTheServer) {
  testing::TestServer server;
  ASSERT_TRUE(server.Create("lab").ok());
  const auto messages = testing::SimulatedMessages(40.0);
  testing::StreamAll(&server, "lab", messages);
  const pb::MapResponse map = testing::WaitApplied(&server, "lab", messages.size());
  WebViewer viewer(server.address());

  const json list = Json(HttpRequest(viewer.port(), "/api/sessions"));
  ASSERT_EQ(list["sessions"].size(), 1u) << list.dump();
  EXPECT_EQ(list["sessions"][0]["id"], "lab");
  EXPECT_EQ(list["sessions"][0]["algorithm"], "EKF");
  EXPECT_EQ(list["sessions"][0]["health"]["state"], "CONSISTENT");

  const json map_json = Json(HttpRequest(viewer.port(), "/api/sessions/lab/map"));
  ASSERT_EQ(static_cast<int>(map_json["landmarks"].size()), map.landmarks_size());
  EXPECT_EQ(map_json["landmarks"][0]["x"], map.landmarks(0).x());
  EXPECT_EQ(map_json["pose"]["theta"], map.pose().pose().theta());
  int confirmed = 0;
  for (const auto& landmark : map.landmarks())
    confirmed += landmark.status() == pb::LANDMARK_CONFIRMED;

  std::vector<pb::TimedPose> poses;
  ASSERT_TRUE(server.client()->GetTrajectory("lab", &poses).ok());
  const json trajectory = Json(HttpRequest(viewer.port(), "/api/sessions/lab/trajectory"));
  ASSERT_EQ(trajectory["poses"].size(), poses.size());
  EXPECT_EQ(trajectory["poses"].back()[1], poses.back().pose().x());
  const json later = Json(HttpRequest(viewer.port(), "/api/sessions/lab/trajectory?from=10"));
  EXPECT_EQ(later["first_index"], 10);
  EXPECT_EQ(later["poses"].size(), poses.size() - 10);
  EXPECT_EQ(HttpRequest(viewer.port(), "/api/sessions/lab/trajectory?from=ten").status, 400);

  const auto tum = HttpRequest(viewer.port(), "/api/sessions/lab/trajectory.tum");
  EXPECT_EQ(tum.status, 200);
  EXPECT_EQ(Lines(tum.body), static_cast<int>(poses.size()));
  const auto csv = HttpRequest(viewer.port(), "/api/sessions/lab/map.csv");
  EXPECT_EQ(csv.content_type, "text/csv; charset=utf-8");
  EXPECT_EQ(Lines(csv.body), confirmed + 1);  // The header, then the confirmed landmarks.
  const json geojson = Json(HttpRequest(viewer.port(), "/api/sessions/lab/map.geojson"));
  EXPECT_EQ(static_cast<int>(geojson["features"].size()), confirmed);

  const json stats = Json(HttpRequest(viewer.port(), "/api/sessions/lab/stats"));
  EXPECT_EQ(stats["applied"], messages.size());
  EXPECT_EQ(stats["stages"].size(), 7u);

  const auto missing = HttpRequest(viewer.port(), "/api/sessions/nobody/map");
  EXPECT_EQ(missing.status, 404);
  EXPECT_NE(Json(missing)["error"].get<std::string>().find("nobody"), std::string::npos);
  // Ids no session can have, from the URL: the server's INVALID_ARGUMENT, and rsp-web lives on
  // (a NUL in a gRPC header value would abort the process).
  for (const std::string& id :
       std::vector<std::string>{"x%00y", "x%0Ay", std::string(100, 'a'), "a%20b"}) {
    const auto bad = HttpRequest(viewer.port(), "/api/sessions/" + id + "/map");
    EXPECT_EQ(bad.status, 400) << id;
    EXPECT_NE(Json(bad)["error"].get<std::string>().find("session_id"), std::string::npos) << id;
  }
  int events_status = 0;
  testing::ReadEvents(viewer.port(), "/api/sessions/x%00y/events", 0, std::chrono::seconds(2),
                      &events_status);
  EXPECT_EQ(events_status, 400);
  EXPECT_EQ(HttpRequest(viewer.port(), "/api/sessions/lab/stats", "caf\xe9").status, 400);
  EXPECT_EQ(HttpRequest(viewer.port(), "/api/sessions/lab/stats").status, 200);
}

// The page's event stream, replayed as the page does, ends with GetMap's map: with every
// update (rate 0), and at rsp-web's 30 updates a second, where each carries what gathered.
class WebViewerRateTest : public ::testing::TestWithParam<double> {};

TEST_P(WebViewerRateTest, EventsStreamASnapshotThenDeltasThatAddUpToTheMap) {
  const double rate_hz = GetParam();
  testing::TestServer server;
  ASSERT_TRUE(server.Create("live").ok());
  WebViewer viewer(server.address(), {}, rate_hz);
  int status = 0;
  const auto start = std::chrono::steady_clock::now();
  auto reading = std::async(std::launch::async, [&] {
    return testing::ReadEvents(viewer.port(), "/api/sessions/live/events", 100000,
                               std::chrono::seconds(4), &status);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // Watching before the data.
  const auto messages = testing::SimulatedMessages(60.0);
  testing::StreamAll(&server, "live", messages);
  const pb::MapResponse map = testing::WaitApplied(&server, "live", messages.size());
  const auto events = reading.get();
  const double read_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(status, 200);
  ASSERT_GE(events.size(), 3u);
  EXPECT_EQ(events[0].name, "session");
  std::map<int64_t, json> landmarks;
  uint64_t applied = 0;
  int updates = 0, stats = 0;
  bool first = true;
  for (const auto& event : events) {
    const json data = json::parse(event.data);
    if (event.name == "stats") ++stats;
    if (event.name != "update") continue;
    EXPECT_EQ(data["snapshot"].get<bool>(), first) << "only the first update is the whole map";
    first = false;
    if (data["snapshot"].get<bool>()) landmarks.clear();
    for (const auto& id : data["removed"]) landmarks.erase(id.get<int64_t>());
    for (const auto& landmark : data["landmarks"]) landmarks[landmark["id"]] = landmark;
    EXPECT_GE(data["applied"].get<uint64_t>(), applied);
    applied = data["applied"];
    ++updates;
  }
  if (rate_hz == 0.0) {
    EXPECT_GT(updates, 10);
  } else {  // The bucket: two at once, then the rate.
    EXPECT_GE(updates, 2);
    EXPECT_LE(updates, 2 + static_cast<int>(std::ceil(rate_hz * read_s))) << read_s << " s";
  }
  EXPECT_GT(stats, 0);
  EXPECT_EQ(applied, messages.size());
  ASSERT_EQ(static_cast<int>(landmarks.size()), map.landmarks_size());
  for (const auto& landmark : map.landmarks()) {
    ASSERT_TRUE(landmarks.count(landmark.id())) << landmark.id();
    EXPECT_EQ(landmarks[landmark.id()]["x"], landmark.x());
  }
  // A session that is not there: an HTTP status before any event.
  const auto none = testing::ReadEvents(viewer.port(), "/api/sessions/none/events", 1,
                                        std::chrono::seconds(2), &status);
  EXPECT_EQ(status, 404);
}

INSTANTIATE_TEST_SUITE_P(EveryUpdateAndThirtyASecond, WebViewerRateTest,
                         ::testing::Values(0.0, 30.0));

// rsp-map trajectory: any session's trajectory as a TUM file, through the real binary.
TEST(ExportsTest, RspMapWritesASessionsTrajectoryAsTum) {
  testing::TestServer server;
  ASSERT_TRUE(server.Create("tum").ok());
  const auto messages = testing::SimulatedMessages(10.0);
  testing::StreamAll(&server, "tum", messages);
  testing::WaitApplied(&server, "tum", messages.size());
  std::vector<pb::TimedPose> poses;
  ASSERT_TRUE(server.client()->GetTrajectory("tum", &poses).ok());
  testing::ScratchDir scratch("rsp_map_tum");
  const std::string out = scratch.path() + "/tum.txt";
  testing::ChildProcess map({RSP_MAP_BINARY, "trajectory", "--server", server.address(),
                             "--session", "tum", "--out", out},
                            SIGKILL, scratch.path() + "/log");
  const auto exit = map.WaitFor(std::chrono::seconds(30));
  ASSERT_TRUE(exit.has_value());
  EXPECT_EQ(*exit, 0) << testing::ReadFile(scratch.path() + "/log");
  EXPECT_EQ(testing::ReadFile(out), clients::TrajectoryToTum(poses));
  EXPECT_EQ(Lines(testing::ReadFile(out)), static_cast<int>(poses.size()));

  testing::ChildProcess missing({RSP_MAP_BINARY, "trajectory", "--server", server.address(),
                                 "--session", "nobody", "--out", out},
                                SIGKILL, scratch.path() + "/log2");
  const auto failed = missing.WaitFor(std::chrono::seconds(30));
  ASSERT_TRUE(failed.has_value());
  EXPECT_NE(*failed, 0);
  EXPECT_NE(testing::ReadFile(scratch.path() + "/log2").find("nobody"), std::string::npos);
}

// A smoother's revisions reach the page's stream, and the trajectory read from the revised
// index on is the server's revised trajectory.
TEST(WebViewerTest, ASmoothersRevisionsReachTheEventStream) {
  testing::TestServer server;
  core::PipelineOptions options = core::DefaultPipelineOptions(core::CaseStudyOne());
  options.algorithm = core::Algorithm::kSmoother;
  ASSERT_TRUE(server.Create("smooth", nullptr, options).ok());
  WebViewer viewer(server.address(), {}, /*max_update_rate_hz=*/0.0);  // Every revision.
  int status = 0;
  auto reading = std::async(std::launch::async, [&] {
    return testing::ReadEvents(viewer.port(), "/api/sessions/smooth/events", 100000,
                               std::chrono::seconds(4), &status);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto messages = testing::SimulatedMessages(30.0);
  testing::StreamAll(&server, "smooth", messages);
  testing::WaitApplied(&server, "smooth", messages.size());
  uint64_t revised_from = 0;
  int revisions = 0;
  for (const auto& event : reading.get()) {
    if (event.name != "update") continue;
    const json data = json::parse(event.data);
    if (!data.contains("revised_from")) continue;
    revised_from = data["revised_from"];
    ++revisions;
  }
  EXPECT_EQ(status, 200);
  ASSERT_GT(revisions, 10);
  std::vector<pb::TimedPose> poses;
  ASSERT_TRUE(server.client()->GetTrajectory("smooth", &poses, revised_from).ok());
  const json page = Json(HttpRequest(
      viewer.port(), "/api/sessions/smooth/trajectory?from=" + std::to_string(revised_from)));
  ASSERT_EQ(page["poses"].size(), poses.size());
  for (size_t k = 0; k < poses.size(); ++k) {
    EXPECT_EQ(page["poses"][k][1], poses[k].pose().x()) << k;
  }
}

// One metric's value from the text format: `name{labels} value`.
double Metric(const std::string& text, const std::string& series) {
  const size_t at = text.find("\n" + series + " ");
  if (at == std::string::npos) return -1.0;
  return std::stod(text.substr(at + series.size() + 2));
}

TEST(MetricsTest, ServesPrometheusTextForEverySessionAndTheProcess) {
  server::ServerOptions options;
  options.metrics_listen = "127.0.0.1:0";
  testing::TestServer server(options);
  const int port = server.server()->metrics_port();
  ASSERT_GT(port, 0);
  ASSERT_TRUE(server.Create("m1").ok());
  ASSERT_TRUE(server.Create("m2").ok());
  const auto messages = testing::SimulatedMessages(20.0);
  testing::StreamAll(&server, "m1", messages);
  testing::WaitApplied(&server, "m1", messages.size());
  const pb::StatsResponse stats = server.Stats("m1");

  const auto response = HttpRequest(port, "/metrics");
  ASSERT_EQ(response.status, 200);
  EXPECT_EQ(response.content_type, "text/plain; version=0.0.4; charset=utf-8");
  const std::string& text = response.body;
  EXPECT_EQ(Metric(text, "rsp_sessions"), 2.0);
  EXPECT_EQ(Metric(text, "rsp_session_applied_messages_total{session=\"m1\"}"),
            static_cast<double>(messages.size()));
  EXPECT_EQ(Metric(text, "rsp_session_applied_messages_total{session=\"m2\"}"), 0.0);
  EXPECT_EQ(Metric(text, "rsp_session_queue_capacity{session=\"m1\"}"), stats.queue_capacity());
  EXPECT_EQ(Metric(text, "rsp_session_health{session=\"m1\",state=\"consistent\"}"), 1.0);
  EXPECT_EQ(Metric(text, "rsp_session_health{session=\"m1\",state=\"diverged\"}"), 0.0);
  EXPECT_NE(text.find("# TYPE rsp_stage_duration_seconds histogram\n"), std::string::npos);
  // The histogram: cumulative buckets, the last (+Inf) equal to the count.
  const std::string labels = "session=\"m1\",stage=\"update\"";
  std::regex bucket("rsp_stage_duration_seconds_bucket\\{" + labels + ",le=\"([^\"]+)\"\\} (\\S+)");
  double previous = 0.0, last = -1.0;
  int buckets = 0;
  for (std::sregex_iterator it(text.begin(), text.end(), bucket), end; it != end; ++it) {
    const double count = std::stod((*it)[2]);
    EXPECT_GE(count, previous);
    previous = count;
    last = (*it)[1] == "+Inf" ? count : last;
    ++buckets;
  }
  EXPECT_EQ(buckets, 11);
  const double count = Metric(text, "rsp_stage_duration_seconds_count{" + labels + "}");
  EXPECT_GT(count, 0.0);
  EXPECT_EQ(last, count);
  EXPECT_GT(Metric(text, "process_resident_memory_bytes"), 1e6);
  EXPECT_GT(Metric(text, "process_cpu_seconds_total"), 0.0);
  EXPECT_GT(Metric(text, "process_open_fds"), 3.0);
  EXPECT_EQ(HttpRequest(port, "/").status, 404);

  server::ServerOptions exposed;
  exposed.metrics_listen = "0.0.0.0:0";
  const core::Status refused = exposed.Validate();
  EXPECT_EQ(refused.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("--insecure"), std::string::npos) << refused.message();
}

// The page in a real browser: the simulated robot streams Case Study One through the bridge
// while headless chromium shows the session; the drawn map must be GetMap's.
TEST(BrowserTest, TheViewerDrawsTheLiveSessionAsTheServerHasIt) {
  testing::TestServer server;
  WebViewer viewer(server.address());
  core::Scenario scenario = core::CaseStudyOne();
  scenario.laps = 2;  // About 14 s at six times real time: still live on a loaded machine.
  clients::PlayerSimOptions sim;
  sim.speed = 6.0;  // Real time would take 80 s; six times is still a live robot.
  std::unique_ptr<clients::PlayerSimServer> robot;
  ASSERT_TRUE(clients::PlayerSimServer::Start(
                  sim, [&] { return clients::MakeSimulatorSource(scenario, {}, 3); }, &robot)
                  .ok());
  clients::BridgeOptions bridge;
  bridge.player_port = robot->port();
  bridge.server = server.address();
  bridge.session_id = "browser";
  ASSERT_TRUE(proto::LoadConfigFile(
                  std::string(RSP_SOURCE_DIR) + "/configs/pioneer_hokuyo.textproto", &bridge.config)
                  .ok());
  bridge.config.mutable_laser()->clear_robot_t_sensor();  // Player's laser geometry.
  bridge.initial_x = scenario.initial_pose.x;
  bridge.initial_y = scenario.initial_pose.y;

  testing::ScratchDir scratch("rsp_browser_test");
  testing::HeadlessChromium browser;
  std::string error;
  ASSERT_TRUE(browser.Start(scratch.path(), 1280, 800, &error)) << error;

  clients::BridgeReport report;
  auto streaming =
      std::async(std::launch::async, [&] { return clients::RunBridge(bridge, &report); });
  for (int k = 0; k < 100 && !server.Map("browser").has_pose(); ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(browser.Navigate(viewer.url("/#session=browser")));
  ASSERT_TRUE(
      browser.WaitFor("document.querySelectorAll('#landmarks .landmark').length > 0 && "
                      "document.getElementById('robot-0')",
                      std::chrono::seconds(30)))
      << browser.Evaluate("document.getElementById('message').textContent");
  const std::string folder = RSP_SCREENSHOT_DIR;
  std::filesystem::create_directories(folder);
  const auto robot_at = [&] {
    return browser.Evaluate(
        "(() => { const r = document.getElementById('robot-0');"
        " return [Number(r.dataset.x), Number(r.dataset.y)]; })()");
  };
  const json before = robot_at();
  ASSERT_TRUE(browser.Screenshot(folder + "/viewer-live-1.png"));
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const json after = robot_at();
  ASSERT_TRUE(browser.Screenshot(folder + "/viewer-live-2.png"));
  ASSERT_TRUE(before.is_array() && after.is_array());
  const double moved = std::hypot(after[0].get<double>() - before[0].get<double>(),
                                  after[1].get<double>() - before[1].get<double>());
  EXPECT_GT(moved, 0.05) << "the robot marker stood still: " << before << " " << after;

  const core::Status streamed = streaming.get();
  ASSERT_TRUE(streamed.ok()) << streamed.message();
  pb::MapResponse map = server.Map("browser");
  // Once the page has what the server applied, it draws exactly GetMap's landmarks.
  ASSERT_TRUE(browser.WaitFor(
      "document.body.dataset.applied === '" + std::to_string(map.applied_messages()) + "'",
      std::chrono::seconds(20)))
      << "page at " << browser.Evaluate("document.body.dataset.applied") << " of "
      << map.applied_messages();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // A last render.
  EXPECT_EQ(browser.Evaluate("document.querySelectorAll('#landmarks .landmark').length"),
            map.total_landmarks());
  EXPECT_EQ(browser.Evaluate("document.getElementById('landmark-count').textContent"),
            std::to_string(map.total_landmarks()));
  EXPECT_EQ(browser.Evaluate("document.getElementById('health-state').textContent"), "CONSISTENT");
  const json stage_rows = browser.Evaluate("document.querySelectorAll('#stages tbody tr').length");
  EXPECT_GE(stage_rows.get<int>(), 4);
  ASSERT_TRUE(browser.Screenshot(folder + "/viewer-final.png"));

  // Zoom: a wheel turn over the map scales the world about the cursor; "fit" scales it back.
  const std::string transform = "document.getElementById('world').getAttribute('transform')";
  const json fitted = browser.Evaluate(transform);
  browser.Evaluate(
      "document.getElementById('map').dispatchEvent(new WheelEvent('wheel', {deltaY: -400, "
      "clientX: 300, clientY: 300, bubbles: true, cancelable: true}))");
  EXPECT_TRUE(browser.WaitFor(transform + " !== " + fitted.dump(), std::chrono::seconds(5)))
      << "the wheel did not zoom: " << fitted;
  browser.Evaluate("document.getElementById('fit').click()");
  EXPECT_TRUE(browser.WaitFor(transform + " === " + fitted.dump(), std::chrono::seconds(5)))
      << "fit did not restore " << fitted << ": " << browser.Evaluate(transform);

  // The list page names the session.
  ASSERT_TRUE(browser.Navigate(viewer.url("/#")));
  EXPECT_TRUE(browser.WaitFor("document.querySelector('tr[data-session=\"browser\"]')",
                              std::chrono::seconds(10)));
  std::cout << "screenshots in " << folder << "\n";
}

// A team session in the browser: every robot drawn where the server has it, each with its own
// trajectory.
TEST(BrowserTest, TheViewerDrawsEveryRobotOfATeam) {
  server::ServerOptions options;
  options.team_wait_ms = static_cast<int>(testing::Scaled(std::chrono::seconds(5)).count());
  testing::TestServer server(options);
  WebViewer viewer(server.address());
  const testing::TeamRun run(10.0);
  {
    grpc::ClientContext context;
    pb::Session session;
    ASSERT_TRUE(server.stub()->CreateSession(&context, run.Request("team"), &session).ok());
  }
  testing::StreamApart(&server, "team", run, 0.0, 1e9);
  testing::ScratchDir scratch("rsp_browser_team_test");
  testing::HeadlessChromium browser;
  std::string error;
  ASSERT_TRUE(browser.Start(scratch.path(), 1280, 800, &error)) << error;
  ASSERT_TRUE(browser.Navigate(viewer.url("/#session=team")));
  ASSERT_TRUE(
      browser.WaitFor("document.getElementById('robot-0') && document.getElementById('robot-1') && "
                      "document.querySelectorAll('#trajectories .trajectory').length === 2",
                      std::chrono::seconds(30)))
      << browser.Evaluate("document.getElementById('robots').innerHTML");
  for (uint32_t r = 0; r < 2; ++r) {
    pb::PoseResponse pose;
    ASSERT_TRUE(server.client()->GetPose("team", r, &pose).ok());
    const json drawn =
        browser.Evaluate("(() => { const r = document.getElementById('robot-" + std::to_string(r) +
                         "'); return [Number(r.dataset.x), Number(r.dataset.y)]; })()");
    ASSERT_TRUE(drawn.is_array());
    EXPECT_NEAR(drawn[0].get<double>(), pose.pose().pose().x(), 1e-6) << "robot " << r;
    EXPECT_NEAR(drawn[1].get<double>(), pose.pose().pose().y(), 1e-6) << "robot " << r;
  }
  const std::string folder = RSP_SCREENSHOT_DIR;
  std::filesystem::create_directories(folder);
  ASSERT_TRUE(browser.Screenshot(folder + "/viewer-team.png"));
}

}  // namespace
}  // namespace rsp::testing
