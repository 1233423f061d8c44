#include "localizer/voxel_occupancy_grid.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <random>
#include <unordered_map>
#include <unordered_set>

#include "localizer/ndt_target.hpp"

namespace fleetmap {
namespace {

// Random unique keys in a box shaped like a tile window at 1 m (surfaces
// and scattered voxels), around a corner far from the origin.
std::vector<VoxelKey> random_keys(std::mt19937& rng, const VoxelKey& corner, int size_xy, int size_z,
                                  std::size_t count) {
  std::unordered_set<std::uint64_t> seen;
  std::vector<VoxelKey> keys;
  std::uniform_int_distribution<int> xy(0, size_xy - 1), z(0, size_z - 1);
  while (keys.size() < count) {
    const VoxelKey k{corner.ix + xy(rng), corner.iy + xy(rng), corner.iz + z(rng)};
    if (seen.insert(k.packed()).second) keys.push_back(k);
  }
  return keys;
}

// What a table of the keys answers: the key's position, or kNone.
std::uint32_t expected(const std::unordered_map<std::uint64_t, std::uint32_t>& table, const VoxelKey& k) {
  if (!k.valid()) return VoxelOccupancyGrid::kNone;
  const auto it = table.find(k.packed());
  return it == table.end() ? VoxelOccupancyGrid::kNone : it->second;
}

// Query keys: every key itself, random keys of the box and a margin around
// it (so the box's faces are crossed), and keys far outside or invalid.
std::vector<VoxelKey> query_keys(std::mt19937& rng, const std::vector<VoxelKey>& keys, const VoxelKey& corner,
                                 int size_xy, int size_z) {
  std::vector<VoxelKey> queries(keys);
  std::uniform_int_distribution<int> xy(-3, size_xy + 2), z(-3, size_z + 2);
  for (int i = 0; i < 20000; ++i) queries.push_back({corner.ix + xy(rng), corner.iy + xy(rng), corner.iz + z(rng)});
  constexpr std::int32_t kMin = std::numeric_limits<std::int32_t>::min(),
                         kMax = std::numeric_limits<std::int32_t>::max();
  for (const VoxelKey& k :
       {VoxelKey{kMin, kMin, kMin}, VoxelKey{kMax, kMax, kMax}, VoxelKey{corner.ix, kMin, corner.iz},
        VoxelKey{corner.ix, corner.iy, VoxelKey::kMaxIndex + 1}, VoxelKey{corner.ix - (1 << 30), corner.iy, corner.iz},
        VoxelKey{0, 0, 0}}) {
    queries.push_back(k);
  }
  return queries;
}

TEST(VoxelOccupancyGrid, AgreesWithATableOfTheKeysOnRandomKeys) {
  std::mt19937 rng(15);
  for (int trial = 0; trial < 6; ++trial) {
    const VoxelKey corner{-4000 + 1700 * trial, 2500 - 900 * trial, -20 + 7 * trial};
    const int size_xy = 60 + 20 * trial, size_z = 12 + 5 * trial;
    // One voxel in 16 of the box: denser than a window's cells, well within the limit.
    const std::vector<VoxelKey> keys =
        random_keys(rng, corner, size_xy, size_z, static_cast<std::size_t>(size_xy * size_xy * size_z / 16));
    std::unordered_map<std::uint64_t, std::uint32_t> table;
    for (std::size_t i = 0; i < keys.size(); ++i) table[keys[i].packed()] = static_cast<std::uint32_t>(i);

    const VoxelOccupancyGrid grid = VoxelOccupancyGrid::build(keys, 64);
    ASSERT_TRUE(grid.built()) << "trial " << trial;
    EXPECT_EQ(grid.size(), keys.size());
    std::size_t hits = 0;
    for (const VoxelKey& q : query_keys(rng, keys, corner, size_xy, size_z)) {
      const std::uint32_t want = expected(table, q);
      ASSERT_EQ(grid.find(q), want) << "trial " << trial << " key " << q;
      hits += want != VoxelOccupancyGrid::kNone;
    }
    EXPECT_GT(hits, keys.size());  // the random queries found keys too
  }
}

TEST(VoxelOccupancyGrid, OneVoxelAndTheEdgesOfTheKeyRange) {
  constexpr std::int32_t kLo = -VoxelKey::kMaxIndex - 1, kHi = VoxelKey::kMaxIndex;
  for (const VoxelKey& k : {VoxelKey{kLo, kLo, kLo}, VoxelKey{kHi, kHi, kHi}, VoxelKey{kLo, kHi, 0}}) {
    const VoxelOccupancyGrid grid = VoxelOccupancyGrid::build({k}, 64);
    ASSERT_TRUE(grid.built());
    EXPECT_EQ(grid.find(k), 0u);
    EXPECT_EQ(grid.find(VoxelKey{k.ix, k.iy, k.iz + 1}), VoxelOccupancyGrid::kNone);
    EXPECT_EQ(grid.find(VoxelKey{k.ix - 1, k.iy, k.iz}), VoxelOccupancyGrid::kNone);
  }
}

TEST(VoxelOccupancyGrid, NotBuiltForEmptySparseRepeatedOrInvalidKeys) {
  EXPECT_FALSE(VoxelOccupancyGrid::build({}, 64).built());
  // Two voxels 10 km apart at 1 m: a box of 10^4 x 1 x 1 is fine, 10^4 x 10^4 is not.
  EXPECT_TRUE(VoxelOccupancyGrid::build({VoxelKey{0, 0, 0}, VoxelKey{10000, 0, 0}}, 64).built());
  const VoxelOccupancyGrid sparse = VoxelOccupancyGrid::build({VoxelKey{0, 0, 0}, VoxelKey{10000, 10000, 0}}, 64);
  EXPECT_FALSE(sparse.built());
  EXPECT_EQ(sparse.find(VoxelKey{0, 0, 0}), VoxelOccupancyGrid::kNone);
  EXPECT_FALSE(VoxelOccupancyGrid::build({VoxelKey{1, 2, 3}, VoxelKey{4, 5, 6}, VoxelKey{1, 2, 3}}, 64).built());
  EXPECT_FALSE(VoxelOccupancyGrid::build({VoxelKey{1, 2, 3}, VoxelKey{VoxelKey::kMaxIndex + 1, 0, 0}}, 64).built());
}

// NdtTarget answers the same through its bitmap (a compact target) as
// through its hash table (a target too spread out for the bitmap).
TEST(VoxelOccupancyGrid, NdtTargetCellIndexAgreesWithItsKeys) {
  std::mt19937 rng(18);
  const VoxelKey corner{-300, 120, -8};
  for (const bool spread : {false, true}) {
    std::vector<VoxelKey> keys = random_keys(rng, corner, 80, 30, 4000);
    if (spread) keys.push_back(VoxelKey{corner.ix + 200000, corner.iy - 200000, corner.iz});
    std::vector<NdtVoxel> voxels(keys.size());
    for (std::size_t i = 0; i < keys.size(); ++i) voxels[i].key = keys[i];
    // Two lists, as a target is built from tiles.
    const std::size_t half = voxels.size() / 2;
    const std::vector<NdtVoxel> first(voxels.begin(), voxels.begin() + static_cast<std::ptrdiff_t>(half));
    const std::vector<NdtVoxel> second(voxels.begin() + static_cast<std::ptrdiff_t>(half), voxels.end());
    auto target = NdtTarget::from_voxels({&first, &second}, 1.0, Eigen::Vector3d(-250.0, 140.0, 0.0));
    ASSERT_TRUE(target.ok()) << target.status().to_string();
    const NdtTarget& t = **target;
    ASSERT_EQ(t.size(), keys.size());
    EXPECT_EQ(VoxelOccupancyGrid::build(t.keys(), 64).built(), !spread);
    std::unordered_map<std::uint64_t, std::uint32_t> table;
    for (std::size_t i = 0; i < t.keys().size(); ++i) table[t.keys()[i].packed()] = static_cast<std::uint32_t>(i);
    for (const VoxelKey& q : query_keys(rng, keys, corner, 80, 30)) {
      ASSERT_EQ(t.cell_index(q), expected(table, q)) << (spread ? "hash table" : "bitmap") << " key " << q;
    }
  }
}

}  // namespace
}  // namespace fleetmap
