// World styles (tools/sim/world.hpp WorldStyle): each generates a drivable
// loop, and what stands on the blocks differs as the styles intend, judged by
// what a lidar on the route sees: the share of its returns on vegetation.
#include <gtest/gtest.h>

#include <cmath>

#include "tests/sim/sim_test_util.hpp"
#include "tools/sim/raycaster.hpp"
#include "tools/sim/scenario.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim {
namespace {

constexpr WorldStyle kStyles[] = {WorldStyle::kUrban, WorldStyle::kSuburban, WorldStyle::kCampus,
                                  WorldStyle::kIndustrial};

World styled_world(WorldStyle style, std::uint64_t seed = 2) {
  WorldConfig c = world_config_for_style(style);
  c.seed = seed;
  auto w = generate_world(c);
  EXPECT_TRUE(w.ok()) << world_style_name(style) << ": " << w.status();
  return std::move(w).value();
}

// Share of returns on vegetation for rays from a sensor 1.9 m above the
// route (every 10th waypoint, 16 elevations in -15..+15 deg, 90 azimuths).
double vegetation_share(const World& w) {
  const RayCaster rc = testing::build_caster(w);
  std::uint64_t returns = 0, on_vegetation = 0, key = 0;
  for (std::size_t k = 0; k < w.route.size(); k += 10) {
    const Eigen::Vector2d xy = w.route[k].position_m;
    const Eigen::Vector3d o(xy.x(), xy.y(), w.terrain_height(xy.x(), xy.y()) + 1.9);
    for (int ring = 0; ring < 16; ++ring) {
      const double el = (-15.0 + 2.0 * ring) * M_PI / 180.0;
      for (int col = 0; col < 90; ++col) {
        const double az = 2.0 * M_PI * col / 90.0;
        const Eigen::Vector3d d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
        const RayHit h = rc.cast(o, d, 60.0, ray_context(1, key++, 0.0));
        if (!h.hit) continue;
        ++returns;
        on_vegetation += is_vegetation(h.surface);
      }
    }
  }
  return returns ? static_cast<double>(on_vegetation) / static_cast<double>(returns) : 0.0;
}

TEST(SimWorldStyles, NamesRoundTripAndUnknownNamesAreRejected) {
  for (WorldStyle s : kStyles) {
    auto parsed = parse_world_style(world_style_name(s));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(parsed.value(), s);
  }
  EXPECT_EQ(parse_world_style("rural").status().code(), StatusCode::kInvalidArgument);
  // Urban is the default configuration.
  const WorldConfig urban = world_config_for_style(WorldStyle::kUrban), defaults;
  EXPECT_EQ(urban.style, defaults.style);
  EXPECT_EQ(urban.building_height_max_m, defaults.building_height_max_m);
  EXPECT_EQ(urban.tree_probability, defaults.tree_probability);
}

TEST(SimWorldStyles, EveryStyleGeneratesADrivableLoop) {
  for (WorldStyle style : kStyles) {
    const World w = styled_world(style);
    EXPECT_NEAR(w.route_length_m, 1000.0, 20.0) << world_style_name(style);
    for (std::size_t k = 0; k < w.route.size(); k += 3) {
      const Eigen::Vector2d p = w.route[k].position_m;
      ASSERT_TRUE(w.is_free_road(p.x(), p.y(), 1.0)) << world_style_name(style) << " waypoint " << k;
    }
    // The caster accepts every material the style uses.
    EXPECT_TRUE(RayCaster::build(w).ok()) << world_style_name(style);
  }
}

TEST(SimWorldStyles, ScenarioChangesKeepEveryStylesLoopDrivable) {
  for (WorldStyle style : kStyles) {
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      const World w = styled_world(style, seed);
      ScenarioConfig sc;
      sc.seed = seed;
      sc.change_count = 6;  // every kind twice
      sc.vegetation_change_count = 2;
      sc.moving_actors = false;
      auto scenario = make_scenario(w, sc);
      ASSERT_TRUE(scenario.ok()) << scenario.status();
      const World& now = scenario->current_world;
      // Moved cars are the road's: a driveway's or a car park's would be
      // pushed along its heading across the sidewalk into the lane.
      auto on_block = [&](const Primitive& p) {
        for (const OrientedBox2d& b : w.blocks)
          if (b.contains_xy(p.center_m.head<2>())) return true;
        return false;
      };
      for (const AffectedRegion& r : scenario->changes) {
        if (r.kind != RegionKind::kChangeMoved) continue;
        for (std::uint32_t id : r.removed_primitive_ids) ASSERT_FALSE(on_block(*w.find_primitive(id))) << r.description;
        for (std::uint32_t id : r.added_primitive_ids) ASSERT_FALSE(on_block(*now.find_primitive(id))) << r.description;
      }
      for (std::size_t k = 0; k < now.route.size(); k += 2) {
        const Eigen::Vector2d p = now.route[k].position_m;
        ASSERT_TRUE(now.is_free_road(p.x(), p.y(), 1.0))
            << world_style_name(style) << " seed " << seed << " waypoint " << k << " at " << p.transpose();
      }
    }
  }
}

TEST(SimWorldStyles, EachStyleBuildsWhatItShould) {
  auto counts = [](const World& w) {
    std::vector<int> n(kSurfaceClassCount, 0);
    for (const Primitive& p : w.primitives) n[static_cast<std::size_t>(p.surface)]++;
    return n;
  };
  const auto urban = counts(styled_world(WorldStyle::kUrban));
  const auto suburban = counts(styled_world(WorldStyle::kSuburban));
  const auto campus = counts(styled_world(WorldStyle::kCampus));
  const auto industrial = counts(styled_world(WorldStyle::kIndustrial));
  auto at = [](const std::vector<int>& n, SurfaceClass c) { return n[static_cast<std::size_t>(c)]; };
  EXPECT_GT(at(suburban, SurfaceClass::kHedge), 2 * at(urban, SurfaceClass::kHedge));
  EXPECT_GT(at(suburban, SurfaceClass::kGrass), 2 * at(urban, SurfaceClass::kGrass));
  EXPECT_GT(at(campus, SurfaceClass::kTreeCrown), 2 * at(urban, SurfaceClass::kTreeCrown));
  EXPECT_LT(at(campus, SurfaceClass::kBuilding), at(urban, SurfaceClass::kBuilding) / 3);
  EXPECT_GT(at(industrial, SurfaceClass::kContainer), 10);
  EXPECT_LT(at(industrial, SurfaceClass::kTreeCrown), at(urban, SurfaceClass::kTreeCrown) / 2);
  EXPECT_EQ(at(urban, SurfaceClass::kContainer), 0);
}

TEST(SimWorldStyles, VegetationShareOfTheReturnsDiffersAsIntended) {
  const double urban = vegetation_share(styled_world(WorldStyle::kUrban));
  const double suburban = vegetation_share(styled_world(WorldStyle::kSuburban));
  const double campus = vegetation_share(styled_world(WorldStyle::kCampus));
  const double industrial = vegetation_share(styled_world(WorldStyle::kIndustrial));
  std::printf("vegetation share of returns: urban %.3f, suburban %.3f, campus %.3f, industrial %.3f\n", urban, suburban,
              campus, industrial);
  EXPECT_GT(urban, 0.02);  // the city has foliage too
  EXPECT_GT(suburban, 1.5 * urban);
  EXPECT_GT(campus, 1.5 * urban);
  EXPECT_LT(industrial, 0.5 * urban);
}

}  // namespace
}  // namespace fleetmap::sim
