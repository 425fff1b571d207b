#include "clients/eval/dataset_command.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <thread>

#include "clients/datasets/mrclam.h"
#include "clients/datasets/victoria_park.h"
#include "clients/eval/dataset_experiment.h"
#include "clients/eval/eval_report.h"
#include "clients/eval/extraction_score.h"
#include "clients/lib/link_emulator.h"
#include "core/common/angle.h"
#include "core/motion/motion_model.h"
#include "core/sensor/cylinder_extractor.h"
#include "proto/config_file.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "server/rsp_server.h"

namespace rsp::clients {
namespace {

constexpr char kUsage[] = R"(usage: rsp-eval --dataset NAME --data FOLDER [options]
Streams a recorded dataset through rsp-server (an in-process one on a loopback port unless
--server is given), scores the estimate against the dataset's ground truth and prints a table.

  --dataset NAME         victoria-park (ACFR tree detections, all 7249 scans),
                         victoria-park-raw (raw laser scans 0-1999, the server extracts trees),
                         mrclam (UTIAS MRCLAM; --data is an MRCLAM_DatasetN folder)
  --data FOLDER          the dataset's folder, e.g. ../shared/datasets/victoria_park
  --algorithm NAME       ekf, mpf or fastslam2 (default: the config's)
  --config FILE          session config (text or .json; default: the built-in copy of
                         configs/victoria_park.textproto or configs/mrclam.textproto)
  --robot N|all          mrclam: which robot (default all: five concurrent sessions)
  --association MODE     mrclam: known (barcodes, default), unknown (nearest neighbour) or
                         joint (unknown, joint compatibility)
  --max-scans N          victoria-park: only the first N scans (and their odometry)
  --max-time S           mrclam: only the first S seconds
  --range-model M        mrclam: depth (default: the camera's range is depth along its axis,
                         range = depth / cos(bearing)) or raw (as recorded)
  --range-offset M       mrclam: metres subtracted from every range (default 0.09: robot 1's
                         median error against Vicon with the depth model)
  --particles N          mpf / fastslam2: pose particles
  --filter-seed N        mpf / fastslam2: the filter's seed
  --server HOST:PORT     use this rsp-server
  --link SPEC            through an emulated wireless link, e.g.
                         delay_ms=50,jitter_ms=20,kbps=1000,cut_every_s=30,cut_s=2
  --json FILE            every figure as a flat JSON object
  --out-dir DIR          CSV of trajectories, maps and errors (and PNG plots, see --plot)
  --plot                 with --out-dir: draw PNG plots with scripts/plot_dataset.py
                         (Debian's python3-matplotlib)
  --quiet                no progress lines
  --help                 this text
)";

struct Flags {
  std::map<std::string, std::string> values;
  bool has(const std::string& key) const { return values.count(key) > 0; }
  std::string get(const std::string& key, const std::string& fallback = "") const {
    const auto it = values.find(key);
    return it == values.end() ? fallback : it->second;
  }
};

// One dataset run: what was streamed, what came back, and its scores.
struct RunResult {
  Dataset dataset;
  DatasetRun run;
  Trajectory dead_reckoning;
  std::optional<GpsScore> gps, gps_dead_reckoning;
  std::optional<TruthScore> truth, truth_dead_reckoning;
  std::optional<LandmarkScore> landmarks;
  core::Status status;
};

void Score(RunResult* result) {
  const Dataset& d = result->dataset;
  if (!d.gps.empty()) {
    const auto glitch = FlagGpsGlitches(d.gps);
    result->gps = ScoreAgainstGps(result->run.trajectory, d.robot_T_reference, d.gps, glitch,
                                  kMaxEstimateGapS);
    result->gps_dead_reckoning = ScoreAgainstGps(result->dead_reckoning, d.robot_T_reference, d.gps,
                                                 glitch, kMaxEstimateGapS);
  }
  if (!d.truth.empty()) {
    result->truth = ScoreAgainstTruth(result->run.trajectory, d.truth, kMaxEstimateGapS);
    result->truth_dead_reckoning =
        ScoreAgainstTruth(result->dead_reckoning, d.truth, kMaxEstimateGapS);
  }
  if (!d.landmark_truth.empty()) {
    // Identities are checked on the data (sightings placed with the Vicon poses), not on the
    // estimate: a distorted map must not make up a swap.
    const IdentitySwaps swaps =
        FindSwappedIdentities(SightedLandmarkPositions(d), d.landmark_truth);
    result->landmarks = ScoreLandmarks(result->run.landmarks, d.landmark_truth, swaps);
  }
}

void AddRunRows(const RunResult& r, const std::string& prefix, std::vector<ReportRow>* rows) {
  auto add = [&](const std::string& key, const std::string& text, bool numeric = true) {
    rows->push_back({prefix + key, text, numeric});
  };
  const auto& stats = r.run.stats;
  int confirmed = 0, tentative = 0;
  for (const auto& landmark : r.run.landmarks) {
    (landmark.status == core::LandmarkStatus::kConfirmed ? confirmed : tentative)++;
  }
  add("session_id", r.run.session_id, false);
  add("initial_pose",
      FormatFixed(r.dataset.initial_pose.x, 3) + " " + FormatFixed(r.dataset.initial_pose.y, 3) +
          " " + FormatFixed(core::RadToDeg(r.dataset.initial_pose.theta), 3) + " deg",
      false);
  add("initial_pose_method", r.dataset.initial_pose_method, false);
  if (!r.dataset.observation_model.empty()) {
    add("observation_model", r.dataset.observation_model, false);
  }
  add("messages", std::to_string(r.run.messages));
  add("scans", std::to_string(stats.scans()));
  add("observations", std::to_string(stats.observations()));
  add("rejected_messages", std::to_string(stats.rejected_messages()));
  add("matched_observations", std::to_string(stats.matched_observations()));
  if (!r.run.first_rejection.empty()) add("first_rejection", r.run.first_rejection, false);
  add("duration_s", FormatFixed(r.dataset.duration_s, 1));
  add("wall_time_s", FormatFixed(r.run.wall_time_s, 2));
  add("realtime_factor", FormatFixed(r.dataset.duration_s / std::max(1e-9, r.run.wall_time_s), 1));
  add("landmarks", std::to_string(confirmed));
  add("tentative_landmarks", std::to_string(tentative));
  add("trajectory_poses", std::to_string(r.run.trajectory.size()));
  if (r.gps) {
    add("gps_fixes", std::to_string(r.gps->fixes));
    add("gps_fixes_scored", std::to_string(r.gps->fixes_scored));
    add("gps_glitches", std::to_string(r.gps->glitches));
    add("gps_rmse_m", FormatFixed(r.gps->rmse_m, 3));
    add("gps_rmse_without_glitches_m", FormatFixed(r.gps->rmse_without_glitches_m, 3));
    add("gps_mean_error_m", FormatFixed(r.gps->mean_error_m, 3));
    add("gps_max_error_m", FormatFixed(r.gps->max_error_m, 3));
    add("gps_rmse_after_rigid_fit_m", FormatFixed(r.gps->rmse_after_rigid_fit_m, 3));
    add("gps_rigid_fit_rotation_deg",
        FormatFixed(core::RadToDeg(r.gps->rigid_fit_rotation_rad), 2));
    add("dead_reckoning_gps_rmse_m", FormatFixed(r.gps_dead_reckoning->rmse_without_glitches_m, 3));
  }
  if (r.truth) {
    add("truth_samples", std::to_string(r.truth->samples));
    add("ate_rmse_m", FormatFixed(r.truth->ate_rmse_m, 4));
    add("max_position_error_m", FormatFixed(r.truth->max_error_m, 4));
    add("final_position_error_m", FormatFixed(r.truth->final_error_m, 4));
    add("heading_rmse_deg", FormatFixed(r.truth->heading_rmse_deg, 3));
    add("dead_reckoning_ate_rmse_m", FormatFixed(r.truth_dead_reckoning->ate_rmse_m, 4));
  }
  if (r.landmarks) {
    const auto& l = *r.landmarks;
    add("landmarks_scored", std::to_string(l.scored));
    add("landmarks_doubled", std::to_string(l.doubled));
    add("landmarks_unlabelled", std::to_string(l.unlabelled));
    add("landmark_rmse_vicon_m", FormatFixed(l.rmse_m, 4));
    add("landmark_rmse_m", FormatFixed(l.rmse_fitted_m, 4));
    add("landmark_max_error_m", FormatFixed(l.max_fitted_error_m, 4));
    std::string swaps;
    for (const auto& [a, b] : l.swapped_identities) {
      swaps += (swaps.empty() ? "" : " ") + std::to_string(a) + "<->" + std::to_string(b);
    }
    add("landmark_identity_swaps", swaps.empty() ? "none" : swaps, false);
  }
  for (const auto& stage : stats.stages()) {
    add(stage.stage() + "_mean_ms", FormatFixed(stage.mean_ms(), 4));
  }
  add("bytes_sent", std::to_string(r.run.bytes_sent));
  add("stream_reconnects", std::to_string(r.run.stream_reconnects));
  add("watcher_updates", std::to_string(r.run.watcher_updates));
  add("watcher_reconnects", std::to_string(r.run.watcher_reconnects));
  add("watcher_conflated_updates", std::to_string(r.run.watcher_conflated));
}

core::Status WriteCsvs(const RunResult& r, const std::string& dir, const std::string& name) {
  const std::string base = dir + "/" + name;
  {
    std::ofstream file(base + "_trajectory.csv");
    file << "time_s,slam_x,slam_y,slam_theta,ref_x,ref_y\n";
    for (const auto& [t, pose] : r.run.trajectory) {
      const Eigen::Vector2d ref = pose.TransformPoint(r.dataset.robot_T_reference.translation());
      file << FormatFixed(t, 3) << ',' << pose.x << ',' << pose.y << ',' << pose.theta << ','
           << ref.x() << ',' << ref.y() << '\n';
    }
    if (!file) return core::Status::NotFound("cannot write " + base + "_trajectory.csv");
  }
  {
    std::ofstream file(base + "_dead_reckoning.csv");
    file << "time_s,x,y,theta,ref_x,ref_y\n";
    for (size_t i = 0; i < r.dead_reckoning.size(); i += 4) {  // Plenty for a plot.
      const auto& [t, pose] = r.dead_reckoning[i];
      const Eigen::Vector2d ref = pose.TransformPoint(r.dataset.robot_T_reference.translation());
      file << FormatFixed(t, 3) << ',' << pose.x << ',' << pose.y << ',' << pose.theta << ','
           << ref.x() << ',' << ref.y() << '\n';
    }
  }
  {
    std::ofstream file(base + "_map.csv");
    file << "id,known_id,status,x,y,var_x,cov_xy,var_y,sightings\n";
    for (const auto& l : r.run.landmarks) {
      file << l.id << ',' << l.known_id << ','
           << (l.status == core::LandmarkStatus::kConfirmed ? "confirmed" : "tentative") << ','
           << l.position.x() << ',' << l.position.y() << ',' << l.covariance(0, 0) << ','
           << l.covariance(0, 1) << ',' << l.covariance(1, 1) << ',' << l.sightings << '\n';
    }
  }
  {
    // The ground truth, and the error of SLAM and dead reckoning over time.
    std::ofstream truth(base + "_truth.csv"), errors(base + "_errors.csv");
    truth << "time_s,x,y\n";
    errors << "time_s,slam_error_m,dead_reckoning_error_m\n";
    auto row = [&](double t, const Eigen::Vector2d& p) {
      truth << FormatFixed(t, 3) << ',' << p.x() << ',' << p.y() << '\n';
      const auto slam = InterpolatePose(r.run.trajectory, t, kMaxEstimateGapS);
      const auto dr = InterpolatePose(r.dead_reckoning, t, kMaxEstimateGapS);
      if (!slam || !dr) return;
      const Eigen::Vector2d offset = r.dataset.robot_T_reference.translation();
      errors << FormatFixed(t, 3) << ',' << (slam->TransformPoint(offset) - p).norm() << ','
             << (dr->TransformPoint(offset) - p).norm() << '\n';
    };
    for (const auto& fix : r.dataset.gps) row(fix.time, fix.position);
    for (size_t i = 0; i < r.dataset.truth.size(); i += 10) {  // 5 Hz of the 50 Hz Vicon.
      row(r.dataset.truth[i].time, r.dataset.truth[i].pose.translation());
    }
  }
  if (!r.dataset.landmark_truth.empty()) {
    std::ofstream file(base + "_landmark_truth.csv");
    file << "known_id,x,y\n";
    for (const auto& [id, p] : r.dataset.landmark_truth) {
      file << id << ',' << p.x() << ',' << p.y() << '\n';
    }
  }
  return core::Status::Ok();
}

// Ours and the reference's detections, scan by scan, in the sensor frame: what a person looks
// at to see which of ours the reference has not (and which of its we missed).
core::Status WriteDetectionsCsv(const Dataset& dataset,
                                const std::vector<core::ObservationSet>& ours,
                                const ExtractionScore& score, const std::string& path) {
  std::ofstream file(path);
  file << "scan,source,range_m,bearing_rad,diameter_m,matched\n";
  for (size_t scan = 0; scan < ours.size(); ++scan) {
    const auto& set = ours[scan].observations;
    for (size_t i = 0; i < set.size(); ++i) {
      const bool matched = scan < score.matched_ours.size() && score.matched_ours[scan][i];
      file << scan << ",ours," << set[i].range << ',' << set[i].bearing << ',' << set[i].diameter
           << ',' << (matched ? 1 : 0) << '\n';
    }
    if (scan >= dataset.reference_detections.size()) continue;
    for (const auto& z : dataset.reference_detections[scan].observations) {
      file << scan << ",reference," << z.range << ',' << z.bearing << ',' << z.diameter << ",\n";
    }
  }
  if (!file) return core::Status::NotFound("cannot write " + path);
  return core::Status::Ok();
}

}  // namespace

int RunDatasetEvalCommand(const std::vector<std::string>& args, std::ostream& out,
                          std::ostream& err) {
  Flags flags;
  static const char* kValued[] = {
      "--dataset",   "--data",     "--algorithm",   "--config",      "--robot",  "--association",
      "--max-scans", "--max-time", "--particles",   "--filter-seed", "--server", "--link",
      "--json",      "--out-dir",  "--range-model", "--range-offset"};
  for (size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--help" || args[i] == "-h") {
      out << kUsage;
      return 0;
    }
    if (args[i] == "--plot" || args[i] == "--quiet") {
      flags.values[args[i]] = "1";
      continue;
    }
    if (std::find(std::begin(kValued), std::end(kValued), args[i]) == std::end(kValued)) {
      err << "rsp-eval: unknown option '" << args[i] << "' with --dataset\n" << kUsage;
      return 2;
    }
    if (i + 1 >= args.size()) {
      err << "rsp-eval: option " << args[i] << " needs a value\n";
      return 2;
    }
    flags.values[args[i]] = args[i + 1];
    ++i;
  }
  for (const char* flag : {"--max-scans", "--max-time", "--particles", "--filter-seed"}) {
    if (flags.has(flag) && !ParseNumber(flags.get(flag))) {
      err << "rsp-eval: " << flag << " needs a number, got '" << flags.get(flag) << "'\n";
      return 2;
    }
  }
  const std::string name = flags.get("--dataset");
  const bool mrclam = name == "mrclam";
  if (name != "victoria-park" && name != "victoria-park-raw" && !mrclam) {
    err << "rsp-eval: unknown dataset '" << name
        << "' (victoria-park, victoria-park-raw, mrclam)\n";
    return 2;
  }
  if (!flags.has("--data")) {
    err << "rsp-eval: --dataset needs --data FOLDER\n";
    return 2;
  }
  if (flags.has("--out-dir")) {  // Made before the run, so that a long run cannot fail at its end.
    std::error_code error;
    std::filesystem::create_directories(flags.get("--out-dir"), error);
    if (error) {
      err << "rsp-eval: cannot make " << flags.get("--out-dir") << ": " << error.message() << "\n";
      return 1;
    }
  }

