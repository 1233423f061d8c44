#include "localizer/map_target_manager.hpp"

#include <random>

#include <gtest/gtest.h>

#include "tests/localizer/memory_tile_source.hpp"

namespace fleetmap {
namespace {

// A flat 400 x 400 m ground, 2 points per m² at z = 0.5 m (inside one layer
// of 2 m voxels): 400 tiles of 20 m.
std::vector<Eigen::Vector3d> big_flat_map() {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0.0, 400.0);
  std::normal_distribution<double> n(0.0, 0.02);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 400 * 400 * 2; ++i) points.emplace_back(u(rng), u(rng), 0.5 + n(rng));
  return points;
}

NdtVoxelSettings voxel_settings() {
  NdtVoxelSettings s;
  s.resolution_m = 2.0;
  return s;
}

TEST(MapTargetManager, KeepsABoundedWindowAroundTheRobot) {
  testing::MemoryTileSource source(big_flat_map(), 20.0);
  ASSERT_EQ(source.tile_count(), 400u);
  MapWindowSettings w;
  w.load_radius_m = 50.0;
  w.unload_radius_m = 70.0;
  auto manager = MapTargetManager::create(source, voxel_settings(), w, Eigen::Vector3d(200, 200, 0));
  ASSERT_TRUE(manager.ok()) << manager.status();
  auto& m = **manager;
  const std::size_t bound = m.max_resident_tiles();
  EXPECT_EQ(bound, 64u);  // ceil(140 / 20) + 1 = 8 per axis
  std::size_t max_resident = 0;
  // Drive diagonally across the whole map.
  for (double s = 10.0; s <= 390.0; s += 2.0) {
    const Eigen::Vector3d p(s, s, 0.0);
    if (m.request(p)) m.wait_idle();
    const MapWindowStatus st = m.status();
    max_resident = std::max(max_resident, st.resident_tiles);
    ASSERT_LE(st.resident_tiles, bound);
    EXPECT_EQ(st.pending_tiles, 0u);
  }
  // Every tile within the load radius of the last position is in the target.
  const auto target = m.target();
  const Eigen::Vector3d last(390.0, 390.0, 0.0);
  const auto key = target->key_of(last - target->origin_m() + Eigen::Vector3d(0, 0, 0.5));
  ASSERT_TRUE(key.has_value());
  EXPECT_NE(target->find(*key), nullptr);
  const MapWindowStatus st = m.status();
  EXPECT_GT(st.loads, 100u);
  EXPECT_GT(st.unloads, 50u);
  EXPECT_GT(max_resident, 20u);
  EXPECT_GT(m.memory_bound_bytes(), 0u);
  // A tile at the far corner is never in the target.
  const auto far_key = target->key_of(Eigen::Vector3d(5.0, 5.0, 0.5) - target->origin_m());
  ASSERT_TRUE(far_key.has_value());
  EXPECT_EQ(target->find(*far_key), nullptr);
}

TEST(MapTargetManager, LeavesLowValidityTilesOutAndSurvivesAnUnreachableSource) {
  testing::MemoryTileSource source(big_flat_map(), 20.0);
  source.set_validity(TileKey{10, 10}, 0.2);
  MapWindowSettings w;
  w.load_radius_m = 30.0;
  w.unload_radius_m = 40.0;
  w.min_validity = 0.5;
  auto manager = MapTargetManager::create(source, voxel_settings(), w, Eigen::Vector3d(210, 210, 0));
  ASSERT_TRUE(manager.ok());
  auto& m = **manager;
  m.request(Eigen::Vector3d(210, 210, 0));
  m.wait_idle();
  EXPECT_EQ(m.status().low_validity_tiles, 1u);
  const auto target = m.target();
  const auto inside = target->key_of(Eigen::Vector3d(210.5, 210.5, 0.5) - target->origin_m());
  const auto beside = target->key_of(Eigen::Vector3d(190.5, 210.5, 0.5) - target->origin_m());
  EXPECT_EQ(target->find(*inside), nullptr);
  EXPECT_NE(target->find(*beside), nullptr);

  // The source goes away: the window keeps what it has and says so.
  const std::size_t resident = m.status().resident_tiles;
  source.set_unavailable(true);
  m.request(Eigen::Vector3d(260, 210, 0));
  m.wait_idle();
  EXPECT_TRUE(m.status().listing_failed);
  EXPECT_GT(m.status().resident_tiles, 0u);
  EXPECT_LE(m.status().resident_tiles, resident);
  source.set_unavailable(false);
  m.request(Eigen::Vector3d(270, 210, 0));
  m.wait_idle();
  EXPECT_FALSE(m.status().listing_failed);
  EXPECT_GT(m.status().target_cells, 0u);
}

TEST(MapTargetManager, RejectsBadSettings) {
  testing::MemoryTileSource source(big_flat_map(), 20.0);
  MapWindowSettings w;
  w.unload_radius_m = 10.0;  // below the load radius
  EXPECT_EQ(MapTargetManager::create(source, voxel_settings(), w, Eigen::Vector3d::Zero()).status().code(),
            StatusCode::kInvalidArgument);
  NdtVoxelSettings v = voxel_settings();
  v.resolution_m = 3.0;  // does not divide 20 m
  EXPECT_FALSE(MapTargetManager::create(source, v, MapWindowSettings{}, Eigen::Vector3d::Zero()).ok());
}

}  // namespace
}  // namespace fleetmap
