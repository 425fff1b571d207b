#include "clients/map/map_formats.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

namespace rsp::clients {
namespace {

constexpr double kEarthRadiusM = 6378137.0;  // WGS84 equatorial radius.
constexpr double kPi = 3.14159265358979323846;

// The shortest text that reads back as the same double.
std::string Number(double value) {
  char text[32];
  const auto end = std::to_chars(text, text + sizeof text, value).ptr;
  return std::string(text, end);
}

double Covariance(const pb::Landmark& landmark, int k) {
  return landmark.covariance_size() == 4 ? landmark.covariance(k) : std::nan("");
}

}  // namespace

std::string DescribeMap(const pb::SavedMap& map) {
  std::ostringstream out;
  out << "map file format " << map.format_version() << ", by " << map.created_by()
      << " from session '" << map.source_session_id() << "' at robot time "
      << Number(map.robot_time()) << " s (" << map.applied_messages() << " messages applied)\n"
      << "robot pose when saved: x " << Number(map.pose().pose().x()) << " m, y "
      << Number(map.pose().pose().y()) << " m, theta " << Number(map.pose().pose().theta())
      << " rad\n"
      << map.landmarks_size() << " landmarks (id x_m y_m sd_x_m sd_y_m sightings known_id):\n";
  for (const pb::Landmark& landmark : map.landmarks()) {
    char line[160];
    std::snprintf(line, sizeof line, "%8lld %12.4f %12.4f %8.4f %8.4f %6d",
                  static_cast<long long>(landmark.id()), landmark.x(), landmark.y(),
                  std::sqrt(Covariance(landmark, 0)), std::sqrt(Covariance(landmark, 3)),
                  landmark.sightings());
    out << line;
    if (landmark.has_known_id()) out << ' ' << landmark.known_id();
    out << '\n';
  }
  return out.str();
}

std::string MapToCsv(const pb::SavedMap& map) {
  std::ostringstream out;
  out << "id,x_m,y_m,cov_xx,cov_xy,cov_yy,sightings,known_id\n";
  for (const pb::Landmark& landmark : map.landmarks()) {
    out << landmark.id() << ',' << Number(landmark.x()) << ',' << Number(landmark.y()) << ','
        << Number(Covariance(landmark, 0)) << ',' << Number(Covariance(landmark, 1)) << ','
        << Number(Covariance(landmark, 3)) << ',' << landmark.sightings() << ',';
    if (landmark.has_known_id()) out << landmark.known_id();
    out << '\n';
  }
  return out.str();
}

std::string MapToGeoJson(const pb::SavedMap& map, const std::optional<GeoOrigin>& origin) {
  nlohmann::json features = nlohmann::json::array();
  for (const pb::Landmark& landmark : map.landmarks()) {
    nlohmann::json coordinates;
    if (origin) {
      // The map's (x, y) turned to east/north, then onto the tangent plane at the origin.
      const double c = std::cos(origin->x_axis_bearing_rad),
                   s = std::sin(origin->x_axis_bearing_rad);
      const double east = c * landmark.x() - s * landmark.y();
      const double north = s * landmark.x() + c * landmark.y();
      const double latitude0 = origin->latitude_deg * kPi / 180.0;
      coordinates = {
          origin->longitude_deg + east / (kEarthRadiusM * std::cos(latitude0)) * 180.0 / kPi,
          origin->latitude_deg + north / kEarthRadiusM * 180.0 / kPi};
    } else {
      coordinates = {landmark.x(), landmark.y()};
    }
    nlohmann::json properties = {{"id", landmark.id()},
                                 {"sightings", landmark.sightings()},
                                 {"cov_xx_m2", Covariance(landmark, 0)},
                                 {"cov_xy_m2", Covariance(landmark, 1)},
                                 {"cov_yy_m2", Covariance(landmark, 3)}};
    if (landmark.has_known_id()) properties["known_id"] = landmark.known_id();
    features.push_back({{"type", "Feature"},
                        {"geometry", {{"type", "Point"}, {"coordinates", coordinates}}},
                        {"properties", properties}});
  }
  nlohmann::json collection = {{"type", "FeatureCollection"}, {"features", features}};
  collection["rsp_source_session"] = map.source_session_id();
  if (!origin) collection["rsp_frame"] = "map metres (x, y), not WGS84: give an origin for that";
  return collection.dump(1) + "\n";
}

std::string TumLine(double time, double x, double y, double theta) {
  return Number(time) + ' ' + Number(x) + ' ' + Number(y) + " 0 0 0 " +
         Number(std::sin(theta / 2.0)) + ' ' + Number(std::cos(theta / 2.0)) + '\n';
}

std::string TrajectoryToTum(const std::vector<pb::TimedPose>& poses, int robot_id) {
  std::string text;
  for (const pb::TimedPose& pose : poses) {
    if (robot_id >= 0 && pose.robot_id() != static_cast<uint32_t>(robot_id)) continue;
    text += TumLine(pose.robot_time(), pose.pose().x(), pose.pose().y(), pose.pose().theta());
  }
  return text;
}

}  // namespace rsp::clients