  // The session config: a file, or the built-in copy of the shipped one.
  pb::SessionConfig config;
  core::Status status =
      flags.has("--config")
          ? proto::LoadConfigFile(flags.get("--config"), &config)
          : proto::ParseConfigText(EmbeddedConfig(mrclam ? "mrclam" : "victoria_park"), &config);
  if (!status.ok()) {
    err << "rsp-eval: config: " << status.message() << "\n";
    return 2;
  }
  std::optional<core::Algorithm> algorithm;
  if (flags.has("--algorithm")) {
    algorithm = core::ParseAlgorithm(flags.get("--algorithm"));
    if (!algorithm) {
      err << "rsp-eval: unknown algorithm '" << flags.get("--algorithm") << "'\n";
      return 2;
    }
  }
  if (flags.has("--particles")) {
    config.mutable_particles()->set_pose_particles(
        static_cast<int>(*ParseNumber(flags.get("--particles"))));
  }
  if (flags.has("--filter-seed")) {
    config.set_seed(static_cast<uint64_t>(*ParseNumber(flags.get("--filter-seed"))));
  }
  const std::string association = flags.get("--association", "known");
  if (association != "known" && association != "unknown" && association != "joint") {
    err << "rsp-eval: --association is known, unknown or joint, got '" << association << "'\n";
    return 2;
  }
  if (mrclam && association != "known") {
    config.mutable_association()->set_mode(association == "joint"
                                               ? pb::ASSOCIATION_JOINT_COMPATIBILITY
                                               : pb::ASSOCIATION_NEAREST_NEIGHBOUR);
  }
  core::PipelineOptions options;
  status = proto::FromProto(config, &options);
  if (!status.ok()) {
    err << "rsp-eval: config: " << status.message() << "\n";
    return 2;
  }
  if (algorithm) {  // Through the options: the config's one conversion.
    options.algorithm = *algorithm;
    proto::ToProto(options, &config);
  }

