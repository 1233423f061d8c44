#include "localizer/ndt_voxel_map.hpp"

#include <map>
#include <random>

#include <gtest/gtest.h>

#include "localizer/ndt_target.hpp"

namespace fleetmap {
namespace {

constexpr double kTileSize = 20.0;

// Random points over tiles (ix, iy) in [0, 2) x [-1, 1), far from the origin
// in z to exercise the offsets, as TileClouds relative to their origins.
std::map<TileKey, TileCloud> random_tiles(unsigned seed, std::size_t points_per_tile) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, static_cast<float>(kTileSize));
  std::uniform_real_distribution<float> uz(100.0f, 103.0f);
  std::map<TileKey, TileCloud> tiles;
  for (int ix = 0; ix < 2; ++ix) {
    for (int iy = -1; iy < 1; ++iy) {
      TileCloud cloud;
      cloud.key = {ix, iy};
      for (std::size_t i = 0; i < points_per_tile; ++i) cloud.points.push_back({u(rng), u(rng), uz(rng), 0.0f});
      tiles[cloud.key] = cloud;
    }
  }
  return tiles;
}

std::vector<Eigen::Vector3d> to_map_frame(const std::map<TileKey, TileCloud>& tiles) {
  std::vector<Eigen::Vector3d> out;
  for (const auto& [key, cloud] : tiles) {
    for (const auto& p : cloud.points) {
      out.emplace_back(key.ix * kTileSize + static_cast<double>(p.x_m), key.iy * kTileSize + static_cast<double>(p.y_m),
                       static_cast<double>(p.z_m));
    }
  }
  return out;
}

// Cells keyed by voxel, for order-independent comparison.
std::map<VoxelKey, NdtTarget::Cell> cells_by_key(const NdtTarget& target) {
  std::map<VoxelKey, NdtTarget::Cell> out;
  for (std::size_t i = 0; i < target.size(); ++i) out.emplace(target.keys()[i], target.cells()[i]);
  return out;
}

void expect_same_cells(const NdtTarget& a, const NdtTarget& b, double tolerance) {
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.origin_m(), b.origin_m());
  const auto ca = cells_by_key(a), cb = cells_by_key(b);
  for (const auto& [key, cell] : ca) {
    const auto it = cb.find(key);
    ASSERT_NE(it, cb.end()) << "voxel " << key << " missing";
    EXPECT_LE((cell.mean_m - it->second.mean_m).norm(), tolerance) << key;
    EXPECT_LE((cell.inverse_covariance - it->second.inverse_covariance).norm(),
              tolerance * std::max(1.0, cell.inverse_covariance.norm()))
        << key;
    // And the lookup table finds the same cell.
    const NdtTarget::Cell* found = a.find(key);
    ASSERT_NE(found, nullptr);
    EXPECT_EQ(found->mean_m, cell.mean_m);
  }
}

TEST(NdtVoxelMap, ComposingTilesEqualsBuildingFromAllPoints) {
  const auto tiles = random_tiles(11, 20000);
  NdtVoxelSettings settings;
  settings.resolution_m = 2.0;
  const Eigen::Vector3d origin(15.0, -3.0, 100.0);
  auto map = NdtVoxelMap::create(settings, kTileSize, origin);
  ASSERT_TRUE(map.ok()) << map.status();
  for (const auto& [key, cloud] : tiles) ASSERT_TRUE((*map)->add_tile(cloud).ok());

  auto reference = NdtTarget::from_points(to_map_frame(tiles), settings, origin);
  ASSERT_TRUE(reference.ok()) << reference.status();
  const auto composed = (*map)->target();
  EXPECT_GT(composed->size(), 300u);
  expect_same_cells(*composed, **reference, 1e-9);
}

TEST(NdtVoxelMap, CoarseLevelsComposedPerTileEqualLevelsBuiltFromAllPoints) {
  const auto tiles = random_tiles(12, 20000);
  const NdtVoxelSettings settings = NdtVoxelSettings::with_coarse_factors(1.0, {5, 2});
  const Eigen::Vector3d origin(7.0, -13.0, 101.0);
  auto map = NdtVoxelMap::create(settings, kTileSize, origin);
  ASSERT_TRUE(map.ok()) << map.status();
  for (const auto& [key, cloud] : tiles) ASSERT_TRUE((*map)->add_tile(cloud).ok());
  auto direct = NdtTarget::from_points(to_map_frame(tiles), settings, origin);
  ASSERT_TRUE(direct.ok()) << direct.status();
  const auto composed = (*map)->target();
  ASSERT_EQ(composed->coarse_levels().size(), 2u);
  ASSERT_EQ((*direct)->coarse_levels().size(), 2u);
  expect_same_cells(*composed, **direct, 1e-9);
  for (std::size_t i = 0; i < 2; ++i) {
    const NdtTarget& level = *composed->coarse_levels()[i];
    EXPECT_DOUBLE_EQ(level.resolution_m(), settings.coarse_resolution_m(i));
    // One target frame for all levels, snapped to a 10 m corner (lcm of 5 and 2).
    EXPECT_EQ(level.origin_m(), composed->origin_m());
    EXPECT_EQ(composed->origin_m(), Eigen::Vector3d(0.0, -20.0, 100.0));
    EXPECT_GT(level.size(), 0u);
    EXPECT_LT(level.size(), composed->size());
    expect_same_cells(level, *(*direct)->coarse_levels()[i], 1e-9);
  }
  // Removing a tile updates every level.
  ASSERT_TRUE((*map)->remove_tile(tiles.begin()->first).ok());
  EXPECT_LT((*map)->target()->coarse_levels()[0]->size(), composed->coarse_levels()[0]->size());
}

