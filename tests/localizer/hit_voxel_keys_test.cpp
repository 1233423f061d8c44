#include "localizer/hit_voxel_keys.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <tuple>

#include "localizer/free_space_checker.hpp"
#include "localizer/voxel_column_index.hpp"
#include "tests/localizer/free_space_checker_fixture.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"

namespace fleetmap {
namespace {

// The order sort_packed16_keys must give: by key, ties in input order.
std::vector<KeyedPoint> reference_sort(std::vector<KeyedPoint> items) {
  std::stable_sort(items.begin(), items.end(), [](const KeyedPoint& a, const KeyedPoint& b) { return a.key < b.key; });
  return items;
}

TEST(SortPacked16Keys, EqualsAStableComparisonSortForNarrowAndWideSpans) {
  std::mt19937 rng(20);
  // (centre, span per axis): tight, a scan's few hundred voxels, astride
  // 32768 (OctoMap's key centre, where every low bit flips), z narrow, and
  // spans whose relative keys need more than 32 bits (the fallback).
  const std::vector<std::tuple<int, int, int>> cases = {{32768, 3, 3},         {32768, 300, 40}, {32700, 200, 200},
                                                        {1000, 500, 20},       {40000, 2047, 2}, {32768, 4000, 4000},
                                                        {30000, 30000, 30000}, {5, 5, 65000}};
  for (const auto& [centre, span_xy, span_z] : cases) {
    for (const std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{2}, std::size_t{37}, std::size_t{3000}}) {
      std::uniform_int_distribution<int> xy(std::max(0, centre - span_xy), std::min(65535, centre + span_xy));
      std::uniform_int_distribution<int> z(std::max(0, centre - span_z), std::min(65535, centre + span_z));
      std::vector<KeyedPoint> items;
      for (std::size_t i = 0; i < n; ++i) {
        // A third repeat an earlier key: hits sharing a voxel keep their order.
        if (i > 0 && rng() % 3 == 0) {
          items.push_back(KeyedPoint{items[rng() % items.size()].key, static_cast<std::uint32_t>(i)});
          continue;
        }
        const auto key =
            VoxelColumnIndex::pack(static_cast<std::uint16_t>(xy(rng)), static_cast<std::uint16_t>(xy(rng)),
                                   static_cast<std::uint16_t>(z(rng)));
        items.push_back(KeyedPoint{key, static_cast<std::uint32_t>(i)});
      }
      const std::vector<KeyedPoint> expected = reference_sort(items);
      std::vector<KeyedPoint> scratch;
      sort_packed16_keys(items, scratch);
      ASSERT_EQ(items.size(), expected.size());
      for (std::size_t k = 0; k < items.size(); ++k) {
        ASSERT_EQ(items[k].key, expected[k].key) << "centre " << centre << " span " << span_xy << " n " << n;
        ASSERT_EQ(items[k].index, expected[k].index) << "centre " << centre << " span " << span_xy << " n " << n;
      }
    }
  }
  // The extremes of the key space, all in one sort.
  std::vector<KeyedPoint> corners;
  for (const std::uint16_t x : {std::uint16_t{0}, std::uint16_t{65535}}) {
    for (const std::uint16_t z : {std::uint16_t{65535}, std::uint16_t{0}}) {
      corners.push_back(KeyedPoint{VoxelColumnIndex::pack(x, x, z), static_cast<std::uint32_t>(corners.size())});
    }
  }
  const auto expected = reference_sort(corners);
  std::vector<KeyedPoint> scratch;
  sort_packed16_keys(corners, scratch);
  for (std::size_t k = 0; k < corners.size(); ++k) EXPECT_EQ(corners[k].key, expected[k].key);
}

TEST(HitVoxelKeys, GroupsTheHitsByDistinctKey) {
  const std::vector<Eigen::Vector3d> hits = {{3, 1, 0}, {1, 1, 0}, {3, 1, 0}, {9, 9, 9}, {1, 1, 0}, {2, 0, 0}};
  HitVoxelKeys keys;
  // Key: x, y, z as 16-bit fields; x 9 has none (left out).
  keys.build(hits, [](const Eigen::Vector3d& p, std::uint64_t& key) {
    if (p.x() > 5) return false;
    key = VoxelColumnIndex::pack(static_cast<std::uint16_t>(p.x()), static_cast<std::uint16_t>(p.y()),
                                 static_cast<std::uint16_t>(p.z()));
    return true;
  });
  EXPECT_EQ(keys.hits, 6u);
  ASSERT_EQ(keys.unique.size(), 3u);
  EXPECT_EQ(keys.unique[0], VoxelColumnIndex::pack(1, 1, 0));
  EXPECT_EQ(keys.unique[1], VoxelColumnIndex::pack(2, 0, 0));
  EXPECT_EQ(keys.unique[2], VoxelColumnIndex::pack(3, 1, 0));
  ASSERT_EQ(keys.run_begin, (std::vector<std::uint32_t>{0, 2, 3, 5}));
  std::vector<std::uint32_t> order;
  for (const KeyedPoint& p : keys.sorted) order.push_back(p.index);
  EXPECT_EQ(order, (std::vector<std::uint32_t>{1, 4, 5, 0, 2}));
}

// Scattered hits over a two-tile world, on and off its surfaces, some in
// one voxel, some on tile borders, some without a tile or a key.
std::vector<Eigen::Vector3d> scattered_hits(const std::vector<WorldBox>& world, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<Eigen::Vector3d> hits = testing::sample_world(world, 8.0, seed);
  std::uniform_real_distribution<double> x(-5.0, 65.0), y(-5.0, 25.0), z(-1.0, 5.0), jitter(-0.5, 0.5);
  const std::size_t on_surfaces = hits.size();
  for (std::size_t i = 0; i < on_surfaces; ++i) hits[i] += Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng));
  for (int i = 0; i < 1500; ++i) hits.emplace_back(x(rng), y(rng), z(rng));
  for (int i = 0; i < 200; ++i) hits.push_back(hits[rng() % hits.size()]);                    // same voxel
  for (int i = 0; i < 100; ++i) hits.emplace_back(20.0 + jitter(rng) * 0.1, y(rng), z(rng));  // tile border x = 20
  hits.emplace_back(std::numeric_limits<double>::quiet_NaN(), 1.0, 1.0);
  hits.emplace_back(1e7, 1.0, 1.0);  // outside the key space
  std::shuffle(hits.begin(), hits.end(), rng);
  return hits;
}

