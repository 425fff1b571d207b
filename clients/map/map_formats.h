#ifndef RSP_CLIENTS_MAP_MAP_FORMATS_H_
#define RSP_CLIENTS_MAP_MAP_FORMATS_H_

#include <optional>
#include <string>
#include <vector>

#include "proto/rsp/v1/rsp.pb.h"

// A saved map (proto/map_file.h) in the formats other tools read: a summary for people, CSV
// for spreadsheets and scripts, GeoJSON for GIS tools; and trajectories as TUM files (evo,
// the TUM RGB-D benchmark tools).
namespace rsp::clients {

namespace pb = ::rsp::v1;

// Where the map's frame sits on the Earth: its origin and the bearing of its x axis
// (0: east, counter-clockwise, the map's own convention).
struct GeoOrigin {
  double latitude_deg = 0.0;
  double longitude_deg = 0.0;
  double x_axis_bearing_rad = 0.0;
};

// The header fields and one line per landmark.
std::string DescribeMap(const pb::SavedMap& map);

// Header "id,x_m,y_m,cov_xx,cov_xy,cov_yy,sightings,known_id", then one row per landmark
// (known_id empty when the landmark has none).
std::string MapToCsv(const pb::SavedMap& map);

// A FeatureCollection with a Point per landmark (properties: id, sightings, known_id, the
// covariance in m^2). With an origin, coordinates are WGS84 longitude/latitude (RFC 7946),
// from a local tangent plane at the origin (good to millimetres within a few kilometres);
// without one, they are the map's metres, and the collection says so in "rsp_frame" (not
// RFC 7946: GIS tools take them as degrees).
std::string MapToGeoJson(const pb::SavedMap& map, const std::optional<GeoOrigin>& origin);

// One TUM line, "time x y z qx qy qz qw": z = 0 and the yaw theta as the unit quaternion
// about z (qz = sin(theta / 2), qw = cos(theta / 2)); numbers in their shortest exact form.
std::string TumLine(double time, double x, double y, double theta);

// The poses of robot `robot_id` (all of them when negative), one TumLine each, in order.
std::string TrajectoryToTum(const std::vector<pb::TimedPose>& poses, int robot_id = -1);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_MAP_MAP_FORMATS_H_
