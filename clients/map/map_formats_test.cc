#include "clients/map/map_formats.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

namespace rsp::clients {
namespace {

pb::SavedMap TwoLandmarks() {
  pb::SavedMap map;
  map.set_format_version(1);
  map.set_source_session_id("park");
  for (int k = 1; k <= 2; ++k) {
    pb::Landmark* landmark = map.add_landmarks();
    landmark->set_id(k);
    landmark->set_x(100.0 * k);
    landmark->set_y(-50.0 * k);
    for (double c : {0.04, 0.01, 0.01, 0.09}) landmark->add_covariance(c);
    landmark->set_sightings(3 * k);
  }
  map.mutable_landmarks(1)->set_known_id(17);
  return map;
}

TEST(MapFormatsTest, CsvHasOneRowPerLandmarkWithItsCovariance) {
  EXPECT_EQ(MapToCsv(TwoLandmarks()),
            "id,x_m,y_m,cov_xx,cov_xy,cov_yy,sightings,known_id\n"
            "1,100,-50,0.04,0.01,0.09,3,\n"
            "2,200,-100,0.04,0.01,0.09,6,17\n");
}

TEST(MapFormatsTest, GeoJsonPlacesTheMapOnTheEarthFromItsOrigin) {
  const nlohmann::json planar = nlohmann::json::parse(MapToGeoJson(TwoLandmarks(), std::nullopt));
  ASSERT_EQ(planar["features"].size(), 2u);
  EXPECT_EQ(planar["features"][0]["geometry"]["coordinates"][0], 100.0);
  EXPECT_TRUE(planar.contains("rsp_frame"));
  EXPECT_EQ(planar["features"][1]["properties"]["known_id"], 17);

  // At the equator a degree is 111.32 km; x along north (bearing 90 degrees).
  GeoOrigin origin{0.0, 10.0, 3.14159265358979323846 / 2};
  const nlohmann::json geo = nlohmann::json::parse(MapToGeoJson(TwoLandmarks(), origin));
  const auto& point = geo["features"][0]["geometry"]["coordinates"];
  EXPECT_NEAR(point[1].get<double>(), 100.0 / 111319.49, 1e-9);        // North: x.
  EXPECT_NEAR(point[0].get<double>(), 10.0 + 50.0 / 111319.49, 1e-9);  // East: -y.
  EXPECT_FALSE(geo.contains("rsp_frame"));
}

TEST(MapFormatsTest, TheSummaryNamesTheSourceAndEveryLandmark) {
  const std::string text = DescribeMap(TwoLandmarks());
  EXPECT_NE(text.find("session 'park'"), std::string::npos);
  EXPECT_NE(text.find("2 landmarks"), std::string::npos);
  EXPECT_NE(text.find(" 17\n"), std::string::npos);
}

TEST(MapFormatsTest, TumLinesCarryTheYawAsAUnitQuaternionAboutZ) {
  std::vector<pb::TimedPose> poses(3);
  const double yaws[] = {0.0, 3.14159265358979323846 / 2, -3.0};
  for (int k = 0; k < 3; ++k) {
    poses[k].set_robot_time(10.0 + k);
    poses[k].mutable_pose()->set_x(1.5 * k);
    poses[k].mutable_pose()->set_y(-2.0);
    poses[k].mutable_pose()->set_theta(yaws[k]);
    poses[k].set_robot_id(k == 2 ? 1 : 0);
  }
  EXPECT_EQ(TumLine(10.0, 0.0, -2.0, 0.0), "10 0 -2 0 0 0 0 1\n");
  // Read back as evo does: eight numbers a line; the yaw from the quaternion.
  std::istringstream all(TrajectoryToTum(poses));
  int lines = 0;
  for (double t, x, y, z, qx, qy, qz, qw; all >> t >> x >> y >> z >> qx >> qy >> qz >> qw;) {
    EXPECT_DOUBLE_EQ(t, 10.0 + lines);
    EXPECT_EQ(z, 0.0);
    EXPECT_NEAR(qz * qz + qw * qw, 1.0, 1e-15);
    EXPECT_NEAR(2.0 * std::atan2(qz, qw), yaws[lines], 1e-12);
    ++lines;
  }
  EXPECT_EQ(lines, 3);
  const std::string robot_one = TrajectoryToTum(poses, 1);
  EXPECT_EQ(robot_one.rfind("12 3 -2 0 0 0 ", 0), 0u) << robot_one;
  EXPECT_EQ(std::count(robot_one.begin(), robot_one.end(), '\n'), 1);
}

}  // namespace
}  // namespace rsp::clients
