// The violation thresholds tighten with the window's rays
// (TileMismatchSettings::violation_reference_rays): a share measured on
// hundreds of rays is judged by its standard error, not as one of a few.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <vector>

#include "localizer/tile_mismatch_monitor.hpp"
#include "tests/localizer/mismatch_monitor_fixture.hpp"

namespace fleetmap {
namespace {

TEST(ViolationThresholds, ShrinkAsTheStandardErrorOfAShareBeyondTheReference) {
  TileMismatchSettings s;  // 0.10 / 0.25 at up to 100 rays, floors 0.04 / 0.1
  for (const std::uint32_t rays : {0u, 15u, 100u}) {
    EXPECT_DOUBLE_EQ(violation_thresholds(s, rays).suspect, s.suspect_violation) << rays;
    EXPECT_DOUBLE_EQ(violation_thresholds(s, rays).broken, s.broken_violation) << rays;
  }
  const ViolationThresholds at400 = violation_thresholds(s, 400);  // sqrt(100 / 400) = 1/2
  EXPECT_NEAR(at400.suspect, 0.05, 1e-12);
  EXPECT_NEAR(at400.broken, 0.125, 1e-12);
  const ViolationThresholds at5000 = violation_thresholds(s, 5000);
  EXPECT_DOUBLE_EQ(at5000.suspect, s.suspect_violation_floor);
  EXPECT_DOUBLE_EQ(at5000.broken, s.broken_violation_floor);
  // A floor above the scaled threshold never raises it past the fixed one.
  s.suspect_violation_floor = 0.2;
  s.broken_violation_floor = 0.3;
  EXPECT_DOUBLE_EQ(violation_thresholds(s, 5000).suspect, s.suspect_violation);
  EXPECT_DOUBLE_EQ(violation_thresholds(s, 5000).broken, s.broken_violation);
  s = TileMismatchSettings{};
  s.violation_reference_rays = 0;  // off: fixed thresholds
  EXPECT_DOUBLE_EQ(violation_thresholds(s, 5000).suspect, s.suspect_violation);
  EXPECT_DOUBLE_EQ(violation_thresholds(s, 5000).broken, s.broken_violation);
  s = TileMismatchSettings{};
  s.suspect_violation_floor = 0.1;
  s.broken_violation_floor = 0.05;  // below the suspect floor
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
}

// Tile (1,0) of the two-tile world seen from kSensor through ~770 rays a
// window, its map holding a wall `width_m` wide that the world lost.
std::vector<WorldBox> map_with_lost_wall(double width_m) {
  auto map_world = testing::two_tile_world();
  map_world.push_back({{30.0, 4.0, 0.0}, {30.3, 4.0 + width_m, 3.5}});
  return map_world;
}

// The tile's rays and violating rays over `windows` windows, every window reported.
struct RayCounts {
  std::uint64_t rays = 0, violating = 0, windows = 0;
  double share() const { return static_cast<double>(violating) / static_cast<double>(rays); }
  std::uint32_t rays_per_window() const { return static_cast<std::uint32_t>(rays / windows); }
};
RayCounts measure(double width_m, int windows) {
  TileMismatchSettings s;
  s.ok_report_interval_s = 0.0;
  Scene scene(map_with_lost_wall(width_m), s);
  RayCounts out;
  for (const auto& r : run_windows(scene, windows, [](int) { return testing::two_tile_world(); })) {
    if (r.key != TileKey{1, 0}) continue;
    const auto d = nlohmann::json::parse(r.detail_json);
    out.rays += d.at("rays").get<std::uint64_t>();
    out.violating += d.at("violating_rays").get<std::uint64_t>();
    ++out.windows;
  }
  return out;
}

TEST(ViolationThresholds, ASmallShareOfManyRaysCondemnsTheTile) {
  // A 6 m wall the world lost, in a tile seen through hundreds of rays a
  // window: 7 % of them violate, below the fixed suspect share (10 %) yet
  // far above what an intact window of that many rays shows (as a blurred
  // map beside the route). Judged by its standard error it is suspect at
  // about half a broken window each window and condemned by the fourth;
  // with fixed thresholds it is ok window after window.
  const RayCounts c = measure(6.0, 4);
  ASSERT_GT(c.windows, 0u);
  const TileMismatchSettings defaults;
  const ViolationThresholds at = violation_thresholds(defaults, c.rays_per_window());
  ASSERT_GT(c.rays_per_window(), 4 * defaults.violation_reference_rays) << c.rays;
  ASSERT_GT(c.share(), at.suspect + 0.4 * (at.broken - at.suspect)) << c.violating << " of " << c.rays;
  ASSERT_LT(c.share(), at.broken) << c.violating << " of " << c.rays;  // no window is broken alone
  ASSERT_LT(c.share(), defaults.suspect_violation) << c.violating << " of " << c.rays;
  {
    Scene scene(map_with_lost_wall(6.0), defaults);
    std::vector<double> condemned_at;
    run_windows(
        scene, 8, [](int) { return testing::two_tile_world(); }, &condemned_at);
    ASSERT_EQ(condemned_at.size(), 1u);
    EXPECT_LE(condemned_at[0], 2.55 + 1e-9);  // by the 5th window's close
    EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
    EXPECT_NE(scene.monitor->judgement(TileKey{0, 0}), TileJudgement::kBroken);
  }
  {
    TileMismatchSettings fixed = defaults;
    fixed.violation_reference_rays = 0;
    fixed.region_grid = 1;  // the tile's fixed thresholds alone (its wall's region condemns it otherwise)
    Scene scene(map_with_lost_wall(6.0), fixed);
    std::vector<double> condemned_at;
    run_windows(
        scene, 8, [](int) { return testing::two_tile_world(); }, &condemned_at);
    EXPECT_TRUE(condemned_at.empty());
    EXPECT_EQ(scene.monitor->evidence_sum(TileKey{1, 0}), 0.0);
  }
}

TEST(ViolationThresholds, AStrayPatchOfAnIntactTileSeenThroughManyRaysIsNotCondemned) {
  // The intact twin: a 1 m panel in the map the world lacks (a stray patch,
  // as intact tiles of the tuning worlds show), 2 % of the same hundreds
  // of rays: above the intact windows' q99 at that count, below the
  // scaled suspect share. Seen for 20 s it never adds up.
  // The tile's test alone (region_grid 1): in its quarter of the tile the
  // panel is 18 % of the rays, and the sub-tile test condemns it
  // (tile_mismatch_region_test.cpp).
  const RayCounts c = measure(1.0, 4);
  ASSERT_GT(c.windows, 0u);
  TileMismatchSettings defaults;
  defaults.region_grid = 1;
  ASSERT_GT(c.violating, 0u);
  ASSERT_LT(c.share(), violation_thresholds(defaults, c.rays_per_window()).suspect) << c.violating << " of " << c.rays;
  Scene scene(map_with_lost_wall(1.0), defaults);
  std::vector<double> condemned_at;
  run_windows(
      scene, 40, [](int) { return testing::two_tile_world(); }, &condemned_at);
  EXPECT_TRUE(condemned_at.empty());
  EXPECT_NE(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  EXPECT_EQ(scene.monitor->evidence_sum(TileKey{1, 0}), 0.0);
}

}  // namespace
}  // namespace fleetmap
