// Helpers of the free-space checker's tests (free_space_checker_test.cpp,
// free_space_survey_test.cpp): a checker over 20 m tiles of a world of boxes,
// and the hits of a simulated sweep.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <memory>
#include <utility>
#include <vector>

#include "localizer/free_space_checker.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"
#include "tests/localizer/ndt_test_scenes.hpp"

namespace fleetmap {

using testing::WorldBox;

constexpr double kTile = 20.0;

inline std::unique_ptr<FreeSpaceChecker> make_checker(const FreeSpaceSettings& settings = {}) {
  auto checker = FreeSpaceChecker::create(settings, kTile);
  EXPECT_TRUE(checker.ok()) << checker.status().to_string();
  return std::move(checker).value();
}

inline void add_world(FreeSpaceChecker& checker, const std::vector<WorldBox>& boxes) {
  for (const auto& [key, cloud] : testing::cut_tiles(testing::sample_world(boxes, 40.0, 7), kTile)) {
    ASSERT_TRUE(checker.add_tile(cloud).ok());
  }
}

// Hits of a sweep, in the map frame.
inline std::vector<Eigen::Vector3d> sweep_hits(const std::vector<WorldBox>& world,
                                               const Eigen::Isometry3d& T_map_sensor) {
  std::vector<Eigen::Vector3d> hits;
  for (const Eigen::Vector3f& p : testing::simulate_sweep(world, T_map_sensor))
    hits.push_back(T_map_sensor * p.cast<double>());
  return hits;
}

inline const TileRayCounts* find(const std::vector<TileRayCounts>& counts, TileKey key) {
  for (const auto& c : counts) {
    if (c.key == key) return &c;
  }
  return nullptr;
}

}  // namespace fleetmap
