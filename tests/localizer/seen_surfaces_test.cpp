// Survey lines of sight stop at the surfaces the run has seen where the map
// has none (SeenSurfaces, FreeSpaceChecker::hidden_from_survey's seen_now).
#include "localizer/seen_surfaces.hpp"

#include <gtest/gtest.h>

#include <algorithm>

#include "localizer/free_space_checker.hpp"
#include "localizer/voxel_key.hpp"
#include "tests/localizer/free_space_checker_fixture.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"

namespace fleetmap {
namespace {

constexpr double kVoxel = 0.4;  // the checker's default resolution

std::vector<std::uint64_t> voxels_of(const std::vector<Eigen::Vector3d>& points) {
  std::vector<std::uint64_t> keys;
  for (const Eigen::Vector3d& p : points) keys.push_back(VoxelKey::of(p, kVoxel)->packed());
  return keys;
}

// The survey of the wall scenes below: along y = 4, x 2..10.
SurveyViewpoints survey_along_y4_to_x10() {
  std::vector<SurveyViewpoint> path;
  for (double x = 2.0; x <= 10.0; x += 1.0) path.push_back({{x, 4.0, 1.9}, 60.0});
  return SurveyViewpoints::create(std::move(path)).value();
}

// The voxels of a wall at y = 10 (x 2..19.8, tile (0,0)) that the map lost
// and the run sees, sorted.
std::vector<std::uint64_t> lost_wall_voxels() {
  std::vector<std::uint64_t> keys = voxels_of(testing::sample_world({{{2.0, 10.0, 0.0}, {19.8, 10.3, 3.0}}}, 40.0, 3));
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return keys;
}

std::uint8_t hidden_one(const FreeSpaceChecker& checker, const SurveyViewpoints& viewpoints, const Eigen::Vector3d& p,
                        const std::vector<std::uint64_t>* seen_now, double min_distance_m = 10.0) {
  std::vector<std::uint8_t> hidden;
  checker.hidden_from_survey(&viewpoints, 4, {p}, {1}, hidden, seen_now, min_distance_m);
  return hidden.at(0);
}

TEST(SeenSurfaces, KeepsSortedUniqueKeysAndForgetsTheFarthestWhenFull) {
  SeenSurfaces seen(kVoxel);
  std::vector<std::uint64_t> pending{VoxelKey{3, 0, 0}.packed(), VoxelKey{1, 0, 0}.packed(),
                                     VoxelKey{3, 0, 0}.packed()};
  seen.add(pending, Eigen::Vector3d::Zero(), 100.0);
  EXPECT_TRUE(pending.empty());
  EXPECT_EQ(seen.keys().size(), 2u);
  EXPECT_TRUE(std::is_sorted(seen.keys().begin(), seen.keys().end()));
  EXPECT_TRUE(seen.contains(VoxelKey{1, 0, 0}.packed()));
  EXPECT_FALSE(seen.contains(VoxelKey{2, 0, 0}.packed()));
  // The robot drives 400 m on and sees a full set of voxels there: the two
  // it left behind are forgotten to make room.
  const Eigen::Vector3d far_sensor{400.0, 0.0, 0.0};
  for (std::int32_t i = 0; static_cast<std::size_t>(i) < SeenSurfaces::kMaxVoxels; ++i) {
    pending.push_back(VoxelKey{1000 + i % 64, i / 64 % 64, i / 4096}.packed());
  }
  seen.add(pending, far_sensor, 100.0);
  EXPECT_EQ(seen.keys().size(), SeenSurfaces::kMaxVoxels);
  EXPECT_FALSE(seen.contains(VoxelKey{1, 0, 0}.packed()));
  EXPECT_TRUE(seen.contains(VoxelKey{1000, 0, 0}.packed()));
  // Back at the start, one more: now those are the far ones.
  pending.push_back(VoxelKey{5, 0, 0}.packed());
  seen.add(pending, Eigen::Vector3d::Zero(), 100.0);
  EXPECT_TRUE(seen.contains(VoxelKey{5, 0, 0}.packed()));
  EXPECT_EQ(seen.keys().size(), 1u);
}

TEST(FreeSpaceChecker, AWallTheMapLostStillHidesWhatItHidFromTheSurvey) {
  // The survey drove along y = 4 (x 2..10) past a wall at y = 10 (x 2..19.8,
  // tile (0,0)) that hid the strip behind it. The map lost the wall (points
  // removed); the run sees it. A place behind it in tile (1,0), at
  // (30, 18), has every line of sight crossing the wall in tile (0,0),
  // 14-18 m before the place.
  auto checker = make_checker();
  add_world(*checker, testing::two_tile_world());
  const SurveyViewpoints survey = survey_along_y4_to_x10();
  const std::vector<std::uint64_t> seen_wall = lost_wall_voxels();
  const Eigen::Vector3d behind{30.0, 18.0, 0.5};
  // Through the map as it is, the lines look clear: seen.
  EXPECT_EQ(hidden_one(*checker, survey, behind, nullptr), 0);
  // Through the wall the run sees: hidden.
  EXPECT_EQ(hidden_one(*checker, survey, behind, &seen_wall), 1);
  // An empty set is no set.
  const std::vector<std::uint64_t> none;
  EXPECT_EQ(hidden_one(*checker, survey, behind, &none), 0);
}

TEST(FreeSpaceChecker, ASeenSurfaceNearThePlaceOrInItsTileDoesNotHideIt) {
  // The twins of the wall above: the same lost wall, places it also stands
  // in front of. At (22, 15) in tile (1,0) the lines cross it 7-9 m before
  // the place: near enough to be the place's own surface at a grazing
  // angle, so it does not count (with no such margin it does). At (10, 15)
  // the wall is in the place's own tile, whose unmapped surfaces are the
  // evidence being judged: seen, whatever the margin.
  auto checker = make_checker();
  add_world(*checker, testing::two_tile_world());
  const SurveyViewpoints survey = survey_along_y4_to_x10();
  const std::vector<std::uint64_t> seen_wall = lost_wall_voxels();
  EXPECT_EQ(hidden_one(*checker, survey, {22.0, 15.0, 0.5}, &seen_wall, 10.0), 0);
  EXPECT_EQ(hidden_one(*checker, survey, {22.0, 15.0, 0.5}, &seen_wall, 0.0), 1);
  EXPECT_EQ(hidden_one(*checker, survey, {10.0, 15.0, 0.5}, &seen_wall, 0.0), 0);
}

}  // namespace
}  // namespace fleetmap
