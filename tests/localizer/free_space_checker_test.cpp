#include "localizer/free_space_checker.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <set>
#include <tuple>

#include "tests/localizer/free_space_checker_fixture.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"
#include "tests/localizer/ndt_test_scenes.hpp"

namespace fleetmap {
namespace {

TEST(FreeSpaceChecker, RefusesBadSettings) {
  FreeSpaceSettings s;
  s.resolution_m = 0.3;  // 20 / 0.3 is not an integer: voxels would straddle tiles
  EXPECT_EQ(FreeSpaceChecker::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = FreeSpaceSettings{};
  s.max_rays = 0;
  EXPECT_EQ(FreeSpaceChecker::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = FreeSpaceSettings{};
  s.edge_centroid_ratio = 1.5;
  EXPECT_EQ(FreeSpaceChecker::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = FreeSpaceSettings{};
  s.stop_margin_m = -1.0;
  EXPECT_EQ(FreeSpaceChecker::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  auto checker = make_checker();
  EXPECT_EQ(checker->check(Eigen::Vector3d(NAN, 0, 0), {Eigen::Vector3d(1, 2, 3)}).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(FreeSpaceChecker, MapThatMatchesTheWorldHasNoViolations) {
  const auto world = testing::two_tile_world();
  auto checker = make_checker();
  add_world(*checker, world);
  EXPECT_EQ(checker->tile_count(), 2u);
  EXPECT_GT(checker->occupied_voxels(TileKey{0, 0}), 1000u);
  // Grazing floor hits and walls seen at an angle included.
  for (const auto& T : {testing::pose_xyz_yaw(20.0, 9.0, 1.5, 0.3), testing::pose_xyz_yaw(8.0, 6.0, 1.2, -1.0)}) {
    const auto hits = sweep_hits(world, T);
    std::vector<Eigen::Vector3f> normals;
    for (const auto& h : hits) normals.push_back(testing::surface_normal(world, h));
    auto total = [](const std::vector<TileRayCounts>& counts) {
      std::pair<std::uint32_t, std::uint32_t> rv{0, 0};
      for (const auto& c : counts) {
        rv.first += c.rays;
        rv.second += c.violating_rays;
      }
      return rv;
    };
    auto with_normals = checker->check(T.translation(), hits, &normals);
    ASSERT_TRUE(with_normals.ok());
    const auto [rays, violating] = total(*with_normals);
    EXPECT_GT(rays, 300u);
    // A ray through a voxel's core beside a pillar's edge may remain: well under 1 %.
    EXPECT_LT(violating, rays / 100) << "intact map: rays " << rays << ", violating " << violating;
    // Without normals only the ground is known: walls seen at a grazing
    // angle may be brushed by a few rays, never many.
    auto without = checker->check(T.translation(), hits);
    ASSERT_TRUE(without.ok());
    EXPECT_LT(total(*without).second, rays / 20);
  }
  std::vector<Eigen::Vector3f> wrong_size(3);
  EXPECT_EQ(checker->check(Eigen::Vector3d(20, 9, 1.5), {Eigen::Vector3d(1, 2, 3)}, &wrong_size).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(FreeSpaceChecker, WallTheWorldNoLongerHasIsSeenThrough) {
  auto map_world = testing::two_tile_world();
  const WorldBox demolished{{30.0, 4.0, 0.0}, {30.3, 16.0, 3.5}};  // in tile (1,0)
  map_world.push_back(demolished);
  auto checker = make_checker();
  add_world(*checker, map_world);
  const auto world_now = testing::two_tile_world();  // without it
  const Eigen::Isometry3d T = testing::pose_xyz_yaw(18.0, 10.0, 1.5, 0.0);
  auto counts = checker->check(T.translation(), sweep_hits(world_now, T));
  ASSERT_TRUE(counts.ok());
  const TileRayCounts* near = find(*counts, TileKey{0, 0});
  const TileRayCounts* far = find(*counts, TileKey{1, 0});
  ASSERT_NE(near, nullptr);
  ASSERT_NE(far, nullptr);
  // The rays toward the east wall cross the demolished wall (most of the
  // tile's other rays end on its floor before reaching it).
  EXPECT_GT(far->violating_rays, far->rays / 10) << far->violating_rays << " of " << far->rays;
  EXPECT_GE(far->violated_voxels, far->violating_rays);
  // The violation belongs to the tile holding the stale wall, not to the one the rays start in.
  EXPECT_LT(near->violating_rays, near->rays / 50 + 1) << near->violating_rays << " of " << near->rays;
}

TEST(FreeSpaceChecker, MatchesABruteForceRayMarch) {
  // Reference: march each ray in 1 cm steps through a voxel -> points map
  // built from the map points; a voxel is violated when one of its points
  // lies within point_clearance_m of the ray before its stop point, at a
  // clear angle to the voxel's plane when its points are planar, no hit of
  // the scan lies in its 3x3x3 block, and the map points around the ray's
  // closest approach do not all lie to one side of it (a rim). DDA (OctoMap) and marching
  // agree up to rays that clip a voxel corner.
  auto map_world = testing::two_tile_world();
  map_world.push_back({{30.0, 4.0, 0.0}, {30.3, 16.0, 3.5}});
  map_world.push_back({{10.0, 8.0, 0.0}, {10.2, 12.0, 2.0}});
  const auto points = testing::sample_world(map_world, 40.0, 7);
  FreeSpaceSettings s;
  s.max_rays = 100000;  // every ray
  auto checker = make_checker(s);
  for (const auto& [key, cloud] : testing::cut_tiles(points, kTile)) ASSERT_TRUE(checker->add_tile(cloud).ok());
  using Voxel = std::tuple<long, long, long>;
  auto voxel_of = [&](const Eigen::Vector3d& p) {
    return Voxel{std::lround(std::floor(p.x() / s.resolution_m)), std::lround(std::floor(p.y() / s.resolution_m)),
                 std::lround(std::floor(p.z() / s.resolution_m))};
  };
  std::map<Voxel, std::vector<Eigen::Vector3d>> voxels;
  for (const auto& p : points) voxels[voxel_of(p)].push_back(p);
  std::map<Voxel, Eigen::Vector3d> normals;  // planar voxels only
  for (const auto& [v, pts] : voxels) {
    if (pts.size() < 5) continue;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : pts) mean += p;
    mean /= static_cast<double>(pts.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov / static_cast<double>(pts.size()));
    if (eig.eigenvalues()(0) <= s.planarity_ratio * eig.eigenvalues()(1)) normals[v] = eig.eigenvectors().col(0);
  }
  const Eigen::Isometry3d T = testing::pose_xyz_yaw(18.0, 9.0, 1.5, 0.4);
  const auto hits = sweep_hits(testing::two_tile_world(), T);
  std::set<Voxel> hit_voxels;
  for (const auto& h : hits) hit_voxels.insert(voxel_of(h));
  auto supported = [&](const Voxel& v) {
    for (long dx = -1; dx <= 1; ++dx)
      for (long dy = -1; dy <= 1; ++dy)
        for (long dz = -1; dz <= 1; ++dz)
          if (hit_voxels.count({std::get<0>(v) + dx, std::get<1>(v) + dy, std::get<2>(v) + dz})) return true;
    return false;
  };
  std::size_t reference = 0;
  for (const auto& hit : hits) {
    const Eigen::Vector3d d = hit - T.translation();
    const double length = d.norm();
    double margin = s.stop_margin_m;
    if (d.z() < 0.0) margin = std::clamp(s.surface_clearance_m * length / -d.z(), margin, s.max_stop_margin_m);
    if (length > s.max_ray_length_m || length - margin <= s.resolution_m) continue;
    const Eigen::Vector3d u = d / length;
    // The voxel the stopped ray ends in is not traversed (as OctoMap's computeRayKeys).
    const auto end_voxel = voxel_of(T.translation() + d * ((length - margin) / length));
    bool violated = false;
    std::set<Voxel> visited;
    for (double t = 0.0; t < length - margin && !violated; t += 0.01) {
      const auto v = voxel_of(T.translation() + u * t);
      if (v == end_voxel || !visited.insert(v).second) continue;
      const auto it = voxels.find(v);
      if (it == voxels.end() || supported(v)) continue;
      const auto n = normals.find(v);
      if (n != normals.end() && std::abs(n->second.dot(u)) < s.min_incidence_cos) continue;
      double best = s.point_clearance_m;
      std::optional<double> best_along;
      for (const auto& p : it->second) {
        const Eigen::Vector3d w = p - T.translation();
        const double along = w.dot(u);
        const double off = (w - u * along).norm();
        if (along > 0.0 && along <= length - margin && off <= best) {
          best = off;
          best_along = along;
        }
      }
      if (!best_along) continue;
      // Rim: every map point within edge_radius_m of the ray's closest point, by brute force.
      const Eigen::Vector3d closest = T.translation() + u * *best_along;
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      std::size_t around = 0;
      for (const auto& p : points) {
        const Eigen::Vector3d q = p - closest;
        if (q.norm() > s.edge_radius_m) continue;
        sum += q - u * q.dot(u);
        ++around;
      }
      const bool rim = around >= s.edge_min_points &&
                       (sum / static_cast<double>(around)).norm() >= s.edge_centroid_ratio * s.edge_radius_m;
      violated = !rim;
    }
    reference += violated;
  }
  auto counts = checker->check(T.translation(), hits);
  ASSERT_TRUE(counts.ok());
  std::size_t violating = 0;
  for (const auto& c : *counts) violating += c.violating_rays;
  ASSERT_GT(reference, 50u);
  // A ray that crosses two tiles and violates in both counts twice in the
  // checker; allow that and the corner cases a few percent.
  EXPECT_NEAR(static_cast<double>(violating), static_cast<double>(reference), 0.05 * reference + 2.0);
}

TEST(FreeSpaceChecker, SupportByTheScansHitsNeverHidesADemolishedWall) {
  // Support (hits of the scan within a voxel of a crossed map voxel) only
  // removes crossings beside surfaces that are still there: on an intact
  // map it never adds violations, and a demolished wall, which no ray hits,
  // is still seen through.
  auto stale = testing::two_tile_world();
  stale.push_back({{30.0, 4.0, 0.0}, {30.3, 16.0, 3.5}});
  FreeSpaceSettings without;
  without.support_radius_voxels = 0;
  for (const auto& map_world : {testing::two_tile_world(), stale}) {
    auto with_support = make_checker(), bare = make_checker(without);
    add_world(*with_support, map_world);
    add_world(*bare, map_world);
    for (const auto& T : {testing::pose_xyz_yaw(18.0, 10.0, 1.5, 0.0), testing::pose_xyz_yaw(20.0, 9.0, 1.5, 0.3)}) {
      const auto hits = sweep_hits(testing::two_tile_world(), T);
      auto ca = with_support->check(T.translation(), hits), cb = bare->check(T.translation(), hits);
      ASSERT_TRUE(ca.ok() && cb.ok());
      const TileRayCounts* a = find(*ca, TileKey{1, 0});
      const TileRayCounts* b = find(*cb, TileKey{1, 0});
      ASSERT_NE(a, nullptr);
      ASSERT_NE(b, nullptr);
      EXPECT_EQ(a->rays, b->rays);
      EXPECT_LE(a->violating_rays, b->violating_rays);
      EXPECT_EQ(b->supported_rays, 0u);
      if (map_world.size() > testing::two_tile_world().size() && T.translation().y() == 10.0) {
        EXPECT_GT(a->violating_rays, a->rays / 10) << a->violating_rays << " of " << a->rays;
      }
    }
  }
}

TEST(FreeSpaceChecker, GlassThatReturnsToSomeScansOfTheWindowIsNotSeenThrough) {
  // A pane the world still has but that returns only to some beams (glass
  // lets a share through): in one scan it returns on its south half, in the
  // next on its north half. The rays of the second scan through the south
  // half are supported by the first scan's hits there; with one scan's
  // support they would violate the pane. A pane gone from the world is hit
  // by no scan and stays a violation.
  const WorldBox pane{{30.0, 4.0, 0.0}, {30.05, 16.0, 3.5}};  // in tile (1,0)
  auto map_world = testing::two_tile_world();
  map_world.push_back(pane);
  auto with_half = [&](double y_min, double y_max) {
    auto world = testing::two_tile_world();
    world.push_back({{30.0, y_min, 0.0}, {30.05, y_max, 3.5}});
    return world;
  };
  const Eigen::Isometry3d T = testing::pose_xyz_yaw(18.0, 10.0, 1.5, 0.0);
  auto second_scan_violations = [&](const FreeSpaceSettings& settings, const std::vector<WorldBox>& first,
                                    const std::vector<WorldBox>& second) {
    auto checker = make_checker(settings);
    add_world(*checker, map_world);
    EXPECT_TRUE(checker->check(T.translation(), sweep_hits(first, T)).ok());
    auto counts = checker->check(T.translation(), sweep_hits(second, T));
    EXPECT_TRUE(counts.ok());
    const TileRayCounts* c = counts.ok() ? find(*counts, TileKey{1, 0}) : nullptr;
    EXPECT_NE(c, nullptr);
    return c ? std::make_pair(c->violating_rays, c->rays) : std::make_pair(0u, 0u);
  };
  FreeSpaceSettings one_scan;
  one_scan.support_scans = 1;
  const auto south_then_north = std::make_pair(with_half(4.0, 10.0), with_half(10.0, 16.0));
  const auto [alone, rays] = second_scan_violations(one_scan, south_then_north.first, south_then_north.second);
  const auto [window, rays_window] =
      second_scan_violations(FreeSpaceSettings{}, south_then_north.first, south_then_north.second);
  EXPECT_EQ(rays, rays_window);
  EXPECT_GT(alone, rays / 20) << alone << " of " << rays;
  EXPECT_LT(window, alone / 4 + 1) << window << " of " << rays << " (one scan's support: " << alone << ")";
  const auto [gone, rays_gone] =
      second_scan_violations(FreeSpaceSettings{}, testing::two_tile_world(), testing::two_tile_world());
  EXPECT_GT(gone, rays_gone / 10) << gone << " of " << rays_gone;
}

// Rays from a sensor at (2, 10, 1.02) to hits 30 m east, spread along y,
// that cross the plane x = 10 at height z_at_wall_m.
std::vector<Eigen::Vector3d> rays_crossing_x10_at(double z_at_wall_m) {
  std::vector<Eigen::Vector3d> hits;
  const double z_hit = 1.02 + (z_at_wall_m - 1.02) * (30.0 / 8.0);
  for (double y = 7.0; y <= 13.0; y += 0.1) hits.emplace_back(32.0, 10.0 + (y - 10.0) * (30.0 / 8.0), z_hit);
  return hits;
}

TEST(FreeSpaceChecker, RaysSkimmingOverAWallTopAreNotViolations) {
  // A 1.35 m wall (10 cm thick) the world still has: rays that pass 5 cm
  // over its top come within the point clearance of its rim, yet the wall
  // lies wholly below them. Without the rim test they were counted (the
  // false flags of intact tiles next to low walls on sim800/sim800c); rays
  // through the wall's face where the world no longer has it still are.
  const std::vector<WorldBox> map_world = {{{10.0, 2.0, 0.0}, {10.1, 18.0, 1.35}}};
  const Eigen::Vector3d sensor(2.0, 10.0, 1.02);
  FreeSpaceSettings no_rim;
  no_rim.edge_radius_m = 0.0;
  auto checker = make_checker(), old_rule = make_checker(no_rim);
  add_world(*checker, map_world);
  add_world(*old_rule, map_world);
  auto violating = [&](FreeSpaceChecker& c, double z_at_wall) {
    auto counts = c.check(sensor, rays_crossing_x10_at(z_at_wall));
    EXPECT_TRUE(counts.ok());
    const TileRayCounts* t = find(*counts, TileKey{0, 0});
    return t ? std::make_pair(t->violating_rays, t->rays) : std::make_pair(0u, 0u);
  };
  const auto [skim_old, skim_rays] = violating(*old_rule, 1.40);
  ASSERT_GT(skim_rays, 50u);
  EXPECT_GT(skim_old, skim_rays / 4) << "the clearance test alone counts the skimming rays";
  const auto [skim, rays] = violating(*checker, 1.40);
  EXPECT_LT(skim, rays / 20) << skim << " of " << rays << " rays skimming over the wall";
  // Through the face (the wall demolished, the map not updated): a violation.
  const auto [through, through_rays] = violating(*checker, 0.8);
  EXPECT_GT(through, through_rays * 3 / 4) << through << " of " << through_rays;
}

// A fence at x = 10 m in tile (0,0) surveyed from afar: points 0.35 m apart
// along y in [y0, y1] and up to top_m, fewer than five a 0.4 m voxel.
TileCloud sparsely_surveyed_fence(double y0, double y1, double top_m) {
  TileCloud cloud;
  cloud.key = TileKey{0, 0};
  for (double y = y0; y <= y1; y += 0.35) {
    for (double z = 0.0; z <= top_m; z += 0.35) {
      cloud.points.push_back(TilePoint{10.0f, static_cast<float>(y), static_cast<float>(z), 0.0f});
    }
  }
  return cloud;
}

TEST(FreeSpaceChecker, ASparselySampledFenceTopIsARimNotAViolation) {
  // A 1.4 m fence surveyed from afar: its points 0.35 m apart, so around a
  // ray skimming 5 cm over its top rail fewer than edge_min_points lie
  // within edge_radius_m and the clearance alone would count the ray. The
  // wider sphere sees the fence wholly below it. Rays through the face of a
  // fence the world no longer has stay violations either way.
  const TileCloud cloud = sparsely_surveyed_fence(2.0, 18.0, 1.401);
  FreeSpaceSettings narrow_only;
  narrow_only.edge_sparse_radius_m = 0.0;
  auto checker = make_checker(), old_rule = make_checker(narrow_only);
  ASSERT_TRUE(checker->add_tile(cloud).ok());
  ASSERT_TRUE(old_rule->add_tile(cloud).ok());
  const Eigen::Vector3d sensor(2.0, 10.0, 1.02);
  auto violating = [&](FreeSpaceChecker& c, double z_at_fence) {
    auto counts = c.check(sensor, rays_crossing_x10_at(z_at_fence));
    EXPECT_TRUE(counts.ok());
    const TileRayCounts* t = counts.ok() ? find(*counts, TileKey{0, 0}) : nullptr;
    return t ? std::make_pair(t->violating_rays, t->rays) : std::make_pair(0u, 0u);
  };
  const auto [skim_old, skim_rays] = violating(*old_rule, 1.45);
  ASSERT_GT(skim_rays, 50u);
  EXPECT_GT(skim_old, skim_rays / 10) << "the clearance alone counts rays over a sparse rim";
  const auto [skim, rays] = violating(*checker, 1.45);
  EXPECT_LT(skim, rays / 20 + 1) << skim << " of " << rays << " rays skimming over the fence";
  const auto [through_old, through_rays] = violating(*old_rule, 0.7);
  const auto [through, through_rays_new] = violating(*checker, 0.7);
  EXPECT_GT(through, through_rays / 10) << through << " of " << through_rays;
  EXPECT_EQ(through, through_old);
  EXPECT_EQ(through_rays, through_rays_new);
}

// A parked car surveyed from afar (tile (0,0)): a 2.4 x 1.6 m box, its
// cabin's top at 1.62 m and its faces sampled every 0.2 m, so most of its
// 0.4 m voxels hold fewer than five points (no voxel normal).
TileCloud sparsely_surveyed_car() {
  TileCloud cloud;
  cloud.key = TileKey{0, 0};
  auto add = [&](double x, double y, double z) {
    cloud.points.push_back(TilePoint{static_cast<float>(x), static_cast<float>(y), static_cast<float>(z), 0.0f});
  };
  for (double x = 10.0; x <= 12.401; x += 0.2) {
    for (double y = 9.2; y <= 10.801; y += 0.2) add(x, y, 1.62);  // the roof
    for (double z = 1.12; z <= 1.521; z += 0.2) {
      add(x, 9.2, z);  // the long sides
      add(x, 10.8, z);
    }
  }
  for (double y = 9.2; y <= 10.801; y += 0.2) {
    for (double z = 1.12; z <= 1.521; z += 0.2) {
      add(10.0, y, z);  // the ends
      add(12.4, y, z);
    }
  }
  return cloud;
}

TEST(FreeSpaceChecker, ABeamSkimmingOverACarRoofPassesBesideIt) {
  // The false flags of intact suburban and urban tiles (docs/results.md,
  // session 16): a ring at +1 degree from 25-40 m passes 2-4 cm over a
  // parked car's roof, along its length, within point_clearance_m of the
  // roof's points for metres. The roof spreads to both sides of the ray
  // along and across it, so the rim test's centroid stays near the ray,
  // but every point lies below it: the ray passes beside the surface.
  // Rays through the car's side, where the world no longer has the car,
  // stay violations.
  const TileCloud car = sparsely_surveyed_car();
  FreeSpaceSettings before;
  before.side_tolerance_m = 0.0;
  before.neighbourhood_incidence = false;
  auto checker = make_checker(), old_rule = make_checker(before);
  ASSERT_TRUE(checker->add_tile(car).ok());
  ASSERT_TRUE(old_rule->add_tile(car).ok());
  const Eigen::Vector3d sensor(-20.0, 10.0, 1.04);
  // Rays along +x toward a wall at x 25 (no hit near the car), fanned a
  // little across the roof, passing clearance_m over its near end (x 10)
  // and rising.
  auto rays_over_the_roof = [&](double z_at_car) {
    std::vector<Eigen::Vector3d> hits;
    const double slope = (z_at_car - sensor.z()) / 30.0;
    for (double y = 9.5; y <= 10.501; y += 0.05) {
      const double dy = (y - sensor.y()) / 30.0;
      hits.emplace_back(25.0, sensor.y() + dy * 45.0, sensor.z() + slope * 45.0);
    }
    return hits;
  };
  auto violating = [&](FreeSpaceChecker& c, const std::vector<Eigen::Vector3d>& hits) {
    auto counts = c.check(sensor, hits);
    EXPECT_TRUE(counts.ok());
    const TileRayCounts* t = counts.ok() ? find(*counts, TileKey{0, 0}) : nullptr;
    return t ? std::make_pair(t->violating_rays, t->rays) : std::make_pair(0u, 0u);
  };
  for (const double clearance_m : {0.02, 0.03, 0.04}) {
    const auto over = rays_over_the_roof(1.62 + clearance_m);
    const auto [skim_old, rays_old] = violating(*old_rule, over);
    ASSERT_GT(rays_old, 15u);
    EXPECT_GT(skim_old, rays_old / 3) << "the rim test alone counts rays " << clearance_m << " m over the roof";
    const auto [skim, rays] = violating(*checker, over);
    EXPECT_EQ(skim, 0u) << skim << " of " << rays << " rays " << clearance_m << " m over the roof";
  }
  // The broken twin: the car is gone, rays at its mid height cross its sides.
  const auto through = rays_over_the_roof(1.32);
  const auto [through_old, through_rays] = violating(*old_rule, through);
  const auto [through_new, through_rays_new] = violating(*checker, through);
  EXPECT_GT(through_new, through_rays * 3 / 4) << through_new << " of " << through_rays;
  EXPECT_EQ(through_new, through_old);
  EXPECT_EQ(through_rays_new, through_rays);
}

TEST(FreeSpaceChecker, ASparselySurveyedFenceMetAtAGrazingAngleIsNotSeenThrough) {
  // An industrial chain-link fence (lets 70 % of the beams through)
  // surveyed from afar: points 0.35 m apart, fewer than five a voxel, so
  // the voxels have no normal and the incidence test passed them by. Rays
  // crossing it at 9 degrees (|cos| 0.16 to its normal) were violations,
  // where a densely surveyed fence met the same way is not. Judged on the
  // plane of the points around the crossing they are grazing too; rays at
  // 45 degrees through a fence the world no longer has still count.
  const TileCloud cloud = sparsely_surveyed_fence(1.0, 19.0, 2.45);
  FreeSpaceSettings before;
  before.neighbourhood_incidence = false;
  auto checker = make_checker(), old_rule = make_checker(before);
  ASSERT_TRUE(checker->add_tile(cloud).ok());
  ASSERT_TRUE(old_rule->add_tile(cloud).ok());
  // Rays from 30 m before the fence plane x 10, crossing it at y 8-12
  // under angle_deg to it, rising a little, ending 3 m behind it.
  auto rays_at = [&](double angle_deg, std::uint32_t* violating, std::uint32_t* rays, FreeSpaceChecker& c) {
    const double a = angle_deg * 3.14159265358979323846 / 180.0;
    *violating = 0;
    *rays = 0;
    for (double z = 1.1; z <= 1.801; z += 0.025) {  // rising: no ground margin
      for (double y0 = 8.0; y0 <= 12.001; y0 += 0.5) {
        const Eigen::Vector2d along(std::sin(a), std::cos(a));  // x, y
        const Eigen::Vector3d sensor(10.0 - along.x() * 30.0, y0 - along.y() * 30.0, 1.05);
        const Eigen::Vector3d hit(10.0 + along.x() * 3.0, y0 + along.y() * 3.0, z);
        auto counts = c.check(sensor, {hit});
        ASSERT_TRUE(counts.ok());
        if (const TileRayCounts* t = find(*counts, TileKey{0, 0})) {
          *violating += t->violating_rays;
          *rays += t->rays;
        }
      }
    }
  };
  std::uint32_t v = 0, r = 0, v_old = 0, r_old = 0;
  rays_at(9.0, &v_old, &r_old, *old_rule);
  ASSERT_GT(r_old, 100u);
  EXPECT_GT(v_old, r_old / 2) << "without the neighbourhood's plane the grazing rays count";
  rays_at(9.0, &v, &r, *checker);
  EXPECT_LT(v, r / 20 + 1) << v << " of " << r << " rays at 9 degrees";
  rays_at(45.0, &v_old, &r_old, *old_rule);
  rays_at(45.0, &v, &r, *checker);
  // Points 0.35 m apart: a third of the rays pass within point_clearance_m of one.
  EXPECT_GT(v, r / 5) << v << " of " << r << " rays at 45 degrees through a fence that is gone";
  EXPECT_EQ(v, v_old);
}

TEST(FreeSpaceChecker, ASpuriousPointFloatingInFreeSpaceIsStillAViolation) {
  // Too few map points around the crossing for a rim: the clearance decides.
  TileCloud cloud;
  cloud.key = TileKey{0, 0};
  cloud.points.push_back(TilePoint{10.0f, 10.0f, 1.2f, 0.0f});
  auto checker = make_checker();
  ASSERT_TRUE(checker->add_tile(cloud).ok());
  const std::vector<Eigen::Vector3d> hits = {{32.0, 10.05, 1.02 + (1.2 - 1.02) * (30.0 / 8.0)}};
  auto counts = checker->check(Eigen::Vector3d(2.0, 10.0, 1.02), hits);
  ASSERT_TRUE(counts.ok());
  const TileRayCounts* t = find(*counts, TileKey{0, 0});
  ASSERT_NE(t, nullptr);
  EXPECT_EQ(t->violating_rays, 1u);
}

TEST(FreeSpaceChecker, MapSupportTellsNewStructureFromMappedSurfaces) {
  const auto world = testing::two_tile_world();
  auto checker = make_checker();
  add_world(*checker, world);
  std::vector<Eigen::Vector3d> points = {{10.0, 10.0, 0.0},   // on the floor
                                         {20.0, 19.1, 2.0},   // on the north wall
                                         {10.0, 10.0, 1.5},   // 1.5 m above the floor: nothing mapped there
                                         {90.0, 10.0, 0.0}};  // a tile without an octree
  std::vector<FreeSpaceChecker::PointSupport> out;
  checker->map_support(points, out);
  ASSERT_EQ(out.size(), points.size());
  EXPECT_EQ(out[0], FreeSpaceChecker::PointSupport::kSupported);
  EXPECT_EQ(out[1], FreeSpaceChecker::PointSupport::kSupported);
  EXPECT_EQ(out[2], FreeSpaceChecker::PointSupport::kUnsupported);
  EXPECT_EQ(out[3], FreeSpaceChecker::PointSupport::kNoTile);
}

TEST(FreeSpaceChecker, RaysThroughFoliageAreWhatFoliageDoesNotViolations) {
  // A hedge 1.2 m thick in tile (1,0), surveyed as a volume of returns; the
  // robot's beams return from random depths inside it or pass through to
  // the wall behind, crossing occupied map voxels on the way. With the
  // permeable-voxel rule off the same rays are violations: the test bites.
  // Support by the scan's own hits is off: here, 5 m from the hedge, the
  // returns inside it sit next to every voxel a ray crosses, but at range
  // a 16-beam lidar's rings are too far apart (0.7 m at 20 m) for that.
  const auto world = testing::two_tile_world();
  const std::vector<testing::FoliageBox> hedge{{{24.0, 6.0, 0.0}, {34.0, 7.2, 1.8}, 0.5}};
  std::vector<Eigen::Vector3d> map = testing::sample_world(world, 40.0, 7);
  const auto leaves = testing::sample_foliage(hedge, 1000.0, 8);
  map.insert(map.end(), leaves.begin(), leaves.end());
  const Eigen::Isometry3d T = testing::pose_xyz_yaw(29.0, 2.0, 1.2, 0.0);
  // The violations the hedge's voxels add, against the same scans checked
  // on the map without the hedge (whose own few come from elsewhere).
  enum Config { kPermeable = 0, kAllSolid, kNoHedge };
  std::uint32_t violating[3] = {0, 0, 0}, permeable[3] = {0, 0, 0};
  for (const Config config : {kPermeable, kAllSolid, kNoHedge}) {
    FreeSpaceSettings s;
    s.support_radius_voxels = 0;
    if (config == kAllSolid) s.volume_isotropy = 2.0;  // never: every voxel solid
    auto checker = make_checker(s);
    const auto& cloud_points = config == kNoHedge ? testing::sample_world(world, 40.0, 7) : map;
    for (const auto& [key, cloud] : testing::cut_tiles(cloud_points, kTile)) ASSERT_TRUE(checker->add_tile(cloud).ok());
    if (config == kPermeable) {
      EXPECT_GT(checker->permeable_voxels(TileKey{1, 0}), 200u);
    }
    for (unsigned scan = 0; scan < 5; ++scan) {
      std::vector<Eigen::Vector3d> hits;
      for (const Eigen::Vector3f& p : testing::simulate_sweep_with_foliage(world, hedge, T, 100 + scan)) {
        hits.push_back(T * p.cast<double>());
      }
      auto counts = checker->check(T.translation(), hits);
      ASSERT_TRUE(counts.ok());
      const TileRayCounts* c = find(*counts, TileKey{1, 0});
      ASSERT_NE(c, nullptr);
      violating[config] += c->violating_rays;
      permeable[config] += c->permeable_rays;
    }
  }
  std::printf("violating rays: permeable rule %u, all solid %u, no hedge %u; permeable rays %u\n",
              violating[kPermeable], violating[kAllSolid], violating[kNoHedge], permeable[kPermeable]);
  EXPECT_GT(permeable[kPermeable], 50u);
  // The hedge's own violations: most go. What remains is in the voxels at
  // its faces, holding slivers of foliage too flat or too few to call a
  // volume (about a third here); the scan's own hits support many of
  // those in a real run (support test, off here).
  EXPECT_GT(violating[kAllSolid], violating[kNoHedge] + 50);
  EXPECT_LT(violating[kPermeable] - violating[kNoHedge], (violating[kAllSolid] - violating[kNoHedge]) / 2);
}

TEST(FreeSpaceChecker, MapHorizonEndsWhereTheMapEnds) {
  // A floor cropped 30 m around (0, 0): the horizon is ~30 m in every
  // sector (plus a column's half diagonal), and 0 where no tile is.
  std::vector<WorldBox> floor{{{-60.0, -60.0, -0.2}, {60.0, 60.0, 0.0}}};
  std::vector<Eigen::Vector3d> map;
  for (const auto& p : testing::sample_world(floor, 2.0, 3)) {
    if (p.head<2>().norm() <= 30.0 && p.z() > -0.1) map.push_back(p);
  }
  auto checker = make_checker();
  for (const auto& [key, cloud] : testing::cut_tiles(map, kTile)) ASSERT_TRUE(checker->add_tile(cloud).ok());
  std::vector<float> horizon(72);
  checker->map_horizon(Eigen::Vector3d(0.0, 0.0, 1.5), horizon);
  for (float h : horizon) {
    EXPECT_GT(h, 27.0f);
    EXPECT_LT(h, 32.5f);
  }
  // Seen from 10 m east, the horizon west is ~40 m and east ~20 m.
  checker->map_horizon(Eigen::Vector3d(10.0, 0.0, 1.5), horizon);
  EXPECT_NEAR(horizon[0], 40.0f, 2.5f);   // sector at -pi: west
  EXPECT_NEAR(horizon[36], 20.0f, 2.5f);  // sector at 0: east
}

TEST(FreeSpaceChecker, SubsamplesRaysToTheBudget) {
  FreeSpaceSettings s;
  s.max_rays = 200;
  auto checker = make_checker(s);
  add_world(*checker, testing::two_tile_world());
  const Eigen::Isometry3d T = testing::pose_xyz_yaw(20.0, 9.0, 1.5, 0.0);
  const auto hits = sweep_hits(testing::two_tile_world(), T);
  ASSERT_GT(hits.size(), 2000u);
  auto counts = checker->check(T.translation(), hits);
  ASSERT_TRUE(counts.ok());
  std::uint32_t rays = 0;
  for (const auto& c : *counts) rays += c.rays;
  EXPECT_LE(rays, 2u * s.max_rays);  // a ray may cross two tiles
  EXPECT_GT(rays, s.max_rays / 2);
  checker->remove_tile(TileKey{0, 0});
  checker->remove_tile(TileKey{1, 0});
  auto none = checker->check(T.translation(), hits);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
}

// check() casts rays only to every ray_stride()-th hit, so only those hits'
// surface normals count (the mismatch monitor finds the best-fitting cell
// and its normal for those alone): normals elsewhere change nothing, normals
// there change the stop points.
TEST(FreeSpaceChecker, ReadsSurfaceNormalsOnlyAtTheRayStride) {
  FreeSpaceSettings s;
  s.max_rays = 200;
  auto checker = make_checker(s);
  auto map_world = testing::two_tile_world();
  map_world.push_back(WorldBox{{30.0, 4.0, 0.0}, {30.3, 16.0, 3.5}});  // demolished since the survey
  add_world(*checker, map_world);
  const Eigen::Isometry3d T = testing::pose_xyz_yaw(18.0, 10.0, 1.5, 0.0);
  const auto hits = sweep_hits(testing::two_tile_world(), T);
  ASSERT_GT(hits.size(), 2u * s.max_rays);
  const std::size_t stride = checker->ray_stride(hits.size());
  EXPECT_EQ(stride, (hits.size() + s.max_rays - 1) / s.max_rays);
  EXPECT_EQ(checker->ray_stride(0), 1u);
  EXPECT_EQ(checker->ray_stride(s.max_rays), 1u);
  EXPECT_EQ(checker->ray_stride(s.max_rays + 1), 2u);

  // Normals at right angles to each ray: grazing, so those rays stop max_stop_margin_m short.
  std::vector<Eigen::Vector3f> grazing(hits.size()), at_rays(hits.size(), Eigen::Vector3f::Zero()),
      elsewhere(hits.size(), Eigen::Vector3f::Zero());
  for (std::size_t i = 0; i < hits.size(); ++i) {
    const Eigen::Vector3d d = hits[i] - T.translation();
    grazing[i] = d.cross(Eigen::Vector3d::UnitZ()).normalized().cast<float>();
    (i % stride == 0 ? at_rays : elsewhere)[i] = grazing[i];
  }
  auto totals = [&](const std::vector<Eigen::Vector3f>* normals) {
    auto counts = checker->check(T.translation(), hits, normals);
    EXPECT_TRUE(counts.ok());
    std::vector<std::uint32_t> flat;
    for (const TileRayCounts& c : *counts) {
      flat.insert(flat.end(), {static_cast<std::uint32_t>(c.key.ix), static_cast<std::uint32_t>(c.key.iy), c.rays,
                               c.violating_rays, c.violated_voxels, c.supported_rays, c.permeable_rays});
    }
    return flat;
  };
  const auto none = totals(nullptr), all = totals(&grazing);
  ASSERT_NE(none, all);  // the normals matter here
  EXPECT_EQ(totals(&at_rays), all);
  EXPECT_EQ(totals(&elsewhere), none);
}

}  // namespace
}  // namespace fleetmap
