// The external sort by tile: same tiles and points with or without spilling,
// the memory budget respected (runs counted), temporary files removed.
#include "mapserver/tile_partitioner.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <tuple>

#include "io_test_util.hpp"
#include "mapserver/voxel_downsample.hpp"

namespace fleetmap {
namespace {

using testing::ScratchDir;

using TileContents = std::map<TileKey, std::vector<std::tuple<float, float, float, float>>>;

Result<TileContents> partition(const std::vector<SourcePoint>& pts, const PartitionerSettings& settings,
                               PartitionStats* stats, std::size_t add_chunk = 333) {
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(10.0));
  FLEETMAP_ASSIGN_OR_RETURN(auto p, TilePartitioner::create(grid, settings));
  for (std::size_t i = 0; i < pts.size(); i += add_chunk) {
    FLEETMAP_RETURN_IF_ERROR(p->add(pts.data() + i, std::min(add_chunk, pts.size() - i)));
  }
  TileContents out;
  std::optional<TileKey> previous;
  FLEETMAP_RETURN_IF_ERROR(p->for_each_tile([&](TileKey key, std::vector<TilePoint>& points) -> Status {
    if (previous && !(*previous < key)) return Internal("tiles not in strictly increasing key order");
    previous = key;
    auto& v = out[key];
    for (const TilePoint& t : points) v.emplace_back(t.x_m, t.y_m, t.z_m, t.intensity);
    std::sort(v.begin(), v.end());
    return Status::Ok();
  }));
  if (stats) *stats = p->stats();
  return out;
}

TileContents brute_force(const std::vector<SourcePoint>& pts, double tile_m) {
  TileContents out;
  for (const SourcePoint& s : pts) {
    const TileKey k{static_cast<std::int32_t>(std::floor(s.x / tile_m)), static_cast<std::int32_t>(std::floor(s.y / tile_m))};
    out[k].emplace_back(static_cast<float>(s.x - k.ix * tile_m), static_cast<float>(s.y - k.iy * tile_m),
                        static_cast<float>(s.z), s.intensity);
  }
  for (auto& [k, v] : out) std::sort(v.begin(), v.end());
  return out;
}

TEST(TilePartitioner, InMemoryMatchesBruteForce) {
  const auto pts = testing::street_corner_points(20000, -35.0, -12.0, 70.0, 1);
  PartitionStats stats;
  auto tiles = partition(pts, PartitionerSettings{}, &stats);
  ASSERT_TRUE(tiles.ok()) << tiles.status();
  EXPECT_EQ(*tiles, brute_force(pts, 10.0));
  EXPECT_EQ(stats.runs_spilled, 0u);
  EXPECT_EQ(stats.bytes_spilled, 0u);
  EXPECT_EQ(stats.points, 20000u);
}

TEST(TilePartitioner, SpillsOneRunPerFullBufferAndStillMatches) {
  ScratchDir dir;
  const auto pts = testing::street_corner_points(20000, -35.0, -12.0, 70.0, 2);
  PartitionerSettings s;
  s.memory_budget_bytes = 1000 * TilePartitioner::kRecordBytes;  // 1000 points in memory
  s.temp_dir = dir.path().string();
  PartitionStats stats;
  auto tiles = partition(pts, s, &stats);
  ASSERT_TRUE(tiles.ok()) << tiles.status();
  EXPECT_EQ(*tiles, brute_force(pts, 10.0));
  // The budget is what bounds memory: exactly one run per 1000 points.
  EXPECT_EQ(stats.buffer_capacity_points, 1000u);
  EXPECT_EQ(stats.runs_spilled, 20u);
  EXPECT_EQ(stats.bytes_spilled, 20000u * TilePartitioner::kRecordBytes);
  EXPECT_EQ(stats.merge_passes, 0u);
  EXPECT_EQ(stats.tiles, tiles->size());
  // Nothing left behind once the partitioner is gone.
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

TEST(TilePartitioner, ManyRunsMergeInSeveralPassesWithABoundedFanIn) {
  ScratchDir dir;
  const auto pts = testing::street_corner_points(9000, 0.0, 0.0, 45.0, 3);
  PartitionerSettings s;
  s.memory_budget_bytes = 100 * TilePartitioner::kRecordBytes;  // 90 runs
  s.max_merge_fan_in = 4;                                       // 90 -> 23 -> 6 -> 2
  s.temp_dir = dir.path().string();
  PartitionStats stats;
  auto tiles = partition(pts, s, &stats, 1000);
  ASSERT_TRUE(tiles.ok()) << tiles.status();
  EXPECT_EQ(*tiles, brute_force(pts, 10.0));
  EXPECT_EQ(stats.runs_spilled, 90u);
  EXPECT_EQ(stats.merge_passes, 3u);
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

TEST(TilePartitioner, FarCoordinatesKeepMillimetresAndOutOfGridIsRefused) {
  std::vector<SourcePoint> pts = {{1.0e6 + 0.0005, -2.0e6 + 9.9994, 3.0, 1.0f}};
  auto tiles = partition(pts, PartitionerSettings{}, nullptr);
  ASSERT_TRUE(tiles.ok()) << tiles.status();
  ASSERT_EQ(tiles->size(), 1u);
  const auto& [key, points] = *tiles->begin();
  EXPECT_EQ(key, (TileKey{100000, -200000}));
  EXPECT_NEAR(static_cast<double>(std::get<0>(points[0])), 0.0005, 1e-6);
  EXPECT_NEAR(static_cast<double>(std::get<1>(points[0])), 9.9994, 1e-6);

  std::vector<SourcePoint> far = {{1.0e13, 0.0, 0.0, 0.0f}};
  auto refused = partition(far, PartitionerSettings{}, nullptr);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kOutOfRange);
}

TEST(TilePartitioner, RefusesABudgetTooSmallToWork) {
  auto grid = TileGrid::create(20.0);
  ASSERT_TRUE(grid.ok());
  PartitionerSettings s;
  s.memory_budget_bytes = 100;
  EXPECT_EQ(TilePartitioner::create(*grid, s).status().code(), StatusCode::kInvalidArgument);
}

TEST(TilePartitioner, RefusesABudgetOverTheLimit) {
  auto grid = TileGrid::create(20.0);
  ASSERT_TRUE(grid.ok());
  PartitionerSettings s;
  s.memory_budget_bytes = static_cast<std::size_t>(-1) & ~std::size_t{0xfffff};  // --memory-mb -1, wrapped
  EXPECT_EQ(TilePartitioner::create(*grid, s).status().code(), StatusCode::kInvalidArgument);
}

// Issue 17: a killed import left its spill directory behind for good. The
// next partitioner removes those whose owner process is gone, and only those.
TEST(TilePartitioner, RemovesSpillDirectoriesOfDeadProcesses) {
  ScratchDir dir;
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) ::_exit(0);
  ASSERT_EQ(::waitpid(child, nullptr, 0), child);  // reaped: its pid names no process now
  const std::filesystem::path dead = dir.path() / ("fleetmap-partition-" + std::to_string(child) + "-abc123");
  const std::filesystem::path alive = dir.path() / ("fleetmap-partition-" + std::to_string(::getppid()) + "-def456");
  const std::filesystem::path unowned = dir.path() / "fleetmap-partition-Xy12Zq";
  for (const auto& d : {dead, alive, unowned}) {
    std::filesystem::create_directories(d);
    testing::write_text((d / "run-0.bin").string(), "spilled");
  }
  auto grid = TileGrid::create(20.0);
  ASSERT_TRUE(grid.ok());
  PartitionerSettings s;
  s.temp_dir = dir.path().string();
  ASSERT_TRUE(TilePartitioner::create(*grid, s).ok());
  EXPECT_FALSE(std::filesystem::exists(dead));
  EXPECT_TRUE(std::filesystem::exists(alive));
  EXPECT_TRUE(std::filesystem::exists(unowned));
  EXPECT_EQ(remove_stale_spill_dirs(dir.path().string()), 0u);

  // Its own spill directory carries its pid.
  s.memory_budget_bytes = 100 * TilePartitioner::kRecordBytes;
  auto p = TilePartitioner::create(*grid, s);
  ASSERT_TRUE(p.ok());
  const auto pts = testing::street_corner_points(300, 0.0, 0.0, 30.0, 1);
  ASSERT_TRUE((*p)->add(pts.data(), pts.size()).ok());
  bool found = false;
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) {
    if (e.path().filename().string().rfind("fleetmap-partition-" + std::to_string(::getpid()) + "-", 0) == 0)
      found = true;
  }
  EXPECT_TRUE(found);
}