TEST(FreeSpaceChecker, MapSupportOfHitKeysEqualsMapSupportOfEachPoint) {
  const auto world = testing::two_tile_world();
  for (const int radius : {1, 2}) {
    FreeSpaceSettings settings;
    settings.support_radius_voxels = radius;
    auto checker = make_checker(settings);
    add_world(*checker, world);
    for (const std::uint32_t seed : {1u, 2u, 3u}) {
      const auto hits = scattered_hits(world, seed);
      std::vector<FreeSpaceChecker::PointSupport> per_point, per_key;
      checker->map_support(hits, per_point);
      HitVoxelKeys keys;
      checker->hit_keys(hits, keys);
      EXPECT_LT(keys.unique.size(), hits.size());  // some hits share a voxel
      checker->map_support(keys, per_key);
      ASSERT_EQ(per_key.size(), per_point.size());
      // Both against the map's voxels as voxel_context counts them (its own
      // search): supported when the hit's voxel or one within the radius is
      // occupied, no tile when the hit's tile is not resident.
      std::vector<FreeSpaceChecker::PointSupport> expected(hits.size(), FreeSpaceChecker::PointSupport::kNoTile);
      for (const KeyedPoint& p : keys.sorted) {
        const int kx = static_cast<int>((p.key >> 32) & 0xffff) - 32768,
                  ky = static_cast<int>((p.key >> 16) & 0xffff) - 32768;
        const int per_tile = static_cast<int>(std::lround(kTile / settings.resolution_m));
        const TileKey tile{kx >= 0 ? kx / per_tile : -((-kx + per_tile - 1) / per_tile),
                           ky >= 0 ? ky / per_tile : -((-ky + per_tile - 1) / per_tile)};
        if (!checker->has_tile(tile)) continue;
        const auto context = checker->voxel_context(p.key, radius);
        expected[p.index] = context.points > 0 || context.occupied > 0 ? FreeSpaceChecker::PointSupport::kSupported
                                                                       : FreeSpaceChecker::PointSupport::kUnsupported;
      }
      std::size_t counts[3] = {0, 0, 0};
      for (std::size_t i = 0; i < hits.size(); ++i) {
        ASSERT_EQ(per_key[i], per_point[i]) << "hit " << i << " at " << hits[i].transpose();
        ASSERT_EQ(per_point[i], expected[i]) << "hit " << i << " at " << hits[i].transpose();
        ++counts[static_cast<int>(per_point[i])];
      }
      // All three answers occur, so the comparison covers each.
      EXPECT_GT(counts[0], 10u);
      EXPECT_GT(counts[1], 100u);
      EXPECT_GT(counts[2], 100u);
    }
  }
}

