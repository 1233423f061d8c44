// The sub-tile window test (TileMismatchSettings::region_grid,
// localizer/tile_region_test.hpp): a small lost patch of a tile is judged
// by the rays of its region too, not only diluted in the whole tile's.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <vector>

#include "localizer/tile_mismatch_monitor.hpp"
#include "localizer/tile_region_test.hpp"
#include "localizer/tile_regions.hpp"
#include "tests/localizer/mismatch_monitor_fixture.hpp"

namespace fleetmap {
namespace {

TEST(TileRegions, EveryColumnLiesInTheRegionItsBoundsSay) {
  for (const std::int32_t grid : {1, 2, 3, 4}) {
    for (const std::int32_t voxels : {50, 125, 127}) {
      const TileRegionGrid g{grid, voxels};
      RayRegionTracker tracker(g);
      std::set<int> seen;
      for (std::int32_t x = 0; x < voxels; ++x) {
        const std::int32_t c = g.cell(x);
        ASSERT_GE(c, 0);
        ASSERT_LT(c, grid);
        EXPECT_GE(x, g.lo(c)) << grid << " " << voxels;
        EXPECT_LT(x, g.lo(c + 1)) << grid << " " << voxels;
        for (std::int32_t y = 0; y < voxels; y += 7) {
          tracker.entered_region(x, y);
          EXPECT_EQ(tracker.bit(), std::uint32_t{1} << g.index(x, y)) << x << "," << y;
          seen.insert(g.index(x, y));
        }
      }
      EXPECT_EQ(seen.size(), static_cast<std::size_t>(grid * grid));
    }
  }
}

TEST(TileRegions, BonferroniRaisesTheThresholdsByTheRatioOfQuantiles) {
  EXPECT_DOUBLE_EQ(bonferroni_threshold_scale(0.01, 1), 1.0);
  // z(0.0025) / z(0.01) = 2.8070 / 2.3263; z(0.000625) / z(0.01) = 3.2272 / 2.3263.
  EXPECT_NEAR(bonferroni_threshold_scale(0.01, 4), 2.8070 / 2.3263, 1e-3);
  EXPECT_NEAR(bonferroni_threshold_scale(0.01, 16), 3.2272 / 2.3263, 1e-3);
  TileMismatchSettings s;
  s.region_grid = 5;
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s.region_grid = 0;
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s.region_grid = 2;
  s.region_alpha = 0.0;
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
}

TEST(TileRegions, AQuietOrThinRegionSaysNothing) {
  TileMismatchSettings s;
  s.region_grid = 2;
  const double scale = bonferroni_threshold_scale(s.region_alpha, 4);
  std::array<std::uint32_t, kMaxTileRegions> rays{}, violating{};
  rays = {200, 200, 200, 10};
  violating = {2, 4, 3, 10};  // the last: every ray violating, but fewer than min_rays
  EXPECT_EQ(region_violation_strength(s, scale, rays, violating).region, -1);
  violating = {2, 60, 3, 0};  // 30 % of 200 rays: broken at any scale here
  const RegionStrength r = region_violation_strength(s, scale, rays, violating);
  EXPECT_EQ(r.region, 1);
  EXPECT_GE(r.strength, 1.0);
  // The same share of fewer than min_violating_rays rays: at most just under one broken window.
  rays = {20, 0, 0, 0};
  violating = {8, 0, 0, 0};
  EXPECT_LT(region_violation_strength(s, scale, rays, violating).strength, 1.0);
  EXPECT_GE(region_violation_strength(s, scale, rays, violating).strength, 0.0);
}

// Tile (1,0) of the two-tile world seen from kSensor, its map holding a wall
// `width_m` wide that the world lost (as in tile_mismatch_ray_count_test.cpp).
std::vector<WorldBox> map_with_lost_wall(double width_m) {
  auto map_world = testing::two_tile_world();
  map_world.push_back({{30.0, 4.0, 0.0}, {30.3, 4.0 + width_m, 3.5}});
  return map_world;
}

// The intact twin: an intact tile whose map holds `specks` stray specks of
// three points each at random places over it (seeded), hanging where rays
// pass: violations scattered over the tile at about the intact rate.
std::vector<Eigen::Vector3d> map_with_specks(int specks, unsigned seed) {
  auto points = testing::sample_world(testing::two_tile_world(), 40.0, 3);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> x(21.0, 38.5), y(1.0, 18.5), z(0.3, 3.5), jitter(-0.05, 0.05);
  for (int i = 0; i < specks; ++i) {
    const Eigen::Vector3d c(x(rng), y(rng), z(rng));
    for (int k = 0; k < 3; ++k) points.push_back(c + Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng)));
  }
  return points;
}

