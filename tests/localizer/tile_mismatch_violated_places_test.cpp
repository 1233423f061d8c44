// Violated places (TileMismatchSettings::violated_place_condemn_llr): the
// map voxels a tile's rays pass through, counted as places across windows.
// Damage seen through a few rays a window shows new places window after
// window; an intact tile's stray violation repeats on the same voxels.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <vector>

#include "localizer/tile_mismatch_monitor.hpp"
#include "tests/localizer/mismatch_monitor_fixture.hpp"

namespace fleetmap {
namespace {

// Scans of the two-tile world for `windows` windows in which the robot
// sees tile (1,0) only beyond x = 30.5 m (the part before is hidden,
// parked cars in front, say), every point of it, while the free-space
// checker casts only `max_rays` rays a scan: a tile seen from afar gives
// many clean points and few rays.
struct FarLook {
  std::vector<MismatchReport> reports;
  std::vector<double> condemned_at;
  std::uint64_t rays = 0, violating = 0, points = 0, windows = 0;
};
// The robot drives along y at 1 m/s, so its rays reach the tile from
// another viewpoint every scan.
Eigen::Isometry3d pose_at(int scan) { return testing::pose_xyz_yaw(18.0, 7.0 + 0.1 * scan, 1.5, 0.2); }
FarLook look_from_afar(Scene& scene, int windows, const std::vector<WorldBox>& world, bool moving = true) {
  FarLook out;
  for (int k = 0; k < 5 * windows + 1; ++k) {
    const Eigen::Isometry3d T = pose_at(moving ? k : 0);
    const std::vector<Eigen::Vector3f> dense = testing::simulate_sweep(world, T);
    std::vector<Eigen::Vector3f> sweep;
    for (const Eigen::Vector3f& q : dense) {
      const Eigen::Vector3d p = T * q.cast<double>();
      if (p.x() >= 20.0 && p.x() < 30.5) continue;
      sweep.push_back(q);
    }
    const double t = 0.05 + 0.1 * k;
    auto update = scene.observe(sweep, T, t);
    EXPECT_TRUE(update.ok());
    if (!update.ok()) break;
    for (const MismatchReport& r : update->reports) {
      if (r.key != TileKey{1, 0}) continue;
      const auto d = nlohmann::json::parse(r.detail_json);
      out.rays += d.at("rays").get<std::uint64_t>();
      out.violating += d.at("violating_rays").get<std::uint64_t>();
      out.points += d.at("points").get<std::uint64_t>();
      ++out.windows;
    }
    out.reports.insert(out.reports.end(), update->reports.begin(), update->reports.end());
    if (!update->became_broken.empty()) out.condemned_at.push_back(t);
  }
  return out;
}

// The test on, at the 8 nats it was built with (off by default).
constexpr double kPlaceCondemnLlr = 8.0;

TileMismatchSettings few_rays() {
  TileMismatchSettings s;
  s.violated_place_condemn_llr = kPlaceCondemnLlr;
  s.free_space.max_rays = 30;
  s.ok_report_interval_s = 0.0;  // every window reported: the counts below
  return s;
}

std::vector<WorldBox> with_demolished_wall() {
  auto map_world = testing::two_tile_world();
  map_world.push_back({{30.0, 4.0, 0.0}, {30.3, 16.0, 3.5}});  // demolished since the survey
  return map_world;
}

TEST(ViolatedPlaces, ADemolishedWallSeenThroughFewRaysAmongCleanPointsIsCondemnedSooner) {
  // Few rays a window reach the wall's place, a third of them through it,
  // fewer than min_violating_rays, and the tile's points beyond it are all
  // explained: the joint test's clean points outweigh the violating rays,
  // and the window test holds each window at just under one broken window
  // (kFewRaysStrength), so it needs three. As the robot drives by, the rays
  // cross other voxels of the wall window after window: new places.
  const TileMismatchSettings s = few_rays();
  TileMismatchSettings off = s;
  off.violated_place_condemn_llr = 0.0;
  Scene without(with_demolished_wall(), off);
  const FarLook before = look_from_afar(without, 12, testing::two_tile_world());
  ASSERT_GT(before.windows, 0u);
  ASSERT_GT(before.violating, 0u);
  ASSERT_LT(before.violating, s.min_violating_rays * before.windows);
  ASSERT_GT(before.points, 50 * before.rays);  // many clean points, few rays
  ASSERT_EQ(before.condemned_at.size(), 1u);
  EXPECT_GE(before.condemned_at[0], 1.55 - 1e-9);  // the 3rd window's close at the earliest
  EXPECT_LT(without.monitor->observation_evidence(TileKey{1, 0}), s.observation_condemn_llr);
  Scene scene(with_demolished_wall(), s);
  const FarLook look = look_from_afar(scene, 12, testing::two_tile_world());
  ASSERT_EQ(look.condemned_at.size(), 1u);
  EXPECT_LE(look.condemned_at[0], 1.05 + 1e-9);  // by the 2nd window's close
  EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  EXPECT_NE(scene.monitor->judgement(TileKey{0, 0}), TileJudgement::kBroken);
  bool places_condemn = false;
  for (const MismatchReport& r : look.reports) {
    if (r.key == TileKey{1, 0}) places_condemn |= nlohmann::json::parse(r.detail_json).at("places_condemn").get<bool>();
  }
  EXPECT_TRUE(places_condemn);
}

TEST(ViolatedPlaces, RaysThroughTheSamePlacesWindowAfterWindowAreOneObservation) {
  // The robot stands still: its rays cross the same few voxels of the map
  // every window (as an intact tile's stray voxel is crossed again and
  // again). Counted once, they add evidence in the first window only, and
  // the clean rays of the later ones take it back; without the memory every
  // window would add its capped 4 nats and the second would condemn. The
  // place test alone (the window test's sum and the joint test off).
  TileMismatchSettings s;
  s.violated_place_condemn_llr = kPlaceCondemnLlr;
  s.condemn_evidence = 1e9;  // judged and reported every window, never condemned by it
  s.observation_condemn_llr = 0.0;
  s.free_space.max_rays = 60;
  s.ok_report_interval_s = 0.0;
  Scene scene(with_demolished_wall(), s);
  const FarLook look = look_from_afar(scene, 40, testing::two_tile_world(), /*moving=*/false);
  std::uint64_t windows = 0;
  double first_window_llr = 0.0;
  for (const MismatchReport& r : look.reports) {
    if (r.key != TileKey{1, 0}) continue;
    const auto d = nlohmann::json::parse(r.detail_json);
    if (windows++ == 0) first_window_llr = d.at("place_llr").get<double>();
  }
  ASSERT_GT(windows, 0u);
  EXPECT_GE(look.violating, s.min_violating_rays * windows) << look.violating;  // crossed every window
  EXPECT_GT(first_window_llr, 0.0);
  EXPECT_TRUE(look.condemned_at.empty());
  EXPECT_LT(scene.monitor->place_evidence(TileKey{1, 0}), first_window_llr);
}

// The places test alone: the window test's sum and the joint test off.
TileMismatchSettings places_alone() {
  TileMismatchSettings s;
  s.violated_place_condemn_llr = kPlaceCondemnLlr;
  s.condemn_evidence = 1e9;  // judged and reported every window, never condemned by it
  s.observation_condemn_llr = 0.0;
  s.ok_report_interval_s = 0.0;
  return s;
}

// Drives east along y = 2 m past tile (1,0), scanning `world`, for `windows`
// windows; whether and when the tile was condemned, and its place counts.
struct DrivePast {
  std::vector<double> condemned_at;
  std::uint64_t violating = 0, foliage_places = 0, new_places = 0;
  bool places_condemn = false;
};
DrivePast drive_past(Scene& scene, const std::vector<WorldBox>& world, int windows) {
  DrivePast out;
  out.condemned_at = drive_east_past_tile_1_0(scene, world, windows, [&](const nlohmann::json& d) {
    out.violating += d.at("violating_rays").get<std::uint64_t>();
    out.foliage_places += d.at("violated_foliage_places").get<std::uint64_t>();
    out.new_places += d.at("violated_new_places").get<std::uint64_t>();
    out.places_condemn |= d.at("places_condemn").get<bool>();
  });
  return out;
}

TEST(ViolatedPlaces, RaysThroughSparseVoxelsInTheSurveysFoliageAreNoPlaces) {
  // The map: a row of crowns (x 20.4..38.8, y 8..12, z 0.5..3.5) and, 0.4-0.8 m south of it,
  // twigs too sparse for the volume test and two voxels from the crown,
  // beyond the fringe rule's 3x3x3 block. The crown is bare now: the rays
  // to the north wall pass where the twigs were, new voxels of them window
  // after window as the robot drives by. What foliage does (Beer-Lambert),
  // as the survey's own points around them say; without the rule the
  // twigs' voxels are places and condemn the tile.
  const std::vector<testing::FoliageBox> crown{{{20.4, 8.0, 0.5}, {38.8, 12.0, 3.5}, 3.0}};
  std::vector<Eigen::Vector3d> map = testing::sample_world(testing::two_tile_world(), 40.0, 3);
  const auto leaves = testing::sample_foliage(crown, 1000.0, 8);
  map.insert(map.end(), leaves.begin(), leaves.end());
  for (double x = 20.45; x < 38.8; x += 0.1) {
    for (double z = 0.55; z < 3.5; z += 0.1) map.push_back({x, 7.4, z});
  }
  TileMismatchSettings s = places_alone();
  s.free_space.max_rays = 30;                    // few rays a scan: each new place is crossed by a ray or two
  s.survey_foliage_rays_are_vegetation = false;  // the places test's own rule alone (survey_foliage_rays_test.cpp)
  TileMismatchSettings off = s;
  off.place_foliage_radius_voxels = 0;
  Scene without(map, off);
  const DrivePast before = drive_past(without, testing::two_tile_world(), 12);
  ASSERT_GT(before.violating, 0u);
  EXPECT_TRUE(before.places_condemn) << before.violating << " violating, " << before.new_places << " places, "
                                     << without.monitor->place_evidence(TileKey{1, 0}) << " nats";
  ASSERT_FALSE(before.condemned_at.empty());
  EXPECT_EQ(before.foliage_places, 0u);
  Scene scene(map, s);
  const DrivePast look = drive_past(scene, testing::two_tile_world(), 12);
  EXPECT_GT(look.violating, 0u);
  EXPECT_GT(look.foliage_places, look.new_places);
  EXPECT_FALSE(look.places_condemn);
  EXPECT_TRUE(look.condemned_at.empty());
  EXPECT_LT(scene.monitor->place_evidence(TileKey{1, 0}), kPlaceCondemnLlr);
}

TEST(ViolatedPlaces, BadFoliageSettingsAreRefused) {
  for (int radius : {-1, 5}) {
    TileMismatchSettings s;
    s.place_foliage_radius_voxels = radius;
    EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument) << radius;
  }
  for (double share : {-0.1, 1.5}) {
    TileMismatchSettings s;
    s.place_foliage_min_share = share;
    EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument) << share;
  }
  TileMismatchSettings s;
  s.place_foliage_min_voxels = 0;
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
}

TEST(ViolatedPlaces, ANegativeThresholdIsRefused) {
  TileMismatchSettings s;
  s.violated_place_condemn_llr = -1.0;
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