  const std::string range_model = flags.get("--range-model", "depth");
  if (range_model != "depth" && range_model != "raw") {
    err << "rsp-eval: --range-model is depth or raw, got '" << range_model << "'\n";
    return 2;
  }
  std::optional<double> range_offset;
  if (flags.has("--range-offset")) {
    range_offset = ParseNumber(flags.get("--range-offset"));
    if (!range_offset || !std::isfinite(*range_offset)) {
      err << "rsp-eval: --range-offset is metres, got '" << flags.get("--range-offset") << "'\n";
      return 2;
    }
  }

  // The datasets to run: one, or MRCLAM's robots side by side.
  std::vector<int> robots = {0};
  if (mrclam) {
    const std::string robot = flags.get("--robot", "all");
    if (robot == "all") {
      robots = {1, 2, 3, 4, 5};
    } else if (auto n = ParseNumber(robot); n && *n >= 1 && *n <= 5 && *n == static_cast<int>(*n)) {
      robots = {static_cast<int>(*n)};
    } else {
      err << "rsp-eval: --robot is 1 to 5 or all, got '" << robot << "'\n";
      return 2;
    }
  }
  std::vector<RunResult> results(robots.size());
  for (size_t i = 0; i < robots.size(); ++i) {
    if (mrclam) {
      MrclamOptions reader;
      reader.robot = robots[i];
      reader.max_time_s = flags.has("--max-time") ? *ParseNumber(flags.get("--max-time")) : -1.0;
      reader.range_is_depth = range_model == "depth";
      if (range_offset) reader.range_offset_m = *range_offset;
      status = ReadMrclam(flags.get("--data"), reader, &results[i].dataset);
    } else {
      VictoriaParkOptions reader;
      reader.raw_scans = name == "victoria-park-raw";
      reader.max_scans =
          flags.has("--max-scans") ? static_cast<int>(*ParseNumber(flags.get("--max-scans"))) : -1;
      reader.vehicle = options.motion.ackermann;
      reader.robot_T_laser = options.laser.robot_T_sensor;
      status = ReadVictoriaPark(flags.get("--data"), reader, &results[i].dataset);
    }
    if (!status.ok()) {
      err << "rsp-eval: " << status.message() << "\n";
      return 1;
    }
    results[i].dead_reckoning =
        DeadReckon(results[i].dataset.messages, results[i].dataset.initial_pose,
                   *core::MakeMotionModel(options.motion));
  }