struct Drive {
  std::vector<double> condemned_at;
  std::uint64_t rays = 0, violating = 0;
  double max_strength = -1.0;
};
Drive drive_past(const std::vector<Eigen::Vector3d>& map_points, int region_grid, int windows) {
  TileMismatchSettings s;
  s.region_grid = region_grid;
  s.ok_report_interval_s = 0.0;
  Scene scene(map_points, s);
  Drive out;
  out.condemned_at = drive_east_past_tile_1_0(scene, testing::two_tile_world(), windows, [&](const nlohmann::json& d) {
    out.rays += d["rays"].get<std::uint64_t>();
    out.violating += d["violating_rays"].get<std::uint64_t>();
    out.max_strength = std::max(out.max_strength, d["strength"].get<double>());
  });
  return out;
}

TEST(TileRegions, ASmallLostPatchIsCondemnedSoonerWithRegions) {
  // Driving past a tile whose map holds a 3 m wall the world lost: 2.4 %
  // of the tile's rays violate, under the tile's suspect share, but most of
  // those through the wall's quarter of the tile do. Region_grid 1 is the
  // tile-only test as before (the same outputs): never condemned in 15 s.
  const auto map_points = testing::sample_world(map_with_lost_wall(3.0), 40.0, 3);
  const Drive tile_only = drive_past(map_points, 1, 30);
  EXPECT_TRUE(tile_only.condemned_at.empty()) << tile_only.condemned_at.front();
  ASSERT_GT(tile_only.rays, 0u);
  EXPECT_LT(static_cast<double>(tile_only.violating) / static_cast<double>(tile_only.rays),
            TileMismatchSettings{}.suspect_violation_floor);
  for (const int grid : {2, 4}) {
    const Drive regions = drive_past(map_points, grid, 30);
    ASSERT_FALSE(regions.condemned_at.empty()) << grid << ": strength " << regions.max_strength;
    EXPECT_LE(regions.condemned_at.front(), 1.05 + 1e-9) << grid;  // by the third window's close
    EXPECT_GT(regions.max_strength, tile_only.max_strength + 1.0) << grid;
  }
}

TEST(TileRegions, TheDefaultJudgesRegions) { EXPECT_EQ(TileMismatchSettings{}.region_grid, 2); }

TEST(TileRegions, AnIntactTileWithViolationsScatteredAtTheIntactRateIsNotCondemned) {
  // Stray specks over the whole tile, at most the intact rate of violating
  // rays (ray_violation_rate_intact) along a 15 s drive past it: some
  // region is always the most violated one, but none by enough for K looks.
  const TileMismatchSettings defaults;
  for (const int specks : {20, 40}) {
    for (const unsigned seed : {1u, 2u, 3u, 4u, 5u}) {
      const auto map_points = map_with_specks(specks, seed);
      for (const int grid : {1, 2, 4}) {
        const Drive d = drive_past(map_points, grid, 30);
        ASSERT_GT(d.rays, 0u);
        const double share = static_cast<double>(d.violating) / static_cast<double>(d.rays);
        ASSERT_LT(share, defaults.ray_violation_rate_intact) << specks << " specks, seed " << seed;
        EXPECT_TRUE(d.condemned_at.empty()) << specks << " specks, seed " << seed << ", grid " << grid << ": share "
                                            << share << ", strength " << d.max_strength;
      }
    }
  }
}

}  // namespace
}  // namespace fleetmap
