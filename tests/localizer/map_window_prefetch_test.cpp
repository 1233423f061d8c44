// The map window's ways of taking work off a re-plan's scan
// (MapTargetManager): tiles loaded ahead of the re-plan the robot's motion
// predicts, the target published before the tile listener runs, and, while
// tiles are excluded, the match target published before the full one is
// built. None may change a window: a manager that loads ahead must give,
// re-plan after re-plan, the same targets (every level, bit for bit) and
// tile states as one that loads every tile on demand, and both targets must
// be those built from scratch from the resident tiles.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <future>
#include <map>
#include <mutex>
#include <random>
#include <set>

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

// Releases a blocked listener when a test ends early: a failed expectation
// must not leave the loader blocked.
struct ReleaseOnExit {
  std::promise<void>& promise;
  bool done = false;
  ~ReleaseOnExit() {
    if (!done) promise.set_value();
  }
};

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

TEST(MapWindowPrefetch, TellsTheListenerOfTilesLoadedAhead) {
  testing::MemoryTileSource source(walled_map(), 20.0);
  auto manager = MapTargetManager::create(source, NdtVoxelSettings::with_coarse_factors(1.0, {5, 2}),
                                          window_settings(32), Eigen::Vector3d(60, 200, 0));
  ASSERT_TRUE(manager.ok());
  MapTargetManager& m = **manager;
  std::mutex mutex;
  std::map<TileKey, const LoadedTile*> ahead;  // announced, not yet loaded or dropped
  std::size_t loads = 0, loaded_as_announced = 0, dropped = 0, wrong = 0;
  m.set_tile_listener({[&](const LoadedTile& tile) {
                         std::lock_guard<std::mutex> lock(mutex);
                         ++loads;
                         auto it = ahead.find(tile.info.key);
                         if (it == ahead.end()) return;
                         // Announced tiles load as the object announced.
                         if (it->second == &tile)
                           ++loaded_as_announced;
                         else
                           ++wrong;
                         ahead.erase(it);
                       },
                       {},
                       [&](const LoadedTile& tile) {
                         std::lock_guard<std::mutex> lock(mutex);
                         if (!ahead.emplace(tile.info.key, &tile).second) ++wrong;
                       },
                       [&](TileKey key) {
                         std::lock_guard<std::mutex> lock(mutex);
                         if (ahead.erase(key) == 0) ++wrong;
                         ++dropped;
                       }});
  std::size_t first_loads = 0;
  bool holding = false;  // something announced ahead, not yet loaded
  for (double x = 60.0; x <= 300.0 && !holding; x += 1.0) {
    if (!m.request(Eigen::Vector3d(x, 200.0, 0.0))) continue;
    m.wait_idle();
    if (first_loads == 0) first_loads = m.status().loads;
    if (static_cast<int>(x) % 3 == 0) continue;  // the next plan comes before the loading ahead
    m.wait_loaded_ahead();
    std::lock_guard<std::mutex> lock(mutex);
    holding = x > 200.0 && !ahead.empty();
  }
  ASSERT_TRUE(holding) << "nothing held ahead to drop";
  std::size_t walk_loads = 0;
  {
    std::lock_guard<std::mutex> lock(mutex);
    walk_loads = loads - first_loads;
    EXPECT_GT(loaded_as_announced, walk_loads / 2) << walk_loads << " loads past the first plan";
  }
  // A jump (a relocalization): nothing predicted, what was held is dropped.
  ASSERT_TRUE(m.request(Eigen::Vector3d(100.0, 100.0, 0.0)));
  m.wait_idle();
  m.wait_loaded_ahead();
  std::lock_guard<std::mutex> lock(mutex);
  EXPECT_EQ(wrong, 0u);
  EXPECT_TRUE(ahead.empty()) << ahead.size() << " tiles announced and never loaded or dropped";
  EXPECT_GT(dropped, 0u);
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
  ReleaseOnExit guard{release};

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

// The target of the resident tiles (all, or without the excluded ones) built
// from scratch: the tiles fetched and voxelised again, in key order.
class ScratchTargets {
 public:
  ScratchTargets(TileSource& source, const NdtVoxelSettings& settings) : source_(source), settings_(settings) {}
  std::shared_ptr<const NdtTarget> build(const MapTargetManager& m, const Eigen::Vector3d& around_m, bool with_excluded,
                                         const Eigen::Vector3d& origin_m) {
    std::vector<const TileVoxels*> tiles;
    const TileKey center{static_cast<std::int32_t>(std::floor(around_m.x() / 20.0)),
                         static_cast<std::int32_t>(std::floor(around_m.y() / 20.0))};
    std::set<TileKey> keys;
    for (int ix = -6; ix <= 6; ++ix) {
      for (int iy = -6; iy <= 6; ++iy) keys.insert(TileKey{center.ix + ix, center.iy + iy});
    }
    for (const TileKey& key : keys) {
      const TileWindowState state = m.tile_state(key);
      if (state.presence != TileWindowState::Presence::kResident || (state.excluded && !with_excluded)) continue;
      auto& voxels = voxels_[key];
      if (!voxels) {
        auto tile = source_.fetch(key);
        EXPECT_TRUE(tile.ok()) << tile.status();
        if (!tile.ok()) return nullptr;
        auto computed = compute_tile_voxels((*tile)->cloud, 20.0, settings_);
        EXPECT_TRUE(computed.ok()) << computed.status();
        if (!computed.ok()) return nullptr;
        voxels = std::move(computed).value();
      }
      tiles.push_back(voxels.get());
    }
    auto target = target_from_tiles(tiles, settings_, origin_m);
    EXPECT_TRUE(target.ok()) << target.status();
    return target.ok() ? std::move(target).value() : nullptr;
  }

 private:
  TileSource& source_;
  NdtVoxelSettings settings_;
  std::map<TileKey, std::shared_ptr<const TileVoxels>> voxels_;
};

TEST(MapWindowPhases, PublishesTheMatchTargetBeforeBuildingTheFullOne) {
  testing::MemoryTileSource source(walled_map(), 20.0), scratch_source(walled_map(), 20.0);
  const NdtVoxelSettings voxels = NdtVoxelSettings::with_coarse_factors(1.0, {5, 2});
  auto manager = MapTargetManager::create(source, voxels, window_settings(0), Eigen::Vector3d::Zero());
  ASSERT_TRUE(manager.ok());
  MapTargetManager& m = **manager;
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<bool> block{false};
  m.set_tile_listener({[&](const LoadedTile&) {
                         if (block) released.wait();
                       },
                       {}});
  ReleaseOnExit guard{release};

  const Eigen::Vector3d start(200, 200, 0), next(210, 200, 0);  // the next plan loads tiles to the east
  ASSERT_TRUE(m.request(start));
  m.wait_idle();
  m.exclude_tile(TileKey{11, 10});  // holds the wall at x = 225 m
  ASSERT_TRUE(m.tile_state(TileKey{11, 10}).excluded);
  const auto full_before = m.full_target();
  const auto match_before = m.target();
  ASSERT_LT(match_before->size(), full_before->size());

  block = true;
  ASSERT_TRUE(m.request(next));
  auto target_ready = std::async(std::launch::async, [&] { m.wait_target(); });
  ASSERT_EQ(target_ready.wait_for(60s), std::future_status::ready) << "wait_target() waited for the listener";
  const auto match_after = m.target();
  EXPECT_NE(match_after, match_before);
  EXPECT_NE(match_after->size(), match_before->size()) << "the new tiles are in the match target";
  EXPECT_EQ(m.full_target(), full_before) << "the full target was built before the scan could match";
  auto idle = std::async(std::launch::async, [&] { m.wait_idle(); });
  EXPECT_EQ(idle.wait_for(300ms), std::future_status::timeout) << "wait_idle() did not wait for the listener";
  guard.done = true;
  release.set_value();
  ASSERT_EQ(idle.wait_for(60s), std::future_status::ready);
  EXPECT_NE(m.full_target(), full_before);
  EXPECT_EQ(m.target(), match_after);

  // Both as built from scratch from the resident tiles.
  ScratchTargets scratch(scratch_source, voxels);
  const Eigen::Vector3d origin = m.full_target()->origin_m();
  expect_same_target(*m.full_target(), *scratch.build(m, next, true, origin));
  expect_same_target(*m.target(), *scratch.build(m, next, false, origin));
}

TEST(MapWindowPhases, TargetsWithExcludedTilesAreThoseBuiltFromScratch) {
  testing::MemoryTileSource source(walled_map(), 20.0), scratch_source(walled_map(), 20.0);
  const NdtVoxelSettings voxels = NdtVoxelSettings::with_coarse_factors(1.0, {5, 2});
  MapWindowSettings settings = window_settings(32);
  settings.recenter_distance_m = 60.0;  // some plans move the frame too
  auto manager = MapTargetManager::create(source, voxels, settings, Eigen::Vector3d(60, 200, 0));
  ASSERT_TRUE(manager.ok());
  MapTargetManager& m = **manager;
  ScratchTargets scratch(scratch_source, voxels);
  std::size_t plans = 0, compared_with_exclusion = 0;
  for (double x = 60.0; x <= 330.0; x += 1.0) {
    const Eigen::Vector3d p(x, 200.0 + 0.3 * (x - 60.0), 0.0);
    if (!m.request(p)) continue;
    ++plans;
    m.wait_idle();
    // Tiles judged broken and trusted again along the way, some of them
    // leaving the window while excluded.
    if (plans % 7 == 3) m.exclude_tile(TileKey{static_cast<std::int32_t>(x / 20.0) + 1, 10});
    if (plans % 11 == 10) m.include_tile(TileKey{static_cast<std::int32_t>(x / 20.0) - 1, 10});
    const Eigen::Vector3d origin = m.full_target()->origin_m();
    EXPECT_EQ(m.target()->origin_m(), origin);
    expect_same_target(*m.full_target(), *scratch.build(m, p, true, origin));
    expect_same_target(*m.target(), *scratch.build(m, p, false, origin));
    compared_with_exclusion += m.any_tile_excluded() ? 1 : 0;
    if (plans % 2 == 0) m.wait_loaded_ahead();
  }
  EXPECT_GT(plans, 40u);
  EXPECT_GT(compared_with_exclusion, plans / 2);
}

}  // namespace
}  // namespace fleetmap