  // The server, and the link to it.
  std::unique_ptr<server::RspServer> local_server;
  std::string address = flags.get("--server");
  if (address.empty()) {
    server::ServerOptions server_options;
    server_options.listen = "127.0.0.1:0";
    status = server::RspServer::Start(server_options, &local_server);
    if (!status.ok()) {
      err << "rsp-eval: starting the in-process server: " << status.message() << "\n";
      return 1;
    }
    address = "127.0.0.1:" + std::to_string(local_server->port());
  }
  std::unique_ptr<LinkEmulator> link;
  if (flags.has("--link")) {
    LinkOptions link_options;
    status = ParseLinkSpec(flags.get("--link"), &link_options);
    const size_t colon = address.rfind(':');
    const double port =
        colon == std::string::npos ? 0.0 : ParseNumber(address.substr(colon + 1)).value_or(0.0);
    if (status.ok() && !(port >= 1.0 && port <= 65535.0)) {
      status = core::Status::InvalidArgument("--link needs --server as HOST:PORT, got '" + address +
                                             "'");
    }
    if (status.ok()) {
      status = LinkEmulator::Start(link_options, address.substr(0, colon),
                                   static_cast<uint16_t>(port), &link);
    }
    if (!status.ok()) {
      err << "rsp-eval: " << status.message() << "\n";
      return 2;
    }
    address = "127.0.0.1:" + std::to_string(link->port());
  }

