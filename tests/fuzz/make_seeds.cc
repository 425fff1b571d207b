// Writes the fuzzers' seed corpora (tests/fuzz/corpus/<target>/): one small valid input of
// each kind, from the same encoders and simulator the service uses. Run from the build tree:
//   build-fuzz/tests/fuzz/make_seeds tests/fuzz/corpus
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "clients/player/player_log.h"
#include "clients/player/player_messages.h"
#include "clients/player/player_sim_server.h"
#include "core/eval/experiment.h"
#include "core/sim/simulator.h"
#include "proto/conversion.h"
#include "server/session/session.h"
#include "server/storage/journal_file.h"

namespace {

using namespace rsp;

void Write(const std::string& path, const std::string& bytes) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  std::ofstream(path, std::ios::binary) << bytes;
}

std::string Frame(uint16_t interface, uint8_t type, uint8_t subtype,
                  const std::vector<uint8_t>& payload) {
  clients::MessageHeader header;
  header.address.interface = interface;
  header.type = type;
  header.subtype = subtype;
  header.timestamp = 1.7e9;
  header.size = static_cast<uint32_t>(payload.size());
  const auto head = clients::EncodeHeader(header);
  return std::string(head.begin(), head.end()) + std::string(payload.begin(), payload.end());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_seeds CORPUS_DIR\n";
    return 2;
  }
  const std::string dir = argv[1];
  // Sensor messages: 0.3 s of Case Study One (odometry and scans), a control, an observation set.
  core::Scenario scenario = core::CaseStudyOne();
  core::Simulator simulator(scenario, {}, 1);
  std::string stream;
  {
    google::protobuf::io::StringOutputStream out(&stream);
    google::protobuf::io::CodedOutputStream coded(&out);
    auto put = [&](const v1::SensorMessage& message) {
      coded.WriteVarint32(static_cast<uint32_t>(message.ByteSizeLong()));
      message.SerializeToCodedStream(&coded);
    };
    core::SimulationStep step;
    for (int k = 0; k < 30 && simulator.Next(&step); ++k) {
      put(proto::ToProto(0, step.odometry));
      if (step.scan) put(proto::ToProto(0, *step.scan));
    }
    core::RangeBearing z;
    z.range = 0.5;
    z.bearing = 0.1;
    z.covariance = Eigen::Matrix2d::Identity() * 1e-4;
    put(proto::ToProto(0, core::ObservationSet{0.31, {z}}));
    put(proto::ToProto(0, core::ControlInput{0.32, {0.1, 0.0}}));
  }
  Write(dir + "/fuzz_sensor_messages/sim", stream);

  // Player frames.
  auto source = clients::MakeSimulatorSource(scenario, {}, 1);
  clients::SourceMessage message;
  while (source->Next(&message) && message.interface != clients::kInterfaceLaser) {
  }
  Write(dir + "/fuzz_player_frames/laser",
        Frame(clients::kInterfaceLaser, clients::kData, clients::kLaserDataScan, message.payload));
  Write(dir + "/fuzz_player_frames/position2d",
        Frame(clients::kInterfacePosition2d, clients::kData, clients::kPosition2dDataState,
              clients::EncodePosition2dState({})));
  Write(dir + "/fuzz_player_frames/geometry",
        Frame(clients::kInterfaceLaser, clients::kResponseAck, clients::kRequestGetGeometry,
              clients::EncodeGeometry(source->geometry(clients::kInterfaceLaser))));
  Write(dir + "/fuzz_player_frames/ranger_config",
        Frame(clients::kInterfaceRanger, clients::kResponseAck, clients::kRangerRequestGetConfig,
              clients::EncodeRangerConfig(source->ranger_config())));
  Write(dir + "/fuzz_player_frames/ranges",
        Frame(clients::kInterfaceRanger, clients::kData, clients::kRangerDataRange,
              clients::EncodeRangerRanges({1.0, 2.0, 3.0})));
  clients::DeviceRequest device;
  device.address.interface = clients::kInterfaceLaser;
  device.access = clients::kAccessOpen;
  device.driver_name = "readlog";
  Write(dir + "/fuzz_player_frames/device",
        Frame(clients::kInterfacePlayer, clients::kResponseAck, clients::kPlayerRequestDevice,
              clients::EncodeDeviceRequest(device)));

  // A writelog: a few odometry and laser lines.
  std::ostringstream log;
  {
    clients::PlayerLogWriter writer(&log, "3.1.1");
    auto log_source = clients::MakeSimulatorSource(scenario, {}, 1);
    for (int k = 0; k < 12 && log_source->Next(&message); ++k) {
      clients::LogEntry entry;
      if (clients::ToLogEntry(message, 1.7e9, &entry).ok()) writer.Write(entry);
    }
  }
  Write(dir + "/fuzz_writelog/sim.log", log.str());

  // Dataset tables: a header, a comment, rows (the first byte is the column count wanted).
  Write(dir + "/fuzz_dataset_tables/csv", std::string("\x03") +
                                              "time_ms,speed,steering\n# comment\n"
                                              "1000,2.5,0.01\n1025,2.5,-0.02\n");
  Write(dir + "/fuzz_dataset_tables/dat", std::string("\x04") + "0.0 5 1.2 0.3\n0.02\t6\t2 -1\n");

  // A scan with a post in it, with intensities (byte 0 odd).
  core::SimulationStep step;
  core::Simulator again(scenario, {}, 2);
  while (again.Next(&step) && !step.scan) {
  }
  std::string scan_bytes(1, '\x01');
  for (const double range : step.scan->ranges) {
    const float value = static_cast<float>(range);
    scan_bytes.append(reinterpret_cast<const char*>(&value), sizeof(value));
  }
  for (size_t k = 0; k < step.scan->ranges.size(); ++k) {
    const float value = k % 50 < 3 ? 200.0f : 10.0f;
    scan_bytes.append(reinterpret_cast<const char*>(&value), sizeof(value));
  }
  Write(dir + "/fuzz_extractors/scan", scan_bytes);

  // A real snapshot of each algorithm after 5 s of Case Study One (fuzz_snapshots' layout:
  // the algorithm's byte, then the state).
  for (const auto algorithm : {core::Algorithm::kEkf, core::Algorithm::kMpf,
                               core::Algorithm::kFastSlam2, core::Algorithm::kSmoother}) {
    core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
    options.algorithm = algorithm;
    options.particles.pose_particles = 20;
    core::ValidPipelineOptions valid;
    if (!core::ValidPipelineOptions::Make(options, &valid).ok()) return 1;
    std::shared_ptr<server::Session> session;
    if (!server::Session::Create("seed", valid,
                                 {scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8}, {},
                                 &session,
                                 {nullptr,
                                  [&](const auto&, const auto& apply) {
                                    core::Simulator robot(scenario, {}, 4);
                                    core::SimulationStep at;
                                    uint64_t sequence = 0;
                                    while (robot.Next(&at) && at.time < 5.0) {
                                      server::SensorInput input;
                                      input.stream_id = "seed";
                                      if (at.scan) {
                                        input.sequence = ++sequence;
                                        input.payload = *at.scan;
                                        apply(input);
                                      }
                                      input.sequence = ++sequence;
                                      input.payload = at.odometry;
                                      apply(input);
                                    }
                                    return core::Status::Ok();
                                  }})
             .ok()) {
      return 1;
    }
    session->Close();
    std::string state;
    session->SaveState(&state);
    Write(dir + "/fuzz_snapshots/" + core::AlgorithmName(algorithm),
          std::string(1, static_cast<char>(algorithm)) + state);
  }
  // Journals: a commit of three records, plain and compressed.
  for (const auto format : {server::JournalFormat::kPlain, server::JournalFormat::kCompressed}) {
    const bool compressed = format == server::JournalFormat::kCompressed;
    const std::string path = dir + "/fuzz_journal/" + (compressed ? "compressed" : "plain");
    std::filesystem::create_directories(dir + "/fuzz_journal");
    std::filesystem::remove(path);
    std::unique_ptr<server::JournalWriter> writer;
    if (!server::JournalWriter::Open(path, 0, &writer, format).ok()) return 1;
    const std::string commit = server::FrameRecord("odometry") + server::FrameRecord("") +
                               server::FrameRecord(std::string(64, 's'));
    if (!writer->AppendFramed(commit, 3).ok()) return 1;
  }
  std::cout << "seeds written under " << dir << "\n";
  return 0;
}
