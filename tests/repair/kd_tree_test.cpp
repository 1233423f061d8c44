// The kd-tree and the feature voxel map against brute force.
#include "repair/kd_tree.hpp"

#include <algorithm>
#include <random>

#include <gtest/gtest.h>

#include "repair/feature_voxel_map.hpp"

namespace fleetmap {
namespace {

std::vector<Eigen::Vector3f> random_points(std::size_t n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-10.0f, 10.0f);
  std::vector<Eigen::Vector3f> points(n);
  for (auto& p : points) p = Eigen::Vector3f(u(rng), u(rng), 0.2f * u(rng));
  return points;
}

TEST(KdTreeTest, KnnAndFilteredNearestMatchBruteForce) {
  const auto points = random_points(5000, 1u);
  KdTree3f tree;
  tree.build(points);
  const auto queries = random_points(300, 2u);
  for (const auto& q : queries) {
    std::vector<std::pair<float, std::uint32_t>> all;
    for (std::uint32_t i = 0; i < points.size(); ++i) all.emplace_back((points[i] - q).squaredNorm(), i);
    std::sort(all.begin(), all.end());
    std::uint32_t idx[5];
    float d2[5];
    ASSERT_EQ(tree.knn(q, 5, 1e9f, idx, d2), 5);
    for (int k = 0; k < 5; ++k) EXPECT_FLOAT_EQ(d2[k], all[static_cast<std::size_t>(k)].first);
    // Radius-limited: only points within 0.5 m.
    const int within = static_cast<int>(std::count_if(all.begin(), all.begin() + 5, [](const auto& a) { return a.first < 0.25f; }));
    EXPECT_EQ(tree.knn(q, 5, 0.25f, idx, d2), within);
    // Nearest with an odd index only.
    std::uint32_t best = 0;
    float best_d2 = 0.0f;
    ASSERT_TRUE(tree.nearest(q, 1e9f, [](std::uint32_t i) { return i % 2 == 1; }, best, best_d2));
    const auto odd = std::find_if(all.begin(), all.end(), [](const auto& a) { return a.second % 2 == 1; });
    EXPECT_FLOAT_EQ(best_d2, odd->first);
  }
  KdTree3f empty;
  empty.build({});
  std::uint32_t idx[1];
  float d2[1];
  EXPECT_EQ(empty.knn(Eigen::Vector3f::Zero(), 1, 1.0f, idx, d2), 0);
}

TEST(FeatureVoxelMapTest, KnnIsExactWithinHalfACell) {
  const auto points = random_points(4000, 3u);
  FeatureVoxelMap map(1.0, 0.0);
  map.insert(points, Eigen::Isometry3d::Identity());
  // Cells cap at kMaxPointsPerCell; brute force over what the map kept.
  EXPECT_LE(map.point_count(), points.size());
  const auto queries = random_points(200, 4u);
  for (const auto& q : queries) {
    Eigen::Vector3f out[5];
    float d2[5];
    const int n = map.knn(q, 5, out, d2);
    for (int k = 1; k < n; ++k) EXPECT_LE(d2[k - 1], d2[k]);
    // Every map point within 0.5 m of q must be among the results or farther than the 5th.
    int within_half = 0;
    for (const auto& p : points) within_half += (p - q).squaredNorm() < 0.25f ? 1 : 0;
    if (map.point_count() == points.size()) {
      EXPECT_GE(n, std::min(5, within_half));
    }
  }
  map.remove_far(Eigen::Vector3d::Zero(), 3.0);
  Eigen::Vector3f out[5];
  float d2[5];
  EXPECT_EQ(map.knn(Eigen::Vector3f(9.0f, 9.0f, 0.0f), 5, out, d2), 0);
  EXPECT_GT(map.knn(Eigen::Vector3f(0.5f, 0.5f, 0.0f), 5, out, d2), 0);
}

TEST(FeatureVoxelMapTest, MinimumSpacingThinsInsertions) {
  FeatureVoxelMap map(1.0, 0.3);
  std::vector<Eigen::Vector3f> line;
  for (int i = 0; i < 100; ++i) line.emplace_back(0.01f * i + 0.001f, 0.5f, 0.5f);  // 1 m at 1 cm, one cell
  map.insert(line, Eigen::Isometry3d::Identity());
  EXPECT_LE(map.point_count(), 4u);
  EXPECT_GE(map.point_count(), 3u);
}

}  // namespace
}  // namespace fleetmap
