// Persistent new structure (TileMismatchSettings::
// new_structure_persistent_windows, new_structure_surface.hpp): a surface the
// map lacks whose sparse returns hop between voxels, hit in too few scans of
// any one window to be static there, is hit window after window and counted
// as new structure; a car driving past does not stay at one place.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <vector>

#include "localizer/new_structure_surface.hpp"
#include "localizer/tile_mismatch_monitor.hpp"
#include "tests/localizer/mismatch_monitor_fixture.hpp"

namespace fleetmap {
namespace {

TEST(NewStructureSurface, CountsTheDistinctWindowsAVoxelWasHitIn) {
  NewStructureSurface s;
  const std::vector<std::uint64_t> a{1, 5, 9}, b{5, 9, 12}, c{9};
  EXPECT_EQ(s.add(a, 0, 2, 100), 0u);
  EXPECT_EQ(s.add(a, 0, 2, 100), 0u);  // the same window again: not a second window
  EXPECT_EQ(s.windows_of(5), 1u);
  EXPECT_EQ(s.add(b, 1, 2, 100), 2u);  // 5 and 9 reach two windows
  EXPECT_EQ(s.add(c, 2, 2, 100), 0u);  // 9 has reached them already
  EXPECT_EQ(s.confirmed(), 2u);
  EXPECT_EQ(s.windows_of(1), 1u);
  EXPECT_EQ(s.windows_of(5), 2u);
  EXPECT_EQ(s.windows_of(9), 3u);
  EXPECT_EQ(s.windows_of(12), 1u);
  EXPECT_EQ(s.windows_of(7), 0u);  // never hit
  EXPECT_EQ(s.voxels(), 4u);
  // Bounded: voxels beyond the cap are not kept, those held still count.
  NewStructureSurface capped;
  capped.add(a, 0, 2, 2);
  EXPECT_EQ(capped.voxels(), 2u);
  capped.add(a, 1, 2, 2);
  EXPECT_EQ(capped.windows_of(5), 2u);
  EXPECT_EQ(capped.windows_of(9), 0u);
  capped.clear();
  EXPECT_EQ(capped.voxels(), 0u);
  EXPECT_EQ(capped.confirmed(), 0u);
}

TEST(NewStructureSurface, BadSettingsAreRejected) {
  TileMismatchSettings s;
  s.new_structure_persistent_windows = 1001;
  EXPECT_EQ(s.validate().code(), StatusCode::kInvalidArgument);
  s.new_structure_persistent_windows = 5;
  EXPECT_TRUE(s.validate().ok());
}

struct Seen {
  bool condemned = false;
  std::uint64_t max_static_points = 0, persistent_points = 0;
  std::uint32_t max_clusters = 0;
};

// 6 s of scans at 10 Hz from kSensor of two_tile_world plus what
// `boxes_at(scan)` adds (the map: two_tile_world alone).
template <typename BoxesAt>
Seen watch(std::uint32_t persistent_windows, BoxesAt boxes_at) {
  TileMismatchSettings s;
  s.ok_report_interval_s = 0.0;
  s.new_structure_persistent_windows = persistent_windows;
  Scene scene(testing::two_tile_world(), s);
  Seen seen;
  for (int k = 0; k < 61; ++k) {
    std::vector<WorldBox> world = testing::two_tile_world();
    for (const WorldBox& b : boxes_at(k)) world.push_back(b);
    auto update = scene.observe(testing::simulate_sweep(world, kSensor), kSensor, 0.05 + 0.1 * k);
    EXPECT_TRUE(update.ok());
    if (!update.ok()) break;
    for (const TileKey& key : update->became_broken) seen.condemned = seen.condemned || key == TileKey{1, 0};
    for (const MismatchReport& r : update->reports) {
      if (r.key != TileKey{1, 0}) continue;
      const auto d = nlohmann::json::parse(r.detail_json);
      seen.max_static_points = std::max(seen.max_static_points, d.at("static_unsupported").get<std::uint64_t>());
      seen.persistent_points += d.at("persistent_points").get<std::uint64_t>();
      seen.max_clusters = std::max(seen.max_clusters, d.at("static_clusters").get<std::uint32_t>());
    }
  }
  return seen;
}

// A hoarding 12 m long and 3 m tall 12 m east of the sensor, in tile
// (1,0), sampled sparsely as from afar: each scan returns from one of its
// five 2.4 m bays in turn, so a voxel is hit in one scan of each window
// (never static by min_static_scans) but in every window.
std::vector<WorldBox> sparse_hoarding(int scan) {
  const double y0 = 4.0 + 2.4 * (scan % 5);
  return {{{30.0, y0, 0.0}, {30.1, y0 + 2.4, 3.0}}};
}

TEST(TileMismatchMonitor, ASparselySampledHoardingHitEveryWindowIsNewStructure) {
  const Seen off = watch(0, sparse_hoarding);
  EXPECT_EQ(off.max_static_points, 0u);  // min_static_scans alone: nothing static
  EXPECT_FALSE(off.condemned);
  EXPECT_EQ(off.persistent_points, 0u);
  const Seen on = watch(5, sparse_hoarding);
  EXPECT_GT(on.persistent_points, 0u);
  EXPECT_GT(on.max_static_points, 0u);
  EXPECT_TRUE(on.condemned) << on.max_static_points;
  // Persistent voxels add returns, not places: the places (clusters) are
  // the window's own static voxels, none here (bridged, they would merge a
  // far surface's places into one, which the range weight takes for a
  // compact object: urban-corrupt-s184 (7,-4)).
  EXPECT_EQ(on.max_clusters, 0u);
}

// A car (4.5 x 1.8 x 1.5 m) driving north at 4 m/s, 12 m east of the
// sensor: its side returns at the same voxels for about 1.2 s, so in at
// most four windows: never persistent in five.
std::vector<WorldBox> car(int scan) {
  const double y = -4.0 + 0.4 * scan;
  return {{{30.0, y, 0.0}, {31.8, y + 4.5, 1.5}}};
}

TEST(TileMismatchMonitor, ACarDrivingPastIsNeverPersistent) {
  const Seen on = watch(5, car), off = watch(0, car);
  EXPECT_EQ(on.persistent_points, 0u);
  EXPECT_EQ(on.max_static_points, off.max_static_points);
  EXPECT_EQ(on.condemned, off.condemned);
}

}  // namespace
}  // namespace fleetmap
