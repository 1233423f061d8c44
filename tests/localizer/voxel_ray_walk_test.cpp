#include "localizer/voxel_ray_walk.hpp"

#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <random>
#include <sstream>
#include <vector>

namespace fleetmap {
namespace {

std::vector<octomap::OcTreeKey> walked_keys(const VoxelRayWalk& walk, const octomap::point3d& from,
                                            const octomap::point3d& to, bool& in_bounds) {
  std::vector<octomap::OcTreeKey> keys;
  in_bounds = walk.walk(from, to, [&](const octomap::OcTreeKey& key) {
    keys.push_back(key);
    return false;
  });
  return keys;
}

std::string describe(const std::vector<octomap::OcTreeKey>& keys) {
  std::ostringstream out;
  for (const octomap::OcTreeKey& k : keys) out << "(" << k[0] << "," << k[1] << "," << k[2] << ")";
  return out.str();
}

// The walk against OctoMap's own ray: the same return value and the same
// keys in the same order.
void expect_same_as_octomap(const octomap::OcTree& tree, const VoxelRayWalk& walk, const octomap::point3d& from,
                            const octomap::point3d& to) {
  octomap::KeyRay ray;
  const bool octomap_ok = tree.computeRayKeys(from, to, ray);
  bool ok = false;
  const std::vector<octomap::OcTreeKey> keys = walked_keys(walk, from, to, ok);
  ASSERT_EQ(ok, octomap_ok) << from << " -> " << to;
  const std::vector<octomap::OcTreeKey> expected(ray.begin(), ray.end());
  ASSERT_EQ(keys.size(), expected.size())
      << from << " -> " << to << "\nwalk:    " << describe(keys) << "\noctomap: " << describe(expected);
  for (std::size_t i = 0; i < keys.size(); ++i) {
    ASSERT_TRUE(keys[i] == expected[i]) << from << " -> " << to << " key " << i << "\nwalk:    " << describe(keys)
                                        << "\noctomap: " << describe(expected);
  }
}

class VoxelRayWalkTest : public ::testing::TestWithParam<double> {};

TEST_P(VoxelRayWalkTest, KeysOfPointsAreOctomapsCheckedKeys) {
  const double resolution = GetParam();
  octomap::OcTree tree(resolution);
  const VoxelRayWalk walk(resolution);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> coordinate(-200.0f, 200.0f);
  const double edge = 32768.0 * resolution;
  const std::vector<float> special = {0.0f,
                                      -0.0f,
                                      static_cast<float>(resolution),
                                      static_cast<float>(-resolution),
                                      static_cast<float>(edge) - 0.001f,
                                      static_cast<float>(edge),
                                      static_cast<float>(-edge),
                                      static_cast<float>(-edge) - 0.5f,
                                      std::numeric_limits<float>::infinity(),
                                      std::numeric_limits<float>::quiet_NaN()};
  for (int i = 0; i < 2000 + static_cast<int>(special.size()); ++i) {
    const float c = i < static_cast<int>(special.size()) ? special[static_cast<std::size_t>(i)] : coordinate(rng);
    octomap::key_type expected = 0, key = 0;
    const bool expected_ok = tree.coordToKeyChecked(static_cast<double>(c), expected);
    if (std::isnan(c) || std::isinf(c)) {
      EXPECT_FALSE(walk.key_of(static_cast<double>(c), key)) << c;  // octomap's int conversion is undefined there
      continue;
    }
    ASSERT_EQ(walk.key_of(static_cast<double>(c), key), expected_ok) << c;
    if (expected_ok) {
      EXPECT_EQ(key, expected) << c;
    }
  }
}

// Random rays of up to 60 m, as the checker casts from a sensor.
TEST_P(VoxelRayWalkTest, VisitsOctomapsKeysOnRandomRays) {
  const double resolution = GetParam();
  octomap::OcTree tree(resolution);
  const VoxelRayWalk walk(resolution);
  std::mt19937 rng(18);
  std::uniform_real_distribution<float> centre(-500.0f, 500.0f), offset(-60.0f, 60.0f), height(-5.0f, 25.0f);
  for (int trial = 0; trial < 20000; ++trial) {
    const octomap::point3d from(centre(rng), centre(rng), height(rng));
    const octomap::point3d to = from + octomap::point3d(offset(rng), offset(rng), offset(rng) / 4.0f);
    expect_same_as_octomap(tree, walk, from, to);
    if (HasFatalFailure()) return;
  }
}

// Rays along an axis or a diagonal, from and to voxel borders and centres:
// where the nearest border is a tie or the end lies exactly on a border.
TEST_P(VoxelRayWalkTest, VisitsOctomapsKeysOnAxisParallelAndBorderRays) {
  const double resolution = GetParam();
  octomap::OcTree tree(resolution);
  const VoxelRayWalk walk(resolution);
  const auto r = static_cast<float>(resolution);
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> cell(-40, 40), run(-30, 30);
  std::uniform_int_distribution<int> part(0, 3);  // border, centre, just below / above a border
  auto coordinate = [&](int k) {
    switch (part(rng)) {
      case 0: return static_cast<float>(k) * r;
      case 1: return (static_cast<float>(k) + 0.5f) * r;
      case 2: return std::nextafter(static_cast<float>(k) * r, -1e9f);
      default: return std::nextafter(static_cast<float>(k) * r, 1e9f);
    }
  };
  for (int trial = 0; trial < 20000; ++trial) {
    const int kx = cell(rng), ky = cell(rng), kz = cell(rng);
    const octomap::point3d from(coordinate(kx), coordinate(ky), coordinate(kz));
    // Move along 1, 2 or 3 axes by whole voxels (axis-parallel, face and space diagonals).
    const int axes = trial % 7 + 1;
    const int n = run(rng);
    const int mx = (axes & 1) ? n : 0, my = (axes & 2) ? ((trial / 7) % 2 ? n : -n) : 0, mz = (axes & 4) ? n : 0;
    const octomap::point3d to(coordinate(kx + mx), coordinate(ky + my), coordinate(kz + mz));
    expect_same_as_octomap(tree, walk, from, to);
    if (HasFatalFailure()) return;
  }
}

// Degenerate and out-of-range rays: one voxel, zero length, an end outside
// the key space (no keys, false), rays along the key space's edge.
TEST_P(VoxelRayWalkTest, VisitsOctomapsKeysOnEdgeCases) {
  const double resolution = GetParam();
  octomap::OcTree tree(resolution);
  const VoxelRayWalk walk(resolution);
  const auto r = static_cast<float>(resolution);
  const auto edge = static_cast<float>(32768.0 * resolution);
  const std::vector<std::pair<octomap::point3d, octomap::point3d>> rays = {
      {{0, 0, 0}, {0, 0, 0}},
      {{0.1f * r, 0.1f * r, 0.1f * r}, {0.9f * r, 0.9f * r, 0.9f * r}},
      {{0, 0, 0}, {r, 0, 0}},
      {{0, 0, 0}, {-r, 0, 0}},
      {{0, 0, 0}, {0, 0, -10 * r}},
      {{-0.5f * r, 0, 0}, {0.5f * r, 0, 0}},
      {{0, 0, 0}, {edge + 1.0f, 0, 0}},
      {{-edge - 1.0f, 0, 0}, {0, 0, 0}},
      {{edge - 0.5f * r, 0, 0}, {edge - 30.5f * r, 3 * r, 0}},
      {{-edge + 0.5f * r, -edge + 0.5f * r, 0}, {-edge + 20.5f * r, -edge + 10.5f * r, 4 * r}},
  };
  for (const auto& [from, to] : rays) {
    expect_same_as_octomap(tree, walk, from, to);
    if (HasFatalFailure()) return;
  }
  // Not finite: outside the key space (octomap's int conversion is undefined there).
  bool ok = true;
  EXPECT_TRUE(walked_keys(walk, {0, 0, 0}, {std::numeric_limits<float>::quiet_NaN(), 0, 0}, ok).empty());
  EXPECT_FALSE(ok);
  EXPECT_TRUE(walked_keys(walk, {std::numeric_limits<float>::infinity(), 0, 0}, {0, 0, 0}, ok).empty());
  EXPECT_FALSE(ok);
}

TEST(VoxelRayWalk, StopsWhenTheVisitorSaysSo) {
  const VoxelRayWalk walk(0.4);
  int visited = 0;
  EXPECT_TRUE(walk.walk(octomap::point3d(0, 0, 0), octomap::point3d(20, 0, 0),
                        [&](const octomap::OcTreeKey&) { return ++visited == 3; }));
  EXPECT_EQ(visited, 3);
}

INSTANTIATE_TEST_SUITE_P(Resolutions, VoxelRayWalkTest, ::testing::Values(0.4, 0.1, 1.0, 0.25));

}  // namespace
}  // namespace fleetmap