TEST(NdtVoxelMap, RefusesCoarseLevelsThatDoNotDivideTheTile) {
  // 20 one-metre voxels per tile edge: a 3 m level would straddle tiles.
  auto map = NdtVoxelMap::create(NdtVoxelSettings::with_coarse_factors(1.0, {3}), kTileSize, Eigen::Vector3d::Zero());
  EXPECT_EQ(map.status().code(), StatusCode::kInvalidArgument);
  TileCloud cloud;
  cloud.key = {0, 0};
  EXPECT_EQ(compute_tile_voxels(cloud, kTileSize, NdtVoxelSettings::with_coarse_factors(1.0, {3})).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(NdtVoxelMap, RemovingATileRestoresThePreviousTarget) {
  auto tiles = random_tiles(12, 5000);
  NdtVoxelSettings settings;
  settings.resolution_m = 1.0;
  auto map = NdtVoxelMap::create(settings, kTileSize, Eigen::Vector3d(5.0, 5.0, 0.0));
  ASSERT_TRUE(map.ok());
  ASSERT_TRUE((*map)->add_tile(tiles.at({0, 0})).ok());
  ASSERT_TRUE((*map)->add_tile(tiles.at({1, 0})).ok());
  const auto before = (*map)->target();

  auto extra = compute_tile_voxels(tiles.at({1, -1}), kTileSize, settings);  // as a loader thread would
  ASSERT_TRUE(extra.ok());
  ASSERT_TRUE((*map)->update({*extra}, {}).ok());
  const auto with_extra = (*map)->target();
  EXPECT_EQ(with_extra->size(), before->size() + (*extra)->voxels.size());
  EXPECT_EQ(before->size(), cells_by_key(*before).size());  // the old snapshot is untouched

  ASSERT_TRUE((*map)->remove_tile({1, -1}).ok());
  expect_same_cells(*(*map)->target(), *before, 0.0);
  EXPECT_EQ((*map)->tiles().size(), 2u);
}

TEST(NdtVoxelMap, RefusesResolutionThatDoesNotDivideTheTile) {
  NdtVoxelSettings settings;
  settings.resolution_m = 3.0;
  const auto map = NdtVoxelMap::create(settings, kTileSize, Eigen::Vector3d::Zero());
  EXPECT_EQ(map.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(map.status().message().find("divide"), std::string::npos);
  TileCloud cloud;
  EXPECT_EQ(compute_tile_voxels(cloud, kTileSize, settings).status().code(), StatusCode::kInvalidArgument);
}

TEST(NdtVoxelMap, RefusesTilesComputedWithOtherSettings) {
  NdtVoxelSettings settings;
  auto map = NdtVoxelMap::create(settings, kTileSize, Eigen::Vector3d::Zero());
  ASSERT_TRUE(map.ok());
  NdtVoxelSettings other = settings;
  other.resolution_m = 2.0;
  auto tile = compute_tile_voxels(random_tiles(1, 100).at({0, 0}), kTileSize, other);
  ASSERT_TRUE(tile.ok());
  EXPECT_EQ((*map)->update({*tile}, {}).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE((*map)->target()->empty());
}

TEST(NdtVoxelMap, PointsOnTheFarTileBorderStayInTheTile) {
  TileCloud cloud;
  cloud.key = {3, -2};
  for (int i = 0; i < 10; ++i) {
    cloud.points.push_back({static_cast<float>(kTileSize), 0.05f * static_cast<float>(i), 0.02f * static_cast<float>(i), 0.0f});
  }
  NdtVoxelSettings settings;
  auto tile = compute_tile_voxels(cloud, kTileSize, settings);
  ASSERT_TRUE(tile.ok());
  ASSERT_EQ((*tile)->stats.size(), 1u);
  EXPECT_EQ((*tile)->stats[0].key.ix, 3 * 20 + 19);  // last voxel of tile 3, not the first of tile 4
}

}  // namespace
}  // namespace fleetmap