  // Run (concurrently when several), with a progress line now and then.
  const bool quiet = flags.has("--quiet");
  std::mutex progress_mutex;
  std::vector<std::thread> threads;
  for (auto& result : results) {
    threads.emplace_back([&, r = &result] {
      DatasetRunOptions run_options;
      run_options.server = address;
      run_options.config = config;
      const double start = r->dataset.messages.front().time();
      if (!quiet) {
        run_options.on_progress = [&, r, start](double t) {
          std::lock_guard<std::mutex> lock(progress_mutex);
          err << "rsp-eval: " << r->dataset.name << " "
              << FormatFixed(100.0 * (t - start) / r->dataset.duration_s, 0) << "% ("
              << FormatFixed(t - start, 0) << " of " << FormatFixed(r->dataset.duration_s, 0)
              << " s)\n";
        };
      }
      r->status = RunDatasetThroughServer(r->dataset, run_options, &r->run);
      if (r->status.ok()) Score(r);
    });
  }
  for (auto& thread : threads) thread.join();
  for (const auto& result : results) {
    if (!result.status.ok()) {
      err << "rsp-eval: " << result.dataset.name << ": " << result.status.message() << "\n";
      return 1;
    }
  }

  std::vector<ReportRow> rows = {
      {"dataset", name, false},
      {"algorithm", core::AlgorithmName(options.algorithm), false},
      {"association", core::AssociationModeName(options.association.mode), false},
      {"server", flags.has("--server") ? address : "in-process", false}};
  if (results.size() == 1) {
    AddRunRows(results[0], "", &rows);
  } else {
    double worst_ate = 0.0, worst_landmarks = 0.0, wall = 0.0;
    for (const auto& r : results) {
      AddRunRows(r, r.dataset.name.substr(r.dataset.name.find("robot")) + "_", &rows);
      worst_ate = std::max(worst_ate, r.truth->ate_rmse_m);
      worst_landmarks = std::max(worst_landmarks, r.landmarks->rmse_fitted_m);
      wall = std::max(wall, r.run.wall_time_s);
    }
    rows.push_back({"robots", std::to_string(results.size())});
    rows.push_back({"max_ate_rmse_m", FormatFixed(worst_ate, 4)});
    rows.push_back({"max_landmark_rmse_m", FormatFixed(worst_landmarks, 4)});
    rows.push_back({"concurrent_wall_time_s", FormatFixed(wall, 2)});
  }
  std::vector<core::ObservationSet> detections;
  ExtractionScore extraction;
  if (name == "victoria-park-raw") {
    status = ScoreOwnExtraction(results[0].dataset, options, &detections, &extraction);
    if (!status.ok()) {
      err << "rsp-eval: extraction: " << status.message() << "\n";
      return 1;
    }
    rows.push_back({"extraction_detections", std::to_string(extraction.detections)});
    rows.push_back({"extraction_reference_detections", std::to_string(extraction.reference)});
    rows.push_back({"extraction_max_range_m", FormatFixed(options.laser.max_range_m, 1)});
    rows.push_back({"extraction_recall", FormatFixed(extraction.recall, 4)});
    rows.push_back({"extraction_precision", FormatFixed(extraction.precision, 4)});
    rows.push_back({"extraction_mean_offset_m", FormatFixed(extraction.mean_offset_m, 3)});
  }
  if (link) {
    const LinkStats stats = link->stats();
    rows.push_back({"link", flags.get("--link"), false});
    rows.push_back({"link_connections", std::to_string(stats.connections)});
    rows.push_back({"link_refused_connections", std::to_string(stats.refused)});
    rows.push_back({"link_cuts", std::to_string(stats.cuts)});
    rows.push_back({"link_bytes_up", std::to_string(stats.bytes_up)});
    rows.push_back({"link_bytes_down", std::to_string(stats.bytes_down)});
  }
  out << "RSP dataset evaluation\n";
  PrintReport(rows, out);
  if (flags.has("--json")) {
    std::ofstream file(flags.get("--json"));
    WriteJson(rows, file);
    if (!file) {
      err << "rsp-eval: cannot write " << flags.get("--json") << "\n";
      return 1;
    }
  }
  if (flags.has("--out-dir")) {
    const std::string dir = flags.get("--out-dir");
    for (const auto& r : results) {
      status = WriteCsvs(r, dir, r.dataset.name);
      if (!status.ok()) {
        err << "rsp-eval: " << status.message() << "\n";
        return 1;
      }
    }
    if (!detections.empty()) {
      status = WriteDetectionsCsv(results[0].dataset, detections, extraction,
                                  dir + "/" + name + "_detections.csv");
      if (!status.ok()) {
        err << "rsp-eval: " << status.message() << "\n";
        return 1;
      }
    }
    out << "CSV written to " << dir << "\n";
    if (flags.has("--plot")) {
      std::string command = "/usr/bin/python3 '" RSP_PLOT_SCRIPT "' '" + dir + "'";
      for (const auto& r : results) command += " " + r.dataset.name;
      if (std::system(command.c_str()) != 0) {
        err << "rsp-eval: plotting failed (" << command << ")\n";
        return 1;
      }
    }
  }
  return 0;
}

}  // namespace rsp::clients
