// A wall rebuilt from a street-level recording has its rows where the rings
// hit it and bands between them that no ray reached. The robots' rim test
// needs the rows below a wall's top to tell a ray skimming over the top from
// one going through the wall: without the gap fill the rebuilt wall
// condemns itself (the demo world's tile (-2,-6), docs/results.md).
#include "repair/vertical_gap_fill.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "localizer/free_space_checker.hpp"
#include "repair/occupancy_fusion.hpp"
#include "tests/repair/repair_test_scene.hpp"

namespace fleetmap {
namespace {

using repair_test::cast_sweep;
using repair_test::pose_xyz_yaw;
using repair_test::SceneBox;

constexpr double kTileM = 20.0;
constexpr double kWallTopM = 1.32;
const TileKey kWallTile{1, 0};  // x 20..40, y 0..20

// With `opening`, the low wall is a rail over an opening at 0.8-1.2 m that
// the recording's lowest rays pass through.
std::vector<SceneBox> scene(bool opening) {
  std::vector<SceneBox> s{{{-5, -10, -1}, {45, 20, 0}},  // ground
                          {{35, -10, 0}, {36, 20, 5}}};  // a building far behind the wall
  if (opening) {
    s.push_back({{20, 1, 0}, {20.2, 6, 0.8}});
    s.push_back({{20, 1, 1.2}, {20.2, 6, kWallTopM}});
  } else {
    s.push_back({{20, 1, 0}, {20.2, 6, kWallTopM}});  // a low wall facing the street
  }
  return s;
}

// The recording: a lidar 1.05 m up driving towards the wall, 12-20 m from
// it, as the repair's robot passed it. Its +-1 deg rings hit the wall at
// 0.7-0.84 m and 1.26-1.32 m; nothing between.
std::unique_ptr<OccupancyFusion> fuse_recording(bool opening = false, double support_cell_m = 0.4) {
  OccupancyFusionSettings s;
  s.min_hits = 1;  // the synthetic lidar is sparse
  s.support_cell_m = support_cell_m;
  auto fusion = OccupancyFusion::create(s, {{19, -1, -1}, {41, 21, 6}});
  EXPECT_TRUE(fusion.ok());
  for (double x = 0.0; x <= 8.0; x += 0.25) {
    const Eigen::Isometry3d T = pose_xyz_yaw(x, 3.5, 1.05, 0.0);
    std::vector<Eigen::Vector3d> pts;
    for (const Eigen::Vector3d& p : cast_sweep(scene(opening), T, 0.5, 60.0)) pts.push_back(T * p);
    (*fusion)->insert_sweep(T.translation(), pts);
  }
  return std::move(*fusion);
}

TileCloud wall_tile(const std::vector<FusedPoint>& fused) {
  TileCloud cloud;
  cloud.key = kWallTile;
  for (const FusedPoint& f : fused) {
    const Eigen::Vector3d p = f.position_m - Eigen::Vector3d(kTileM, 0.0, 0.0);
    cloud.points.push_back({static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())});
  }
  return cloud;
}

// The rim test alone, without the one-sided test (side_tolerance_m), which
// since session 16 also lets a ray skim over a lone top row: the gap fill
// is what the rim test needs.
FreeSpaceSettings rim_test_only() {
  FreeSpaceSettings s;
  s.side_tolerance_m = 0.0;
  return s;
}

// A later robot's ray from 20 m before the wall passing 1 cm over its top to
// the building behind: what the wall's rim does, not a violation.
std::uint32_t violating_rays_over_the_top(const TileCloud& cloud, const FreeSpaceSettings& settings = {}) {
  auto checker = FreeSpaceChecker::create(settings, kTileM);
  EXPECT_TRUE(checker.ok());
  EXPECT_TRUE((*checker)->add_tile(cloud).ok());
  const Eigen::Vector3d origin(0.0, 3.5, 1.05);
  const double slope = (kWallTopM + 0.01 - origin.z()) / 20.0;
  const Eigen::Vector3d hit(35.0, 3.5, origin.z() + 35.0 * slope);
  auto counts = (*checker)->check(origin, {hit});
  EXPECT_TRUE(counts.ok());
  std::uint32_t violating = 0;
  for (const TileRayCounts& c : *counts) violating += c.key == kWallTile ? c.violating_rays : 0;
  return violating;
}

std::size_t count_between(const std::vector<FusedPoint>& pts, double z0, double z1) {
  std::size_t n = 0;
  for (const FusedPoint& p : pts) {
    const bool on_wall = p.position_m.x() > 19.9 && p.position_m.x() < 20.3;
    n += on_wall && p.position_m.z() > z0 && p.position_m.z() < z1 ? 1 : 0;
  }
  return n;
}

TEST(VerticalGapFill, ARebuiltWallTopIsARimNotASurfaceTheRaysGoThrough) {
  const auto fusion = fuse_recording();
  const AlignedBox3d tile{{20, 0, -1}, {40, 20, 6}};
  std::vector<FusedPoint> fused = fusion->occupied(tile);
  // The recording's rows, and the band between them it never reached.
  ASSERT_GT(count_between(fused, 1.2, 1.32), 10u);
  ASSERT_GT(count_between(fused, 0.6, 0.85), 10u);
  ASSERT_EQ(count_between(fused, 0.9, 1.2), 0u);
  EXPECT_GE(violating_rays_over_the_top(wall_tile(fused), rim_test_only()), 1u)
      << "the cause: the top row alone fails the rim test";
  EXPECT_EQ(violating_rays_over_the_top(wall_tile(fused)), 0u) << "all of the row lies below the ray";

  const std::size_t filled = fill_vertical_gaps(*fusion, 0.4, fused);
  EXPECT_GT(filled, 0u);
  EXPECT_GT(count_between(fused, 0.9, 1.2), 10u);
  EXPECT_EQ(violating_rays_over_the_top(wall_tile(fused), rim_test_only()), 0u);
  EXPECT_EQ(violating_rays_over_the_top(wall_tile(fused)), 0u);
  // Filled points lie on the faces (the wall's, and the building's between
  // its rows), never in the open.
  for (std::size_t i = fused.size() - filled; i < fused.size(); ++i) {
    const double x = fused[i].position_m.x();
    EXPECT_TRUE(std::abs(x - 20.0) < 0.1 || std::abs(x - 35.0) < 0.1) << x;
    EXPECT_EQ(fused[i].hits, 0u);
  }
}

TEST(VerticalGapFill, LeavesGapsThatRaysCrossedOrThatAreTooTall) {
  const AlignedBox3d tile{{20, 0, -1}, {40, 20, 6}};
  {
    const auto fusion = fuse_recording();
    std::vector<FusedPoint> fused = fusion->occupied(tile);
    fill_vertical_gaps(*fusion, 0.2, fused);
    EXPECT_EQ(count_between(fused, 0.9, 1.2), 0u) << "the wall's 0.3 m band is taller than 0.2 m";
    EXPECT_EQ(fill_vertical_gaps(*fusion, 0.0, fused), 0u);
  }
  // An opening the recording's rays carved stays open. (With the support
  // rule on, rays next to the sweep's own hits do not carve: an opening that
  // small beside the wall is unknown to the fusion, as it is to the robots'
  // support test, and is closed.)
  const auto fusion = fuse_recording(/*opening=*/true, /*support_cell_m=*/0.0);
  std::vector<FusedPoint> fused = fusion->occupied(tile);
  ASSERT_GT(count_between(fused, 1.2, 1.32), 10u);
  ASSERT_GT(count_between(fused, 0.6, 0.8), 10u);
  fill_vertical_gaps(*fusion, 0.4, fused);
  EXPECT_EQ(count_between(fused, 0.85, 1.2), 0u);
}

}  // namespace
}  // namespace fleetmap