// ---- voxel downsampling against a naive map-based reference -----------------

TEST(VoxelDownsampler, MatchesANaiveVoxelGrid) {
  const auto src = testing::street_corner_points(5000, 0.0, 0.0, 20.0, 9);
  std::vector<TilePoint> pts;
  for (const auto& s : src) {
    pts.push_back({static_cast<float>(s.x), static_cast<float>(s.y), static_cast<float>(s.z), s.intensity});
  }
  const double voxel = 0.5;
  std::map<std::tuple<long, long, long>, std::array<double, 5>> naive;
  for (const TilePoint& p : pts) {
    const double x = p.x_m, y = p.y_m, z = p.z_m;
    auto& acc = naive[{static_cast<long>(std::floor(x / voxel)), static_cast<long>(std::floor(y / voxel)),
                       static_cast<long>(std::floor(z / voxel))}];
    acc[0] += x;
    acc[1] += y;
    acc[2] += z;
    acc[3] += static_cast<double>(p.intensity);
    acc[4] += 1;
  }
  auto ds = VoxelDownsampler::create(voxel);
  ASSERT_TRUE(ds.ok());
  ASSERT_TRUE(ds->apply(pts).ok());
  ASSERT_EQ(pts.size(), naive.size());
  std::size_t i = 0;
  for (const auto& [key, acc] : naive) {  // both ordered by (ix, iy, iz)
    EXPECT_NEAR(static_cast<double>(pts[i].x_m), acc[0] / acc[4], 1e-5);
    EXPECT_NEAR(static_cast<double>(pts[i].y_m), acc[1] / acc[4], 1e-5);
    EXPECT_NEAR(static_cast<double>(pts[i].z_m), acc[2] / acc[4], 1e-5);
    EXPECT_NEAR(static_cast<double>(pts[i].intensity), acc[3] / acc[4], 1e-3);
    ++i;
  }
  EXPECT_FALSE(VoxelDownsampler::create(0.0).ok());
  EXPECT_FALSE(VoxelDownsampler::create(-1.0).ok());
}

}  // namespace
}  // namespace fleetmap
