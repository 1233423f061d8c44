#include "localizer/voxel_column_index.hpp"

#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <algorithm>
#include <random>
#include <set>

namespace fleetmap {
namespace {

constexpr std::uint32_t kFirstX = 32768 - 100, kFirstY = 32768 + 50, kSize = 50;

// Random occupied voxels of one tile: clustered in a few columns' z ranges
// (walls and ground) plus scattered single voxels, as map tiles are.
std::vector<std::uint64_t> random_tile_keys(std::mt19937& rng) {
  std::set<std::uint64_t> keys;
  std::uniform_int_distribution<std::uint32_t> column(0, kSize - 1);
  std::uniform_int_distribution<std::uint32_t> z(32768 - 30, 32768 + 30);
  for (int wall = 0; wall < 40; ++wall) {
    const std::uint32_t x = kFirstX + column(rng), y = kFirstY + column(rng), z0 = z(rng);
    for (std::uint32_t k = 0; k < 12; ++k) {
      keys.insert(VoxelColumnIndex::pack(static_cast<std::uint16_t>(x), static_cast<std::uint16_t>(y),
                                         static_cast<std::uint16_t>(z0 + k)));
    }
  }
  for (int scattered = 0; scattered < 800; ++scattered) {
    keys.insert(VoxelColumnIndex::pack(static_cast<std::uint16_t>(kFirstX + column(rng)),
                                       static_cast<std::uint16_t>(kFirstY + column(rng)),
                                       static_cast<std::uint16_t>(z(rng))));
  }
  return {keys.begin(), keys.end()};
}

octomap::OcTreeKey unpack(std::uint64_t p) {
  return octomap::OcTreeKey(static_cast<octomap::key_type>(p >> 32), static_cast<octomap::key_type>(p >> 16),
                            static_cast<octomap::key_type>(p));
}

// The index answers as an occupancy octree built from the same voxels (as
// the free-space checker built them: one occupied update per voxel, lazy,
// inner nodes updated once) along random rays through and past the tile.
TEST(VoxelColumnIndex, AnswersAsTheOccupancyOctreeOnRandomRays) {
  constexpr double kResolution = 0.4;
  std::mt19937 rng(18);
  for (int trial = 0; trial < 5; ++trial) {
    const std::vector<std::uint64_t> keys = random_tile_keys(rng);
    octomap::OcTree tree(kResolution);
    for (std::uint64_t k : keys) tree.updateNode(unpack(k), true, /*lazy_eval=*/true);
    tree.updateInnerOccupancy();
    auto index = VoxelColumnIndex::build(keys, kFirstX, kFirstY, kSize);
    ASSERT_TRUE(index.ok()) << index.status().to_string();
    ASSERT_EQ(index->size(), keys.size());

    // Rays between random points of a box a little larger than the tile.
    const octomap::point3d lo = tree.keyToCoord(octomap::OcTreeKey(kFirstX - 5, kFirstY - 5, 32768 - 35));
    const octomap::point3d hi =
        tree.keyToCoord(octomap::OcTreeKey(kFirstX + kSize + 5, kFirstY + kSize + 5, 32768 + 35));
    std::uniform_real_distribution<float> ux(lo.x(), hi.x()), uy(lo.y(), hi.y()), uz(lo.z(), hi.z());
    octomap::KeyRay ray;
    std::size_t occupied = 0, empty = 0;
    for (int r = 0; r < 400; ++r) {
      const octomap::point3d a(ux(rng), uy(rng), uz(rng)), b(ux(rng), uy(rng), uz(rng));
      ASSERT_TRUE(tree.computeRayKeys(a, b, ray));
      for (const octomap::OcTreeKey& key : ray) {
        const octomap::OcTreeNode* node = tree.search(key);
        const bool in_octree = node && tree.isNodeOccupied(node);
        const std::uint32_t found = index->find(key[0], key[1], key[2]);
        ASSERT_EQ(in_octree, found != VoxelColumnIndex::kNone) << key[0] << " " << key[1] << " " << key[2];
        if (in_octree) {
          EXPECT_EQ(keys[found], VoxelColumnIndex::pack(key[0], key[1], key[2]));
          ++occupied;
        } else {
          ++empty;
        }
      }
    }
    // The rays met both kinds of voxel, so the comparison tested something.
    EXPECT_GT(occupied, 50u);
    EXPECT_GT(empty, 1000u);
    // And every occupied voxel itself, with its neighbours below and above.
    for (std::uint64_t k : keys) {
      const octomap::OcTreeKey key = unpack(k);
      for (int dz = -1; dz <= 1; ++dz) {
        const octomap::OcTreeKey q(key[0], key[1], static_cast<octomap::key_type>(key[2] + dz));
        const octomap::OcTreeNode* node = tree.search(q);
        ASSERT_EQ(node && tree.isNodeOccupied(node), index->find(q[0], q[1], q[2]) != VoxelColumnIndex::kNone);
      }
    }
  }
}

// A column's z range holds an occupied voxel exactly when find() finds one
// of its z values (the map-support test asks for 3 at once), for every
// column of random tiles and ranges that start and end on, between and
// beyond its voxels, and for columns outside the tile.
TEST(VoxelColumnIndex, AnyInColumnAgreesWithFindOverTheRange) {
  std::mt19937 rng(1818);
  std::uniform_int_distribution<std::uint32_t> z_lo(32768 - 34, 32768 + 34), width(0, 4);
  std::size_t hits = 0, misses = 0;
  for (int trial = 0; trial < 3; ++trial) {
    const std::vector<std::uint64_t> keys = random_tile_keys(rng);
    auto index = VoxelColumnIndex::build(keys, kFirstX, kFirstY, kSize);
    ASSERT_TRUE(index.ok()) << index.status().to_string();
    for (std::uint32_t x = kFirstX - 1; x <= kFirstX + kSize; ++x) {
      for (std::uint32_t y = kFirstY - 1; y <= kFirstY + kSize; ++y) {
        for (int q = 0; q < 8; ++q) {
          const std::uint32_t lo = z_lo(rng), hi = lo + width(rng);
          bool expected = false;
          for (std::uint32_t z = lo; z <= hi; ++z)
            expected = expected || index->find(x, y, z) != VoxelColumnIndex::kNone;
          ASSERT_EQ(index->any_in_column(x, y, lo, hi), expected) << x << " " << y << " " << lo << " " << hi;
          ++(expected ? hits : misses);
        }
      }
    }
  }
  EXPECT_GT(hits, 500u);  // both answers were asked for
  EXPECT_GT(misses, 10000u);
}

TEST(VoxelColumnIndex, EmptyTileAndColumnsOutsideIt) {
  auto empty = VoxelColumnIndex::build({}, kFirstX, kFirstY, kSize);
  ASSERT_TRUE(empty.ok());
  EXPECT_EQ(empty->find(kFirstX, kFirstY, 32768), VoxelColumnIndex::kNone);
  const std::vector<std::uint64_t> keys = {VoxelColumnIndex::pack(kFirstX, kFirstY, 7),
                                           VoxelColumnIndex::pack(kFirstX + kSize - 1, kFirstY + kSize - 1, 65535)};
  auto index = VoxelColumnIndex::build(keys, kFirstX, kFirstY, kSize);
  ASSERT_TRUE(index.ok());
  EXPECT_EQ(index->find(kFirstX, kFirstY, 7), 0u);
  EXPECT_EQ(index->find(kFirstX + kSize - 1, kFirstY + kSize - 1, 65535), 1u);
  EXPECT_EQ(index->find(kFirstX, kFirstY, 8), VoxelColumnIndex::kNone);
  EXPECT_EQ(index->find(kFirstX - 1, kFirstY, 7), VoxelColumnIndex::kNone);  // the next tile's column
  EXPECT_EQ(index->find(kFirstX + kSize, kFirstY + kSize - 1, 65535), VoxelColumnIndex::kNone);
  EXPECT_EQ(index->find(kFirstX, kFirstY - 1, 7), VoxelColumnIndex::kNone);
}

TEST(VoxelColumnIndex, RejectsKeysOutsideTheTileUnsortedKeysAndBadSizes) {
  EXPECT_EQ(VoxelColumnIndex::build({VoxelColumnIndex::pack(kFirstX + kSize, kFirstY, 0)}, kFirstX, kFirstY, kSize)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(VoxelColumnIndex::build({VoxelColumnIndex::pack(kFirstX, kFirstY - 1, 0)}, kFirstX, kFirstY, kSize)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  const std::vector<std::uint64_t> unsorted = {VoxelColumnIndex::pack(kFirstX, kFirstY, 2),
                                               VoxelColumnIndex::pack(kFirstX, kFirstY, 1)};
  EXPECT_EQ(VoxelColumnIndex::build(unsorted, kFirstX, kFirstY, kSize).status().code(), StatusCode::kInvalidArgument);
  const std::vector<std::uint64_t> duplicate = {VoxelColumnIndex::pack(kFirstX, kFirstY, 2),
                                                VoxelColumnIndex::pack(kFirstX, kFirstY, 2)};
  EXPECT_EQ(VoxelColumnIndex::build(duplicate, kFirstX, kFirstY, kSize).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(VoxelColumnIndex::build({}, kFirstX, kFirstY, 0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(VoxelColumnIndex::build({}, kFirstX, kFirstY, 4097).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
