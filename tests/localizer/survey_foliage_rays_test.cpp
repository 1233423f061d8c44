// Rays through the survey's foliage (TileMismatchSettings::
// survey_foliage_rays_are_vegetation, localizer/survey_foliage_rays.hpp):
// a crown the survey saw in leaf that is bare now lets the rays into the
// sparse shell of voxels the survey left, a vegetation change and no
// violation. sub-corrupt-s121 (-3,-6), docs/results.md session 19.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <vector>

#include "localizer/tile_mismatch_monitor.hpp"
#include "tests/localizer/mismatch_monitor_fixture.hpp"

namespace fleetmap {
namespace {

struct DriveBy {
  std::vector<double> condemned_at;
  std::uint64_t rays = 0, violating = 0, foliage = 0, suspect_windows = 0;
};

// Drives east past tile (1,0) scanning `world` (what stands today), every
// window reported.
DriveBy drive_by(Scene& scene, const std::vector<WorldBox>& world, int windows) {
  DriveBy out;
  out.condemned_at = drive_east_past_tile_1_0(scene, world, windows, [&](const nlohmann::json& d) {
    out.rays += d.at("rays").get<std::uint64_t>();
    out.violating += d.at("violating_rays").get<std::uint64_t>();
    out.foliage += d.at("foliage_rays").get<std::uint64_t>();
    if (d.at("evidence").get<std::string>() != "ok") ++out.suspect_windows;
  });
  return out;
}

// The map: the two-tile world with a row of crowns in leaf (x 20.4..38.8,
// y 8..12, z 0.5..3.5) and, 0.4-0.8 m south of them, their outer twigs,
// sparse points two voxels from the crowns (beyond the fringe rule's 3x3x3
// block). Today the crowns are bare: the rays to the north wall pass where
// the twigs were.
std::vector<Eigen::Vector3d> surveyed_in_leaf() {
  const std::vector<testing::FoliageBox> crown{{{20.4, 8.0, 0.5}, {38.8, 12.0, 3.5}, 3.0}};
  std::vector<Eigen::Vector3d> map = testing::sample_world(testing::two_tile_world(), 40.0, 3);
  const auto leaves = testing::sample_foliage(crown, 1000.0, 8);
  map.insert(map.end(), leaves.begin(), leaves.end());
  for (double x = 20.45; x < 38.8; x += 0.4) {
    for (double z = 0.55; z < 3.5; z += 0.4) map.push_back({x, 7.4, z});
  }
  return map;
}

TileMismatchSettings every_window() {
  TileMismatchSettings s;
  s.ok_report_interval_s = 0.0;
  return s;
}

TEST(SurveyFoliageRays, RaysThroughABareCrownsShellAreFoliageRaysNotViolations) {
  TileMismatchSettings off = every_window();
  off.survey_foliage_rays_are_vegetation = false;
  Scene without(surveyed_in_leaf(), off);
  const DriveBy before = drive_by(without, testing::two_tile_world(), 12);
  ASSERT_GT(before.rays, 0u);
  ASSERT_GT(before.violating, 0u) << "the twigs' voxels are violated without the rule";
  Scene scene(surveyed_in_leaf(), every_window());
  const DriveBy look = drive_by(scene, testing::two_tile_world(), 12);
  EXPECT_EQ(look.rays, before.rays);
  EXPECT_LT(look.violating, before.violating / 4) << before.violating << " violating rays without the rule";
  EXPECT_GT(before.violating, 100u);
  EXPECT_GE(look.foliage, before.foliage + (before.violating - look.violating));
  // The rule relabels rays and nothing else: this synthetic tile's other
  // cues (it is suspect in the same windows either way) are untouched.
  EXPECT_EQ(look.suspect_windows, before.suspect_windows);
}

TEST(SurveyFoliageRays, ADemolishedWallBesideNoFoliageStaysViolated) {
  // The rule leaves a solid surface alone: a wall demolished since the
  // survey, no foliage near, is violated with it as without, ray for ray.
  auto map_world = testing::two_tile_world();
  map_world.push_back({{30.0, 6.0, 0.0}, {30.3, 14.0, 3.5}});
  TileMismatchSettings off = every_window();
  off.survey_foliage_rays_are_vegetation = false;
  Scene without(map_world, off);
  const DriveBy before = drive_by(without, testing::two_tile_world(), 12);
  Scene scene(map_world, every_window());
  const DriveBy look = drive_by(scene, testing::two_tile_world(), 12);
  ASSERT_GT(before.violating, 0u);
  EXPECT_EQ(look.violating, before.violating);
  EXPECT_EQ(look.foliage, before.foliage);
  EXPECT_EQ(look.condemned_at, before.condemned_at);
}

}  // namespace
}  // namespace fleetmap
