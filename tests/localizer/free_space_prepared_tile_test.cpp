// FreeSpaceChecker's tiles built ahead (prepare_tile, for tiles the map
// window loads ahead of a re-plan): putting a prepared tile in place must
// give the checker exactly what building it on add_tile gives, and a
// prepared tile is only used for the very cloud it was built from.
#include <gtest/gtest.h>

#include <map>

#include "localizer/free_space_checker.hpp"
#include "tests/localizer/free_space_checker_fixture.hpp"

namespace fleetmap {
namespace {

TEST(FreeSpacePreparedTile, PutsInPlaceWhatAddTileWouldBuild) {
  const auto world = testing::two_tile_world();
  const std::map<TileKey, TileCloud> tiles = testing::cut_tiles(testing::sample_world(world, 40.0, 7), kTile);
  auto built = make_checker(), prepared = make_checker();
  for (const auto& [key, cloud] : tiles) {
    ASSERT_TRUE(built->add_tile(cloud).ok());
    ASSERT_TRUE(prepared->prepare_tile(cloud).ok());
    EXPECT_FALSE(prepared->has_tile(key)) << "a prepared tile is not resident yet";
  }
  EXPECT_EQ(prepared->prepared_tiles(), tiles.size());
  for (const auto& [key, cloud] : tiles) ASSERT_TRUE(prepared->add_tile(cloud).ok());
  EXPECT_EQ(prepared->prepared_tiles(), 0u);
  ASSERT_EQ(prepared->tile_count(), built->tile_count());
  for (const auto& [key, cloud] : tiles) {
    EXPECT_EQ(prepared->occupied_voxels(key), built->occupied_voxels(key));
    EXPECT_EQ(prepared->permeable_voxels(key), built->permeable_voxels(key));
  }
  for (const auto& T : {testing::pose_xyz_yaw(20.0, 9.0, 1.5, 0.3), testing::pose_xyz_yaw(8.0, 6.0, 1.2, -1.0)}) {
    const auto hits = sweep_hits(world, T);
    auto a = built->check(T.translation(), hits);
    auto b = prepared->check(T.translation(), hits);
    ASSERT_TRUE(a.ok() && b.ok());
    ASSERT_EQ(a->size(), b->size());
    for (std::size_t i = 0; i < a->size(); ++i) {
      EXPECT_EQ((*a)[i].key, (*b)[i].key);
      EXPECT_EQ((*a)[i].rays, (*b)[i].rays);
      EXPECT_EQ((*a)[i].violating_rays, (*b)[i].violating_rays);
    }
  }
}

TEST(FreeSpacePreparedTile, IsUsedOnlyForTheCloudItWasBuiltFrom) {
  const auto world = testing::two_tile_world();
  const std::map<TileKey, TileCloud> tiles = testing::cut_tiles(testing::sample_world(world, 40.0, 7), kTile);
  const auto& [key, cloud] = *tiles.begin();
  auto checker = make_checker();
  ASSERT_TRUE(checker->prepare_tile(cloud).ok());
  // Another version of the tile (here: no points) loads instead.
  TileCloud other;
  other.key = key;
  ASSERT_TRUE(checker->add_tile(other).ok());
  EXPECT_EQ(checker->occupied_voxels(key), 0u) << "the prepared voxels of another cloud were used";
  EXPECT_EQ(checker->prepared_tiles(), 0u);
  // Dropped: nothing held.
  ASSERT_TRUE(checker->prepare_tile(cloud).ok());
  checker->drop_prepared_tile(key);
  EXPECT_EQ(checker->prepared_tiles(), 0u);
  EXPECT_EQ(checker->tile_count(), 1u);
}

}  // namespace
}  // namespace fleetmap
