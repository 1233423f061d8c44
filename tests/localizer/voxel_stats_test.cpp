#include "localizer/voxel_stats.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <map>
#include <random>
#include <set>
#include <tuple>

#include "localizer/voxel_downsample.hpp"
#include "localizer/voxel_key.hpp"

namespace fleetmap {
namespace {

TEST(VoxelKey, PackingRoundTripsAndKeepsOrder) {
  const VoxelKey keys[] = {{-VoxelKey::kMaxIndex - 1, 0, 5},
                           {-3, 7, -2},
                           {0, 0, 0},
                           {0, 0, 1},
                           {0, 1, -1},
                           {VoxelKey::kMaxIndex, VoxelKey::kMaxIndex, VoxelKey::kMaxIndex}};
  for (std::size_t i = 0; i < std::size(keys); ++i) {
    EXPECT_EQ(VoxelKey::unpack(keys[i].packed()), keys[i]);
    EXPECT_NE(keys[i].packed(), VoxelKey::kEmptyKey);
    if (i > 0) {
      EXPECT_LT(keys[i - 1].packed(), keys[i].packed()) << keys[i - 1] << " vs " << keys[i];
    }
  }
}

TEST(VoxelKey, RefusesNaNAndOutOfRange) {
  EXPECT_FALSE(VoxelKey::of(Eigen::Vector3d(std::nan(""), 0, 0), 1.0).has_value());
  EXPECT_FALSE(VoxelKey::of(Eigen::Vector3d(2.0e6, 0, 0), 1.0).has_value());  // 2^20 m at 1 m
  ASSERT_TRUE(VoxelKey::of(Eigen::Vector3d(1.0e6, -1.0e6, 0), 1.0).has_value());
  EXPECT_EQ(*VoxelKey::of(Eigen::Vector3d(-0.1, 0.0, 1.99), 1.0), (VoxelKey{-1, 0, 1}));
}

// Brute-force reference: mean and covariance per voxel from the raw points.
struct NaiveVoxel {
  std::vector<Eigen::Vector3d> points;
};

TEST(VoxelStats, MatchesNaiveMeanAndCovarianceFarFromOrigin) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 4.0);
  const Eigen::Vector3d far(1.0e6, -2.5e5, 30.0);  // 1000 km east: double must keep sub-mm
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 5000; ++i) points.push_back(far + Eigen::Vector3d(u(rng), u(rng), 0.5 * u(rng)));
  points.push_back(Eigen::Vector3d(std::nan(""), 0.0, 0.0));
  const double res = 1.0;
  std::size_t skipped = 0;
  auto stats = compute_voxel_stats(points, res, &skipped);
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_EQ(skipped, 1u);

  std::map<std::tuple<int, int, int>, NaiveVoxel> naive;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    naive[{static_cast<int>(std::floor(p.x() / res)), static_cast<int>(std::floor(p.y() / res)),
           static_cast<int>(std::floor(p.z() / res))}]
        .points.push_back(p);
  }
  ASSERT_EQ(stats->size(), naive.size());
  for (const auto& entry : *stats) {
    const auto it = naive.find({entry.key.ix, entry.key.iy, entry.key.iz});
    ASSERT_NE(it, naive.end()) << entry.key;
    const auto& pts = it->second.points;
    ASSERT_EQ(entry.stats.count, pts.size());
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : pts) mean += p;
    mean /= static_cast<double>(pts.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose();
    cov /= static_cast<double>(pts.size() - 1);
    const Eigen::Vector3d got_mean = entry.key.center(res) + entry.stats.mean_offset_m();
    EXPECT_LT((got_mean - mean).norm(), 1e-7) << entry.key;
    EXPECT_LT((entry.stats.covariance_m2() - cov).norm(), 1e-9) << entry.key;
  }
}

TEST(VoxelStats, ComposedCoarseStatsEqualStatsComputedFromThePoints) {
  // Points on both sides of zero (floor division of negative indices) and
  // far from the origin (the offsets are relative to voxel centres).
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-6.0, 6.0);
  for (const Eigen::Vector3d& base : {Eigen::Vector3d(0.0, 0.0, 0.0), Eigen::Vector3d(4.0e5, -3.0e5, 20.0)}) {
    std::vector<Eigen::Vector3d> points;
    for (int i = 0; i < 20000; ++i) points.push_back(base + Eigen::Vector3d(u(rng), u(rng), 0.3 * u(rng)));
    const double fine_m = 0.5;
    auto fine = compute_voxel_stats(points, fine_m);
    ASSERT_TRUE(fine.ok());
    for (const int factor : {2, 4, 5}) {
      auto composed = compose_voxel_stats(*fine, fine_m, factor);
      auto direct = compute_voxel_stats(points, factor * fine_m);
      ASSERT_TRUE(composed.ok() && direct.ok());
      ASSERT_EQ(composed->size(), direct->size()) << factor;
      for (std::size_t i = 0; i < direct->size(); ++i) {
        const VoxelStatsEntry& c = (*composed)[i];
        const VoxelStatsEntry& d = (*direct)[i];
        ASSERT_EQ(c.key, d.key) << factor;  // same keys, same (sorted) order
        ASSERT_EQ(c.stats.count, d.stats.count) << d.key;
        EXPECT_LT((c.stats.sum_m - d.stats.sum_m).norm(), 1e-8 * (1.0 + d.stats.sum_m.norm())) << d.key;
        EXPECT_LT((c.stats.sum_outer_m2 - d.stats.sum_outer_m2).norm(), 1e-8 * (1.0 + d.stats.sum_outer_m2.norm()))
            << d.key;
        if (d.stats.count > 1) {
          EXPECT_LT((c.stats.covariance_m2() - d.stats.covariance_m2()).norm(), 1e-9) << d.key;
        }
      }
    }
  }
}

