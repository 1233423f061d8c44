// The map window's two ways of taking work off a re-plan's scan
// (MapTargetManager): tiles loaded ahead of the re-plan the robot's motion
// predicts, and the target published before the tile listener runs. Neither
// may change a window: a manager that loads ahead must give, re-plan after
// re-plan, the same targets (every level, bit for bit) and tile states as
// one that loads every tile on demand.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <future>
#include <random>

#include "localizer/map_target_manager.hpp"
#include "tests/localizer/memory_tile_source.hpp"

namespace fleetmap {
namespace {

using namespace std::chrono_literals;

// A 400 x 400 m ground with walls every 50 m along both axes (so cells
// differ from tile to tile): 400 tiles of 20 m.
std::vector<Eigen::Vector3d> walled_map() {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.0, 400.0), h(0.0, 4.0);
  std::normal_distribution<double> n(0.0, 0.03);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 400 * 400; ++i) points.emplace_back(u(rng), u(rng), 0.3 + n(rng));
  for (double wall = 25.0; wall < 400.0; wall += 50.0) {
    for (int i = 0; i < 8000; ++i) {
      points.emplace_back(wall + n(rng), u(rng), h(rng));
      points.emplace_back(u(rng), wall + n(rng), h(rng));
    }
  }
  return points;
}

MapWindowSettings window_settings(std::size_t max_prefetched_tiles) {
  MapWindowSettings w;
  w.load_radius_m = 50.0;
  w.unload_radius_m = 70.0;
  w.max_prefetched_tiles = max_prefetched_tiles;
  return w;
}

void expect_same_level(const NdtTarget& a, const NdtTarget& b) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.resolution_m(), b.resolution_m());
  EXPECT_EQ(a.origin_m(), b.origin_m());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.keys()[i].packed(), b.keys()[i].packed()) << "cell " << i;
    ASSERT_EQ(std::memcmp(&a.cells()[i], &b.cells()[i], sizeof(NdtTarget::Cell)), 0) << "cell " << i;
    ASSERT_EQ(std::memcmp(&a.packed_cells()[i], &b.packed_cells()[i], sizeof(NdtTarget::PackedCell)), 0);
  }
  // Same cells under the same keys through the lookup table.
  for (const VoxelKey& key : a.keys()) ASSERT_EQ(a.cell_index(key), b.cell_index(key));
}

void expect_same_target(const NdtTarget& a, const NdtTarget& b) {
  expect_same_level(a, b);
  ASSERT_EQ(a.coarse_levels().size(), b.coarse_levels().size());
  for (std::size_t i = 0; i < a.coarse_levels().size(); ++i) {
    expect_same_level(*a.coarse_levels()[i], *b.coarse_levels()[i]);
  }
}

TEST(MapWindowPrefetch, GivesTheWindowsOfLoadingOnDemand) {
  const auto points = walled_map();
  testing::MemoryTileSource demand_source(points, 20.0), ahead_source(points, 20.0);
  NdtVoxelSettings voxels = NdtVoxelSettings::with_coarse_factors(1.0, {5, 2});
  const Eigen::Vector3d start(60.0, 200.0, 0.0);
  auto demand = MapTargetManager::create(demand_source, voxels, window_settings(0), start);
  auto ahead = MapTargetManager::create(ahead_source, voxels, window_settings(32), start);
  ASSERT_TRUE(demand.ok()) << demand.status();
  ASSERT_TRUE(ahead.ok()) << ahead.status();
  MapTargetManager& d = **demand;
  MapTargetManager& a = **ahead;

  // East along a street, a right angle north, then diagonally back south-west
  // (the turns are where the prediction misses), 1 m per scan.
  std::vector<Eigen::Vector3d> path;
  for (double x = 60.0; x <= 300.0; x += 1.0) path.emplace_back(x, 200.0, 0.0);
  for (double y = 201.0; y <= 330.0; y += 1.0) path.emplace_back(300.0, y, 0.0);
  for (double s = 1.0; s <= 150.0; s += 1.0) path.emplace_back(300.0 - s, 330.0 - s, 0.0);

  std::size_t plans = 0, first_loads = 0;
  for (std::size_t i = 0; i < path.size(); ++i) {
    const Eigen::Vector3d& p = path[i];
    const bool replanned = d.request(p);
    ASSERT_EQ(a.request(p), replanned);
    if (!replanned) continue;
    ++plans;
    d.wait_idle();
    a.wait_target();
    expect_same_target(*d.target(), *a.target());
    a.wait_idle();
    expect_same_target(*d.full_target(), *a.full_target());
    if (plans == 1) first_loads = a.status().loads;
    // Tile states across the window and a little beyond.
    for (int ix = -5; ix <= 5; ++ix) {
      for (int iy = -5; iy <= 5; ++iy) {
        const TileKey key{static_cast<std::int32_t>(std::floor(p.x() / 20.0)) + ix,
                          static_cast<std::int32_t>(std::floor(p.y() / 20.0)) + iy};
        const TileWindowState sd = d.tile_state(key), sa = a.tile_state(key);
        ASSERT_EQ(sd.presence, sa.presence);
        ASSERT_EQ(sd.version, sa.version);
        ASSERT_EQ(sd.cells, sa.cells);
        ASSERT_EQ(sd.excluded, sa.excluded);
      }
    }
    // A tile judged broken, and later trusted again, on both.
    if (plans == 20) {
      const TileKey broken{static_cast<std::int32_t>(p.x() / 20.0) + 1, static_cast<std::int32_t>(p.y() / 20.0)};
      d.exclude_tile(broken);
      a.exclude_tile(broken);
      ASSERT_TRUE(a.any_tile_excluded());
      expect_same_target(*d.target(), *a.target());
    }
    if (plans == 40) {
      for (MapTargetManager* m : {&d, &a}) {
        for (int ix = -10; ix <= 30; ++ix) m->include_tile(TileKey{ix, 10});
      }
    }
    // Most scans leave the loader time to load ahead; some do not (the
    // next plan then comes first), as under load.
    if (i % 3 != 0) a.wait_loaded_ahead();
  }
  const MapWindowStatus sd = d.status(), sa = a.status();
  EXPECT_GT(plans, 100u);
  EXPECT_EQ(sd.loads, sa.loads);
  EXPECT_EQ(sd.unloads, sa.unloads);
  EXPECT_EQ(sd.resident_tiles, sa.resident_tiles);
  EXPECT_EQ(sd.target_cells, sa.target_cells);
  EXPECT_EQ(sd.prefetched, 0u);
  EXPECT_EQ(sd.prefetch_hits, 0u);
  // Past the first plan most loads were done ahead.
  EXPECT_GT(sa.prefetch_hits, (sa.loads - first_loads) / 2) << sa.loads << " loads, " << first_loads << " first";
  EXPECT_GE(sa.prefetched, sa.prefetch_hits);
  EXPECT_LE(sa.prefetched, sa.loads);
}

