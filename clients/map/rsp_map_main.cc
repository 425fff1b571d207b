// rsp-map: a session's map to a file, and map files to what people and other tools read.
//   rsp-map export --server HOST:PORT --session ID --out FILE
//   rsp-map trajectory --server HOST:PORT --session ID [--robot N] [--out FILE]   (TUM)
//   rsp-map print FILE
//   rsp-map csv FILE [--out FILE]
//   rsp-map geojson FILE [--out FILE] [--origin LAT,LON[,BEARING_DEG]]
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>

#include "clients/lib/rsp_client.h"
#include "clients/map/map_formats.h"
#include "common/command_line.h"
#include "proto/map_file.h"

namespace {

namespace pb = ::rsp::v1;

int Fail(const std::string& message) {
  std::cerr << "rsp-map: " << message << "\n";
  return 1;
}

// Writes `text` to `path`, or to stdout when the path is empty.
int Emit(const std::string& text, const std::string& path) {
  if (path.empty()) {
    std::cout << text;
    return 0;
  }
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.flush();
  return out ? 0 : Fail("cannot write " + path);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Exports a session's map to a map file, and prints or converts map files.",
               "rsp-map");
  app.require_subcommand(1);
  std::string server = "127.0.0.1:50051", session, file, out, origin_text;

  CLI::App* export_map = app.add_subcommand("export", "a session's map (ExportMap) to a file");
  export_map->add_option("--server", server, "the server")
      ->check(rsp::common::kHostPort)
      ->capture_default_str();
  export_map->add_option("--session", session, "the session")->required();
  export_map->add_option("--out", out, "the map file to write")->required();
  rsp::clients::ChannelSecurity security;
  rsp::clients::AddChannelSecurityFlags(export_map, &security);

  CLI::App* trajectory = app.add_subcommand(
      "trajectory", "a session's trajectory (GetTrajectory) as a TUM file, for evo and the like");
  int robot = -1;
  trajectory->add_option("--server", server, "the server")
      ->check(rsp::common::kHostPort)
      ->capture_default_str();
  trajectory->add_option("--session", session, "the session")->required();
  trajectory->add_option("--robot", robot, "only this robot's poses (default: all)")
      ->check(CLI::NonNegativeNumber);
  trajectory->add_option("--out", out, "where to write (default: stdout)");
  rsp::clients::AddChannelSecurityFlags(trajectory, &security);

  CLI::App* print = app.add_subcommand("print", "a map file's header and landmarks");
  print->add_option("file", file, "the map file")->required();
  CLI::App* csv = app.add_subcommand("csv", "a map file as CSV");
  csv->add_option("file", file, "the map file")->required();
  csv->add_option("--out", out, "where to write (default: stdout)");
  CLI::App* geojson = app.add_subcommand("geojson", "a map file as GeoJSON");
  geojson->add_option("file", file, "the map file")->required();
  geojson->add_option("--out", out, "where to write (default: stdout)");
  geojson->add_option("--origin", origin_text,
                      "LAT,LON[,BEARING_DEG]: the map origin on the Earth and the bearing of "
                      "its x axis counter-clockwise from east; without it the coordinates stay "
                      "the map's metres");
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }

  if (export_map->parsed()) {
    if (!rsp::clients::UseChannelSecurity(security, {server}, "rsp-map")) return 2;
    rsp::clients::SlamClient client(rsp::clients::MakeChannel(server), std::chrono::seconds(60));
    std::string bytes;
    const grpc::Status status = client.ExportMap(session, &bytes);
    if (!status.ok()) return Fail(server + ": " + status.error_message());
    pb::SavedMap map;
    if (const auto decoded = rsp::proto::DecodeMapFile(bytes, &map); !decoded.ok()) {
      return Fail("the server sent a bad map file: " + decoded.message());
    }
    if (const int written = Emit(bytes, out); written != 0) return written;
    std::cerr << "rsp-map: " << map.landmarks_size() << " landmarks of session '" << session
              << "' written to " << out << " (" << bytes.size() << " bytes)\n";
    return 0;
  }
  if (trajectory->parsed()) {
    if (!rsp::clients::UseChannelSecurity(security, {server}, "rsp-map")) return 2;
    rsp::clients::SlamClient client(rsp::clients::MakeChannel(server), std::chrono::seconds(60));
    std::vector<pb::TimedPose> poses;
    const grpc::Status status = client.GetTrajectory(session, &poses);
    if (!status.ok()) return Fail(server + ": " + status.error_message());
    return Emit(rsp::clients::TrajectoryToTum(poses, robot), out);
  }
  pb::SavedMap map;
  if (const auto read = rsp::proto::ReadMapFile(file, &map); !read.ok()) {
    return Fail(read.message());
  }
  if (print->parsed()) return Emit(rsp::clients::DescribeMap(map), "");
  if (csv->parsed()) return Emit(rsp::clients::MapToCsv(map), out);
  std::optional<rsp::clients::GeoOrigin> origin;
  if (!origin_text.empty()) {
    rsp::clients::GeoOrigin parsed;
    double bearing_deg = 0.0;
    const int fields = std::sscanf(origin_text.c_str(), "%lf,%lf,%lf", &parsed.latitude_deg,
                                   &parsed.longitude_deg, &bearing_deg);
    if (fields < 2 || std::abs(parsed.latitude_deg) >= 90 || std::abs(parsed.longitude_deg) > 180) {
      return Fail("--origin wants LAT,LON[,BEARING_DEG] in degrees, got '" + origin_text + "'");
    }
    parsed.x_axis_bearing_rad = bearing_deg * 3.14159265358979323846 / 180.0;
    origin = parsed;
  }
  return Emit(rsp::clients::MapToGeoJson(map, origin), out);
}
