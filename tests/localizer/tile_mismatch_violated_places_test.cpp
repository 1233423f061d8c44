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

TEST(ViolatedPlaces, ANegativeThresholdIsRefused) {
  TileMismatchSettings s;
  s.violated_place_condemn_llr = -1.0;
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