TEST(FreeSpaceChecker, CheckWithHitKeysEqualsCheckKeyingItsOwn) {
  // Two checkers of the same map fed the same scans (their support ring of
  // recent hits evolves alike), one given the hits' keys: every count and
  // every violated crossing the same. The map holds a wall the world has
  // not, so there are violations to compare.
  auto map_world = testing::two_tile_world();
  map_world.push_back(WorldBox{{30.0, 4.0, 0.0}, {30.3, 16.0, 3.5}});
  const auto world = testing::two_tile_world();
  auto plain = make_checker();
  auto keyed = make_checker();
  add_world(*plain, map_world);
  add_world(*keyed, map_world);
  std::uint32_t violations = 0;
  int scan = 0;
  for (const auto& T : {testing::pose_xyz_yaw(20.0, 9.0, 1.5, 0.3), testing::pose_xyz_yaw(8.0, 6.0, 1.2, -1.0),
                        testing::pose_xyz_yaw(24.0, 10.0, 1.5, 0.0), testing::pose_xyz_yaw(36.0, 11.0, 1.5, 3.0),
                        testing::pose_xyz_yaw(12.0, 12.0, 1.5, 0.1), testing::pose_xyz_yaw(26.0, 8.0, 1.5, -0.2),
                        testing::pose_xyz_yaw(20.0, 10.0, 1.5, 0.0)}) {
    const auto hits = sweep_hits(world, T);
    std::vector<Eigen::Vector3f> normals;
    for (const auto& h : hits) normals.push_back(testing::surface_normal(world, h));
    HitVoxelKeys keys;
    keyed->hit_keys(hits, keys);
    std::vector<ViolatedVoxel> violated_plain, violated_keyed;
    auto a = plain->check(T.translation(), hits, &normals, &violated_plain);
    auto b = keyed->check(T.translation(), hits, &normals, &violated_keyed, &keys);
    ASSERT_TRUE(a.ok() && b.ok());
    ASSERT_EQ(a->size(), b->size()) << "scan " << scan;
    for (std::size_t t = 0; t < a->size(); ++t) {
      const TileRayCounts &x = (*a)[t], &y = (*b)[t];
      EXPECT_EQ(x.key, y.key);
      EXPECT_EQ(x.rays, y.rays);
      EXPECT_EQ(x.violating_rays, y.violating_rays);
      EXPECT_EQ(x.violated_voxels, y.violated_voxels);
      EXPECT_EQ(x.supported_rays, y.supported_rays);
      EXPECT_EQ(x.permeable_rays, y.permeable_rays);
      EXPECT_EQ(x.foliage_rays, y.foliage_rays);
      violations += x.violating_rays;
    }
    auto as_tuples = [](const std::vector<ViolatedVoxel>& v) {
      std::vector<std::tuple<std::uint32_t, std::uint64_t>> out;
      for (const ViolatedVoxel& x : v) out.emplace_back(x.ray, x.voxel);
      std::sort(out.begin(), out.end());
      return out;
    };
    EXPECT_EQ(as_tuples(violated_plain), as_tuples(violated_keyed)) << "scan " << scan;
    ++scan;
  }
  EXPECT_GT(violations, 20u);  // the demolished wall is seen through
  // Keys of other hits are refused.
  HitVoxelKeys keys;
  keyed->hit_keys({Eigen::Vector3d(1, 2, 3)}, keys);
  EXPECT_EQ(keyed
                ->check(Eigen::Vector3d(20, 9, 1.5), {Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(2, 2, 3)}, nullptr,
                        nullptr, &keys)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
