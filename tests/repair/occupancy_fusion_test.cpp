// OctoMap fusion of registered sweeps: a wall that was torn down is carved
// away by later rays, a car driving through is not baked in, and the static
// surfaces that remain keep centimetre accuracy (mean of hits per voxel).
#include "repair/occupancy_fusion.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tests/repair/repair_test_scene.hpp"

namespace fleetmap {
namespace {

using repair_test::cast_sweep;
using repair_test::pose_xyz_yaw;
using repair_test::SceneBox;

const SceneBox kGround{{-30, -30, -1}, {40, 30, 0}};
const SceneBox kBackWall{{20, -15, 0}, {21, 15, 5}};
const SceneBox kOldWall{{10, -4, 0}, {10.3, 4, 3}};

AlignedBox3d region() { return {{5, -10, -1}, {25, 10, 6}}; }

std::vector<Eigen::Vector3d> to_map(const Eigen::Isometry3d& T, const std::vector<Eigen::Vector3d>& pts) {
  std::vector<Eigen::Vector3d> out;
  for (const auto& p : pts) out.push_back(T * p);
  return out;
}

std::size_t count_in(const std::vector<FusedPoint>& pts, const AlignedBox3d& box) {
  std::size_t n = 0;
  for (const FusedPoint& p : pts) n += box.contains(p.position_m) ? 1 : 0;
  return n;
}

OccupancyFusionSettings test_settings() {
  OccupancyFusionSettings s;
  s.min_hits = 1;        // the synthetic lidar is sparse: one hit per voxel is common
  s.resolution_m = 0.2;  // coarse, so a few sweeps cross every voxel often (and the test stays fast)
  return s;
}

TEST(OccupancyFusion, CarvesARemovedWallAndKeepsTheSurfacesBehindIt) {
  auto fusion = OccupancyFusion::create(test_settings(), region());
  ASSERT_TRUE(fusion.ok()) << fusion.status().to_string();
  for (int k = 0; k < 20; ++k) {
    const Eigen::Isometry3d T = pose_xyz_yaw(0.15 * k, 0.05 * k, 1.5, 0.0);
    std::vector<SceneBox> scene{kGround, kBackWall};
    if (k < 3) scene.push_back(kOldWall);  // the wall stood during the first sweeps only
    (*fusion)->insert_sweep(T.translation(), to_map(T, cast_sweep(scene, T, 0.5)));
  }
  const auto pts = (*fusion)->occupied(region());
  ASSERT_GT(pts.size(), 500u);
  // The old wall (minus its foot on the ground) is gone: of its ~500 face
  // voxels at most a few that later rays barely crossed may survive
  // (without carving all of them stay).
  EXPECT_LE(count_in(pts, {{9.8, -4, 0.4}, {10.6, 4, 3.1}}), 10u);
  // The back wall and the ground are there, and in place to a centimetre.
  double wall_err = 0.0, ground_err = 0.0;
  std::size_t wall = 0, ground = 0;
  for (const FusedPoint& p : pts) {
    if (p.position_m.x() > 19.8 && p.position_m.z() > 0.3) {
      wall_err += std::abs(p.position_m.x() - 20.0);
      ++wall;
    } else if (p.position_m.z() < 0.2 && p.position_m.x() < 19.0) {
      ground_err += std::abs(p.position_m.z());
      ++ground;
    }
  }
  ASSERT_GT(wall, 100u);
  ASSERT_GT(ground, 200u) << "grazing rays carved the ground away";
  EXPECT_LT(wall_err / static_cast<double>(wall), 0.01);
  EXPECT_LT(ground_err / static_cast<double>(ground), 0.01);
  EXPECT_GT((*fusion)->stats().free_updates, 0u);
}

TEST(OccupancyFusion, TellsWhereNoRayWent) {
  // Sweeps from the west of a standing wall: the space in front of it and
  // the wall itself were seen, the space behind the back wall never was.
  auto fusion = OccupancyFusion::create(test_settings(), region());
  ASSERT_TRUE(fusion.ok()) << fusion.status().to_string();
  for (int k = 0; k < 10; ++k) {
    const Eigen::Isometry3d T = pose_xyz_yaw(0.3 * k, 0.0, 1.5, 0.0);
    (*fusion)->insert_sweep(T.translation(), to_map(T, cast_sweep({kGround, kBackWall}, T, 0.5)));
  }
  const std::vector<Eigen::Vector3d> probes{{15.0, 0.0, 1.0},   // in front of the back wall, crossed by its rays
                                            {20.0, 0.0, 1.0},   // on the back wall
                                            {23.0, 0.0, 1.0},   // behind it: no ray went there
                                            {22.0, 8.0, 5.5},   // behind it and high
                                            {30.0, 0.0, 1.0}};  // outside the region: never traced
  std::vector<bool> unseen;
  (*fusion)->unobserved(probes, 0.5, unseen);
  EXPECT_EQ(unseen, (std::vector<bool>{false, false, true, true, true}));
}

TEST(OccupancyFusion, IgnoresAMovingObject) {
  auto fusion = OccupancyFusion::create(test_settings(), region());
  ASSERT_TRUE(fusion.ok());
  std::size_t car_hits = 0;
  for (int k = 0; k < 24; ++k) {
    const Eigen::Isometry3d T = pose_xyz_yaw(0.1 * k, 0.0, 1.5, 0.0);
    std::vector<SceneBox> scene{kGround, kBackWall};
    // A car crossing the street in front of the robot during the first 14
    // sweeps, 1.2 m per sweep, then out of the region.
    if (k < 14) {
      const double y = -8.0 + 1.2 * k;
      scene.push_back({{14, y - 1.0, 0}, {16, y + 1.0, 1.5}});
    }
    const auto pts = to_map(T, cast_sweep(scene, T, 0.5));
    for (const auto& p : pts) car_hits += (p.x() > 13.9 && p.x() < 16.1 && p.z() > 0.2) ? 1 : 0;
    (*fusion)->insert_sweep(T.translation(), pts);
  }
  ASSERT_GT(car_hits, 300u);
  const auto pts = (*fusion)->occupied(region());
  const std::size_t car_left = count_in(pts, {{13.9, -10, 0.2}, {16.1, 10, 1.6}});
  EXPECT_LT(car_left, car_hits / 50) << "the car was baked into the map";
  EXPECT_GT(count_in(pts, {{19.8, -10, 0.3}, {20.3, 10, 5}}), 100u) << "the static wall behind it is missing";
}

// A hedge beside the street: a beam entering it returns from a random depth
// inside or passes through to the wall behind (Beer-Lambert). The beams
// that pass cross voxels other beams of the same sweep hit: no evidence
// that the hedge is gone. OctoMap's update alone carves most of it away.
std::vector<Eigen::Vector3d> sweep_with_hedge(const Eigen::Isometry3d& T, std::mt19937& rng) {
  const SceneBox hedge{{12, 3, 0}, {18, 4, 1.2}};
  const std::vector<SceneBox> solid{kGround, kBackWall, {{5, 6, 0}, {25, 7, 3}}};
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Vector3d> pts;
  const Eigen::Vector3d o = T.translation();
  for (int ring = 0; ring < 16; ++ring) {
    const double el = (-15.0 + 2.0 * ring) * M_PI / 180.0;
    for (double az = 0.0; az < 360.0; az += 0.5) {
      const double a = az * M_PI / 180.0;
      const Eigen::Vector3d d_l(std::cos(el) * std::cos(a), std::cos(el) * std::sin(a), std::sin(el));
      if (d_l.x() < 0.0) continue;  // the region lies ahead
      const Eigen::Vector3d d = T.linear() * d_l;
      double best = 40.0;
      for (const SceneBox& b : solid) best = std::min(best, repair_test::ray_box(o, d, b));
      const double in = repair_test::ray_box(o, d, hedge);
      if (in < best && u(rng) < 0.25) best = in + 0.3 * u(rng);  // a return from inside the hedge
      if (best < 40.0) pts.push_back(d_l * best);
    }
  }
  return pts;
}

TEST(OccupancyFusion, KeepsAHedgeThatItsOwnBeamsPassThrough) {
  std::size_t kept[2] = {0, 0};
  for (const double support_cell_m : {0.0, 0.4}) {
    OccupancyFusionSettings s;  // the repair's own resolution and hit count
    s.support_cell_m = support_cell_m;
    auto fusion = OccupancyFusion::create(s, region());
    ASSERT_TRUE(fusion.ok()) << fusion.status().to_string();
    std::mt19937 rng(7);
    for (int k = 0; k < 16; ++k) {
      const Eigen::Isometry3d T = pose_xyz_yaw(6.0 + 0.8 * k, -2.0, 1.5, 0.0);
      (*fusion)->insert_sweep(T.translation(), to_map(T, sweep_with_hedge(T, rng)));
    }
    // The hedge's occupied voxels.
    const std::size_t n = (*fusion)->occupied({{12, 3, 0.1}, {18, 4.3, 1.2}}).size();
    kept[support_cell_m > 0.0 ? 1 : 0] = n;
  }
  EXPECT_GT(kept[1], kept[0] * 5 / 4) << "the hedge was carved away: " << kept[1] << " voxels kept, " << kept[0]
                                      << " by OctoMap's update alone";
}

TEST(OccupancyFusion, RefusesBadSettingsAndRegions) {
  OccupancyFusionSettings s;
  s.resolution_m = 0.0;
  EXPECT_EQ(OccupancyFusion::create(s, region()).status().code(), StatusCode::kInvalidArgument);
  s = OccupancyFusionSettings{};
  s.prob_hit = 0.4;
  EXPECT_EQ(OccupancyFusion::create(s, region()).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(OccupancyFusion::create(OccupancyFusionSettings{}, {{1, 1, 1}, {0, 2, 2}}).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