TEST(VoxelStats, ComposeRejectsBadFactorAndResolution) {
  EXPECT_EQ(compose_voxel_stats({}, 1.0, 0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(compose_voxel_stats({}, -1.0, 2).status().code(), StatusCode::kInvalidArgument);
  NdtVoxelSettings settings;
  settings.coarse_factors = {2, 4};  // not coarsest first
  EXPECT_EQ(settings.validate().code(), StatusCode::kInvalidArgument);
  settings.coarse_factors = {1};
  EXPECT_EQ(settings.validate().code(), StatusCode::kInvalidArgument);
  settings.coarse_factors = {5, 2};
  EXPECT_TRUE(settings.validate().ok());
  EXPECT_EQ(settings.origin_multiple(), 10);
}

TEST(VoxelStats, RejectsBadResolution) {
  EXPECT_EQ(compute_voxel_stats({}, 0.0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(compute_voxel_stats({}, 1.0).ok());
}

TEST(VoxelStats, FinaliseClampsSmallEigenvaluesAndSkipsSparseVoxels) {
  VoxelStatsEntry planar;
  planar.key = {0, 0, 0};
  // Points on the plane z = 0 in one voxel: a singular raw covariance.
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (int i = 0; i < 50; ++i) planar.stats.add(Eigen::Vector3d(u(rng), u(rng), 0.0));
  NdtVoxelSettings settings;
  const auto voxel = finalize_voxel(planar, settings);
  ASSERT_TRUE(voxel.has_value());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(voxel->covariance_m2);
  EXPECT_GE(solver.eigenvalues()(0), settings.min_eigenvalue_ratio * solver.eigenvalues()(2) * (1 - 1e-9));
  EXPECT_LT((voxel->covariance_m2 * voxel->inverse_covariance - Eigen::Matrix3d::Identity()).norm(), 1e-9);

  VoxelStatsEntry sparse;
  for (int i = 0; i < 5; ++i) sparse.stats.add(Eigen::Vector3d(u(rng), u(rng), u(rng)));
  EXPECT_FALSE(finalize_voxel(sparse, settings).has_value());  // 5 < 6 points

  VoxelStatsEntry coincident;
  for (int i = 0; i < 10; ++i) coincident.stats.add(Eigen::Vector3d(0.1, 0.1, 0.1));
  const auto point_voxel = finalize_voxel(coincident, settings);
  ASSERT_TRUE(point_voxel.has_value());
  EXPECT_TRUE(point_voxel->inverse_covariance.allFinite());
}

TEST(VoxelDownsample, OneCentroidPerOccupiedVoxel) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-5.0f, 5.0f);
  std::vector<Eigen::Vector3f> points;
  for (int i = 0; i < 20000; ++i) points.emplace_back(u(rng), u(rng), u(rng));
  points.emplace_back(std::nanf(""), 0.0f, 0.0f);
  const double leaf = 0.5;
  auto down = voxel_downsample(points, leaf);
  ASSERT_TRUE(down.ok()) << down.status();

  std::map<std::tuple<int, int, int>, std::pair<Eigen::Vector3d, int>> naive;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    const Eigen::Vector3d pd = p.cast<double>();
    auto& cell = naive[{static_cast<int>(std::floor(pd.x() / leaf)), static_cast<int>(std::floor(pd.y() / leaf)),
                        static_cast<int>(std::floor(pd.z() / leaf))}];
    if (cell.second == 0) cell.first.setZero();
    cell.first += p.cast<double>();
    ++cell.second;
  }
  ASSERT_EQ(down->size(), naive.size());
  for (const auto& c : *down) {
    const auto key = VoxelKey::of(c, leaf);
    ASSERT_TRUE(key.has_value());
    const auto& cell = naive.at({key->ix, key->iy, key->iz});
    EXPECT_LT((c.cast<double>() - cell.first / cell.second).norm(), 1e-5);
  }
  EXPECT_EQ(voxel_downsample(points, -1.0).status().code(), StatusCode::kInvalidArgument);
}

// One centroid per voxel in ascending packed-key order (the matcher relies
// on voxel-ordered sources), for a scan-sized cloud (radix-sorted keys) and
// one too wide for 32-bit relative keys (the comparison-sort fallback).
TEST(VoxelDownsample, CentroidsComeInVoxelKeyOrder) {
  std::mt19937 rng(4);
  for (const double extent_m : {60.0, 3.0e4}) {
    std::uniform_real_distribution<float> u(static_cast<float>(-extent_m), static_cast<float>(extent_m));
    std::vector<Eigen::Vector3f> points;
    for (int i = 0; i < 30000; ++i) points.emplace_back(u(rng), u(rng), 0.01f * u(rng));
    // Duplicates of earlier points: same voxels, later indices.
    for (int i = 0; i < 3000; ++i) points.push_back(points[static_cast<std::size_t>(7 * i)]);
    const double leaf = extent_m > 100.0 ? 2.0 : 0.6;
    auto down = voxel_downsample(points, leaf);
    ASSERT_TRUE(down.ok());
    std::set<std::uint64_t> voxels;
    for (const auto& p : points) voxels.insert(VoxelKey::of(p, leaf)->packed());
    ASSERT_EQ(down->size(), voxels.size()) << extent_m;
    auto expected = voxels.begin();
    for (const auto& c : *down) {
      ASSERT_EQ(VoxelKey::of(c, leaf)->packed(), *expected++) << extent_m;
    }
  }
}

}  // namespace
}  // namespace fleetmap
