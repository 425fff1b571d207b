#include "clients/map/map_formats.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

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

}  // namespace
}  // namespace rsp::clients
