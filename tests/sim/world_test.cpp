#include "tools/sim/world.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/sim/sim_test_util.hpp"

namespace fleetmap::sim {
namespace {

using testing::small_world;
using testing::small_world_config;

TEST(SimWorld, DefaultRouteIsClosedAndAboutTheConfiguredLength) {
  auto w = generate_world(WorldConfig{});
  ASSERT_TRUE(w.ok()) << w.status();
  const World& world = w.value();
  ASSERT_GT(world.route.size(), 100u);
  EXPECT_NEAR(world.route_length_m, 1000.0, 20.0);
  // Closed: the last waypoint is one spacing from the first, like every other pair.
  const double closing = (world.route.back().position_m - world.route.front().position_m).norm();
  EXPECT_LE(closing, world.config.route_spacing_m * 1.01);
  for (std::size_t k = 0; k + 1 < world.route.size(); ++k) {
    const double step = (world.route[k + 1].position_m - world.route[k].position_m).norm();
    ASSERT_NEAR(step, world.config.route_spacing_m, 0.05) << "at waypoint " << k;
  }
  // Stops at the four corners and the deliveries.
  int stops = 0;
  for (const RouteWaypoint& wp : world.route) stops += wp.stop_duration_s > 0.0;
  EXPECT_GE(stops, 4);
  EXPECT_GT(world.primitives.size(), 3000u);
}

TEST(SimWorld, RouteLiesOnFreeRoad) {
  auto w = generate_world(WorldConfig{});
  ASSERT_TRUE(w.ok());
  const World& world = w.value();
  for (std::size_t k = 0; k < world.route.size(); k += 3) {
    const Eigen::Vector2d p = world.route[k].position_m;
    // 1 m clearance: the robot (and the lidar's blind zone) fits.
    ASSERT_TRUE(world.is_free_road(p.x(), p.y(), 1.0)) << "waypoint " << k << " at " << p.transpose();
    ASSERT_NEAR(world.ground_height(p.x(), p.y()), world.terrain_height(p.x(), p.y()), 1e-12);
  }
}

TEST(SimWorld, CurbsAreAboutTheConfiguredHeightAndTerrainIsGentle) {
  const World world = small_world();
  ASSERT_FALSE(world.blocks.empty());
  for (const OrientedBox2d& b : world.blocks) {
    // Just inside and just outside the block's south edge.
    const Eigen::Vector2d edge = b.center_m - Eigen::Vector2d(0.0, b.half_extent_m.y());
    const double inside = world.ground_height(edge.x(), edge.y() + 0.05);
    const double outside = world.ground_height(edge.x(), edge.y() - 0.05);
    EXPECT_NEAR(inside - outside, world.config.curb_height_m, 0.06);
  }
  // Low amplitude, gentle slopes (< 1 %).
  for (double x = -150; x <= 150; x += 7.3) {
    for (double y = -150; y <= 150; y += 7.3) {
      ASSERT_LE(std::abs(world.terrain_height(x, y)), 2.5 * world.config.terrain_amplitude_m);
      ASSERT_LE(world.terrain.gradient(x, y).norm(), 0.01);
    }
  }
  // The analytic gradient matches finite differences.
  const double h = 1e-4;
  const Eigen::Vector2d g = world.terrain.gradient(12.3, -45.6);
  EXPECT_NEAR(g.x(), (world.terrain_height(12.3 + h, -45.6) - world.terrain_height(12.3 - h, -45.6)) / (2 * h), 1e-8);
  EXPECT_NEAR(g.y(), (world.terrain_height(12.3, -45.6 + h) - world.terrain_height(12.3, -45.6 - h)) / (2 * h), 1e-8);
}

TEST(SimWorld, SameSeedSameWorldOtherSeedOtherWorld) {
  const World a = small_world(5), b = small_world(5), c = small_world(6);
  ASSERT_EQ(a.primitives.size(), b.primitives.size());
  for (std::size_t k = 0; k < a.primitives.size(); ++k) {
    ASSERT_EQ(a.primitives[k].center_m, b.primitives[k].center_m);
    ASSERT_EQ(a.primitives[k].half_extent_m, b.primitives[k].half_extent_m);
    ASSERT_EQ(a.primitives[k].yaw_rad, b.primitives[k].yaw_rad);
  }
  bool differs = a.primitives.size() != c.primitives.size();
  for (std::size_t k = 0; !differs && k < a.primitives.size(); ++k)
    differs = a.primitives[k].center_m != c.primitives[k].center_m;
  EXPECT_TRUE(differs);
}

TEST(SimWorld, HasEveryKindOfStructureAndTheWeakPlaces) {
  auto w = generate_world(WorldConfig{});
  ASSERT_TRUE(w.ok());
  int counts[kSurfaceClassCount] = {};
  for (const Primitive& p : w->primitives) counts[static_cast<int>(p.surface)]++;
  for (SurfaceClass s : {SurfaceClass::kSidewalk, SurfaceClass::kWindow, SurfaceClass::kFacadeDetail,
                         SurfaceClass::kPole, SurfaceClass::kTreeTrunk, SurfaceClass::kTreeCrown,
                         SurfaceClass::kParkedCar, SurfaceClass::kWall, SurfaceClass::kStreetFurniture,
                         SurfaceClass::kBuilding, SurfaceClass::kHedge, SurfaceClass::kShrub, SurfaceClass::kGrass}) {
    EXPECT_GT(counts[static_cast<int>(s)], 0) << surface_class_name(s);
  }
  // Foliage is permeable (within its configured extinction), nothing else is;
  // only windows let rays through.
  const WorldConfig& c = w->config;
  for (const Primitive& p : w->primitives) {
    ASSERT_EQ(p.is_permeable(), is_vegetation(p.surface)) << surface_class_name(p.surface);
    ASSERT_EQ(p.transmittance > 0.0f, p.surface == SurfaceClass::kWindow);
    if (p.surface == SurfaceClass::kTreeCrown) {
      ASSERT_GE(p.extinction_per_m, c.crown_extinction_min_per_m - 1e-6);
      ASSERT_LE(p.extinction_per_m, c.crown_extinction_max_per_m + 1e-6);
    }
    if (p.surface == SurfaceClass::kHedge) {
      ASSERT_GE(p.extinction_per_m, c.hedge_extinction_min_per_m - 1e-6);
      ASSERT_LE(p.extinction_per_m, c.hedge_extinction_max_per_m + 1e-6);
      ASSERT_GE(2.0 * p.half_extent_m.y(), 0.6 - 1e-9);  // thickness
      ASSERT_LE(2.0 * p.half_extent_m.y(), 1.2 + 1e-9);
    }
    if (p.surface == SurfaceClass::kGrass) {
      ASSERT_LE(2.0 * p.half_extent_m.z(), 0.2 + 1e-9);
    }
  }
  EXPECT_EQ(counts[static_cast<int>(SurfaceClass::kMovingCar)], 0);
  bool plaza = false, uniform = false;
  for (const RouteFeature& f : w->features) {
    plaza = plaza || f.kind == "plaza";
    uniform = uniform || f.kind == "uniform_street";
    // The route passes through each named place.
    bool passes = false;
    for (const RouteWaypoint& wp : w->route) passes = passes || f.area.contains_xy(wp.position_m);
    EXPECT_TRUE(passes) << f.kind;
  }
  EXPECT_TRUE(plaza);
  EXPECT_TRUE(uniform);
  // Ids are unique and increasing (find_primitive relies on it).
  for (std::size_t k = 1; k < w->primitives.size(); ++k) ASSERT_LT(w->primitives[k - 1].id, w->primitives[k].id);
  const Primitive& some = w->primitives[w->primitives.size() / 2];
  ASSERT_NE(w->find_primitive(some.id), nullptr);
  EXPECT_EQ(w->find_primitive(some.id)->center_m, some.center_m);
  EXPECT_EQ(w->find_primitive(0xfffffff0u), nullptr);
}

TEST(SimWorld, RejectsBadConfigs) {
  WorldConfig c = small_world_config();
  c.loop_length_m = 100.0;  // blocks too small for buildings
  EXPECT_EQ(generate_world(c).status().code(), StatusCode::kInvalidArgument);
  c = small_world_config();
  c.road_width_m = std::nan("");
  EXPECT_EQ(generate_world(c).status().code(), StatusCode::kInvalidArgument);
  c = small_world_config();
  c.loop_blocks_x = 0;
  EXPECT_EQ(generate_world(c).status().code(), StatusCode::kInvalidArgument);
  c = small_world_config();
  c.tree_probability = 1.5;
  EXPECT_EQ(generate_world(c).status().code(), StatusCode::kInvalidArgument);
}

TEST(SimWorld, RoutePositionAndHeadingWrapAround) {
  const World world = small_world();
  const double L = world.route_length_m;
  EXPECT_NEAR((route_position_at(world, 0.0) - world.route.front().position_m).norm(), 0.0, 1e-9);
  EXPECT_NEAR((route_position_at(world, L + 3.0) - route_position_at(world, 3.0)).norm(), 0.0, 1e-6);
  EXPECT_NEAR((route_position_at(world, -2.0) - route_position_at(world, L - 2.0)).norm(), 0.0, 1e-6);
  // Starts heading east along the south street (counter-clockwise loop).
  EXPECT_NEAR(route_heading_at(world, 1.0), 0.0, 1e-6);
}

}  // namespace
}  // namespace fleetmap::sim