TEST(MapWindowPrefetch, LoadsNothingAheadWhenSwitchedOffOrWithoutMotion) {
  testing::MemoryTileSource source(walled_map(), 20.0);
  auto manager = MapTargetManager::create(source, NdtVoxelSettings::with_coarse_factors(1.0, {}), window_settings(32),
                                          Eigen::Vector3d::Zero());
  ASSERT_TRUE(manager.ok());
  MapTargetManager& m = **manager;
  ASSERT_TRUE(m.request(Eigen::Vector3d(200, 200, 0)));
  m.wait_loaded_ahead();
  EXPECT_EQ(m.status().prefetched, 0u) << "one plan predicts no motion";
  // A jump (a relocalization) is no motion to extrapolate.
  ASSERT_TRUE(m.request(Eigen::Vector3d(300, 300, 0)));
  m.wait_loaded_ahead();
  EXPECT_EQ(m.status().prefetched, 0u);
  ASSERT_TRUE(m.request(Eigen::Vector3d(305, 300, 0)));
  m.wait_loaded_ahead();
  EXPECT_GT(m.status().prefetched, 0u);
  EXPECT_LE(m.status().prefetched, 32u);

  MapWindowSettings too_many = window_settings(500);
  EXPECT_EQ(MapTargetManager::create(source, NdtVoxelSettings{}, too_many, Eigen::Vector3d::Zero()).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(MapWindowPhases, PublishesTheTargetBeforeTheListenerRuns) {
  testing::MemoryTileSource source(walled_map(), 20.0);
  auto manager = MapTargetManager::create(source, NdtVoxelSettings::with_coarse_factors(1.0, {}), window_settings(0),
                                          Eigen::Vector3d::Zero());
  ASSERT_TRUE(manager.ok());
  MapTargetManager& m = **manager;
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<std::size_t> listened{0};
  m.set_tile_listener({[&](const LoadedTile&) {
                         released.wait();
                         ++listened;
                       },
                       {}});
  std::future<void> target_ready, idle;
  struct ReleaseOnExit {  // a failed expectation must not leave the loader blocked
    std::promise<void>& promise;
    bool done = false;
    ~ReleaseOnExit() {
      if (!done) promise.set_value();
    }
  } guard{release};

  ASSERT_TRUE(m.request(Eigen::Vector3d(200, 200, 0)));
  target_ready = std::async(std::launch::async, [&] { m.wait_target(); });
  ASSERT_EQ(target_ready.wait_for(60s), std::future_status::ready) << "wait_target() waited for the listener";
  EXPECT_GT(m.target()->size(), 0u);
  EXPECT_EQ(m.tile_state(TileKey{10, 10}).presence, TileWindowState::Presence::kResident);
  EXPECT_EQ(listened.load(), 0u);
  idle = std::async(std::launch::async, [&] { m.wait_idle(); });
  EXPECT_EQ(idle.wait_for(300ms), std::future_status::timeout) << "wait_idle() did not wait for the listener";
  guard.done = true;
  release.set_value();
  ASSERT_EQ(idle.wait_for(60s), std::future_status::ready);
  EXPECT_EQ(listened.load(), m.status().resident_tiles);
}

}  // namespace
}  // namespace fleetmap
