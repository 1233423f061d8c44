#include "mapserver/map_frame.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace fleetmap {
namespace {

constexpr double kMetresPerDegreeLat = 111320.0;

TEST(MapFrame, OriginMapsToZero) {
  auto frame = MapFrame::create({31.2304, 121.4737, 12.0});
  ASSERT_TRUE(frame.ok()) << frame.status();
  const Eigen::Vector3d p = frame->to_map({31.2304, 121.4737, 12.0});
  EXPECT_NEAR(p.norm(), 0.0, 1e-9);
}

TEST(MapFrame, EastAndNorthAxes) {
  auto frame = MapFrame::create({48.0, 11.0, 500.0});
  ASSERT_TRUE(frame.ok());
  const Eigen::Vector3d north = frame->to_map({48.0 + 100.0 / kMetresPerDegreeLat, 11.0, 500.0});
  EXPECT_NEAR(north.x(), 0.0, 0.01);
  EXPECT_NEAR(north.y(), 100.0, 0.5);
  const Eigen::Vector3d east = frame->to_map({48.0, 11.001, 500.0});
  EXPECT_GT(east.x(), 70.0);
  EXPECT_NEAR(east.y(), 0.0, 0.01);
}

TEST(MapFrame, Wgs84RoundTripWithinOneMillimetreOverTenKilometres) {
  auto frame = MapFrame::create({39.9042, 116.4074, 44.0});
  ASSERT_TRUE(frame.ok());
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> xy(-10000.0, 10000.0), z(-50.0, 200.0);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    const Eigen::Vector3d back = frame->to_map(frame->to_wgs84(p));
    ASSERT_LT((back - p).norm(), 1e-3) << "at " << p.transpose();
  }
}

TEST(MapFrame, UtmRoundTripWithinOneMillimetre) {
  auto frame = MapFrame::create({52.52, 13.405, 34.0});
  ASSERT_TRUE(frame.ok());
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> xy(-8000.0, 8000.0);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p(xy(rng), xy(rng), 3.0);
    auto utm = frame->to_utm(p);
    ASSERT_TRUE(utm.ok()) << utm.status();
    EXPECT_EQ(utm->zone, 33);
    EXPECT_TRUE(utm->northern);
    auto back = frame->from_utm(*utm);
    ASSERT_TRUE(back.ok());
    ASSERT_LT((*back - p).norm(), 1e-3);
  }
}

TEST(MapFrame, UtmScaleDiffersFromLocalFrame) {
  // The reason the map frame is not UTM: over 1 km, UTM distances differ from
  // true ground distances by the grid scale factor (0.9996 near the meridian).
  auto frame = MapFrame::create({0.0, 15.0, 0.0});  // on zone 33's central meridian
  ASSERT_TRUE(frame.ok());
  auto a = frame->to_utm({0.0, 0.0, 0.0});
  auto b = frame->to_utm({0.0, 1000.0, 0.0});
  ASSERT_TRUE(a.ok() && b.ok());
  const double utm_dist = std::hypot(b->easting_m - a->easting_m, b->northing_m - a->northing_m);
  EXPECT_NEAR(utm_dist, 999.6, 0.05);
}

TEST(MapFrame, RejectsBadOrigins) {
  EXPECT_FALSE(MapFrame::create({91.0, 0.0, 0.0}).ok());
  EXPECT_FALSE(MapFrame::create({0.0, 181.0, 0.0}).ok());
  EXPECT_FALSE(MapFrame::create({std::nan(""), 0.0, 0.0}).ok());
  EXPECT_FALSE(MapFrame::create({0.0, 0.0, INFINITY}).ok());
}

TEST(MapFrame, ParsesLatLon) {
  auto p = parse_lat_lon("31.5,121.25,7");
  ASSERT_TRUE(p.ok());
  EXPECT_DOUBLE_EQ(p->lat_deg, 31.5);
  EXPECT_DOUBLE_EQ(p->lon_deg, 121.25);
  EXPECT_DOUBLE_EQ(p->alt_m, 7.0);
  EXPECT_TRUE(parse_lat_lon("31.5,121.25").ok());
  EXPECT_FALSE(parse_lat_lon("31.5").ok());
  EXPECT_FALSE(parse_lat_lon("31.5,abc").ok());
  EXPECT_FALSE(parse_lat_lon("1,2,3,4").ok());
  EXPECT_FALSE(parse_lat_lon("95,2").ok());
}

TEST(MapFrame, ParsesUtmZone) {
  auto z = parse_utm_zone("33N");
  ASSERT_TRUE(z.ok());
  EXPECT_EQ(z->first, 33);
  EXPECT_TRUE(z->second);
  auto s = parse_utm_zone("19s");
  ASSERT_TRUE(s.ok());
  EXPECT_FALSE(s->second);
  EXPECT_FALSE(parse_utm_zone("61").ok());
  EXPECT_FALSE(parse_utm_zone("x").ok());
}

}  // namespace
}  // namespace fleetmap
