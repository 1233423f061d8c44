// Accuracy of the repair pipeline against a known scene, the pins for the
// "1 m from the truth" investigation of issue 6:
//  - the accuracy metric itself: an exact copy scores 0; a perfect rebuild
//    sampled on a different grid than the reference is not charged for the
//    reference's sample spacing (the point-to-point metric was); a known
//    shift shows as that shift;
//  - the rebuild from known poses (pose source "trajectory"): sweeps cast
//    from a moving, turning robot with a lidar extrinsic, de-skewed and
//    fused, reproduce the scene within a centimetre; a rebuild from poses
//    off by 0.3 m is measured as such;
//  - the pose-source choice: a LOAM that loses track falls back to the
//    localizer's motion and says so.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <set>

#include "mapserver/tile_grid.hpp"
#include "mapserver/tile_source.hpp"
#include "repair/cloud_accuracy.hpp"
#include "repair/tile_rebuild.hpp"
#include "tests/repair/repair_test_scene.hpp"
#include "tests/repair/repair_test_tiles.hpp"

namespace fleetmap {
namespace {

using repair_test::SceneBox;

constexpr double kTile = 20.0;
constexpr double kSweepPeriod = 0.1;
constexpr double kAzimuthStepDeg = 1.5;  // coarse, to keep the fusion tests fast

std::vector<SceneBox> scene() { return repair_test::street_in_row0(); }

TileCloud tile_from(const std::vector<Eigen::Vector3d>& pts_map, TileKey key, const Eigen::Vector3d& shift) {
  return repair_test::tile_from(pts_map, key, Eigen::Isometry3d(Eigen::Translation3d(shift)), kTile);
}

TEST(CloudAccuracy, AnExactCopyScoresZero) {
  const TileGrid grid = TileGrid::create(kTile).value();
  const auto surface = repair_test::sample_surfaces(scene(), 0.1, {0.0, 0.0}, {60.0, 20.0});
  const TileCloud copy = tile_from(surface, {1, 0}, Eigen::Vector3d::Zero());
  auto a = measure_cloud_accuracy(copy, grid, surface);
  ASSERT_TRUE(a.ok()) << a.status().to_string();
  EXPECT_LT(a->mean_m, 1e-5);
  EXPECT_LT(a->mean_point_m, 1e-5);
  EXPECT_NEAR(a->completeness, 1.0, 1e-9);
  EXPECT_GT(a->planar_fraction, 0.8);
}

// The truth cloud is a 10 cm voxel survey: a perfect rebuild on another
// grid is a few centimetres from the nearest *sample*, and nothing from the
// surface. The point-to-point mean charges it for the spacing.
TEST(CloudAccuracy, DoesNotChargeAPerfectRebuildForTheReferenceSpacing) {
  const TileGrid grid = TileGrid::create(kTile).value();
  const auto reference = repair_test::sample_surfaces(scene(), 0.2, {0.0, 0.0}, {60.0, 20.0});
  const auto dense = repair_test::sample_surfaces(scene(), 0.07, {0.0, 0.0}, {60.0, 20.0});
  auto a = measure_cloud_accuracy(tile_from(dense, {1, 0}, Eigen::Vector3d::Zero()), grid, reference);
  ASSERT_TRUE(a.ok()) << a.status().to_string();
  EXPECT_GT(a->mean_point_m, 0.04);  // what the old metric reported
  EXPECT_LT(a->mean_m, 0.01);
}

TEST(CloudAccuracy, MeasuresAKnownShift) {
  const TileGrid grid = TileGrid::create(kTile).value();
  const auto surface = repair_test::sample_surfaces(scene(), 0.1, {0.0, 0.0}, {60.0, 20.0});
  auto a = measure_cloud_accuracy(tile_from(surface, {1, 0}, Eigen::Vector3d(0.0, 0.0, 0.15)), grid, surface);
  ASSERT_TRUE(a.ok()) << a.status().to_string();
  EXPECT_NEAR(a->mean_offset_m.z(), 0.15, 0.01);  // ground and box tops
  EXPECT_GT(a->mean_m, 0.05);
  auto b = measure_cloud_accuracy(tile_from(surface, {1, 0}, Eigen::Vector3d(0.0, 0.2, 0.0)), grid, surface);
  ASSERT_TRUE(b.ok());
  EXPECT_NEAR(b->mean_offset_m.y(), 0.2, 0.02);  // walls along the street
}

TEST(CloudAccuracy, RefusesBadInput) {
  const TileGrid grid = TileGrid::create(kTile).value();
  TileCloud empty;
  empty.key = {1, 0};
  EXPECT_EQ(measure_cloud_accuracy(empty, grid, {{1.0, 1.0, 1.0}}).status().code(), StatusCode::kInvalidArgument);
  CloudAccuracySettings bad;
  bad.surface_k = 1;
  TileCloud one = empty;
  one.points.push_back({1.0f, 1.0f, 0.0f, 0.0f});
  EXPECT_EQ(measure_cloud_accuracy(one, grid, {{21.0, 1.0, 0.0}}, bad).status().code(), StatusCode::kInvalidArgument);
}

// A drive along the street through tile (1, 0), turning gently, with the
// lidar mounted 0.25 m forward and 1.05 m up. Sweeps are cast point by point
// from the lidar's pose at each point's own time (as a spinning lidar sees
// the world), so a wrong de-skew or extrinsic shows in the rebuilt tile.
struct Drive {
  Eigen::Isometry3d T_base_lidar = Eigen::Isometry3d::Identity();
  std::vector<PoseEstimate> truth;  // T_map_base at 100 Hz
  std::vector<LidarScan> sweeps;
  RingModel rings;

  static Eigen::Isometry3d base_at(double t) {
    return repair_test::pose_xyz_yaw(14.0 + 2.0 * t, 10.0 + 0.4 * std::sin(0.5 * t), 0.0, 0.15 * std::sin(0.6 * t));
  }

  explicit Drive(double duration_s) {
    T_base_lidar.translation() = Eigen::Vector3d(0.25, 0.0, 1.05);
    std::vector<double> elevations;
    for (int r = 0; r < 16; ++r) elevations.push_back(-15.0 + 2.0 * r);
    rings = RingModel::create(elevations, kAzimuthStepDeg).value();
    for (double t = 0.0; t <= duration_s + 0.2; t += 0.01) {
      const Eigen::Isometry3d T = base_at(t);
      PoseEstimate e;
      e.stamp_s = t;
      e.position_m = T.translation();
      e.orientation = Eigen::Quaterniond(T.linear());
      e.std_x_m = e.std_y_m = 0.05;
      e.std_yaw_rad = 0.005;
      e.status = LocalizerStatus::kTracking;
      truth.push_back(e);
    }
    const auto world = scene();
    for (double t0 = 0.0; t0 + kSweepPeriod <= duration_s; t0 += kSweepPeriod) {
      LidarScan scan;
      scan.stamp_s = t0;
      for (double az = 0.0; az < 360.0; az += kAzimuthStepDeg) {
        const double dt = az / 360.0 * kSweepPeriod;
        const Eigen::Isometry3d T_world_lidar = base_at(t0 + dt) * T_base_lidar;
        const Eigen::Vector3d o = T_world_lidar.translation();
        for (int ring = 0; ring < 16; ++ring) {
          const double el = elevations[static_cast<std::size_t>(ring)] * M_PI / 180.0, a = az * M_PI / 180.0;
          const Eigen::Vector3d d_l(std::cos(el) * std::cos(a), std::cos(el) * std::sin(a), std::sin(el));
          double best = 40.0;
          for (const SceneBox& b : world)
            best = std::min(best, repair_test::ray_box(o, T_world_lidar.linear() * d_l, b));
          if (best >= 40.0) continue;
          LidarPoint p;
          p.x_m = static_cast<float>(d_l.x() * best);
          p.y_m = static_cast<float>(d_l.y() * best);
          p.z_m = static_cast<float>(d_l.z() * best);
          p.ring = static_cast<std::uint16_t>(ring);
          p.time_offset_s = static_cast<float>(dt);
          scan.points.push_back(p);
        }
      }
      sweeps.push_back(std::move(scan));
    }
  }

  RepairSweepSource source() const {
    RepairSweepSource s;
    for (const LidarScan& sc : sweeps) s.stamps_s.push_back(sc.stamp_s);
    s.read = [this](std::size_t i, LidarScan& out) {
      if (i >= sweeps.size()) return OutOfRange("no sweep");
      out = sweeps[i];
      return Status::Ok();
    };
    s.sweep_period_s = kSweepPeriod;
    s.T_base_lidar = T_base_lidar;
    s.ring_model = rings;
    return s;
  }

  RepairStretch stretch() const {
    RepairStretch st;
    st.first_scan = st.view_first_scan = 0;
    st.last_scan = st.view_last_scan = sweeps.size() - 1;
    st.tiles_seen = {{1, 0}};
    return st;
  }
};

struct RebuildFixture {
  TileGrid grid = TileGrid::create(kTile).value();
  repair_test::MemoryTileSource map{kTile};
  std::vector<Eigen::Vector3d> surface;
  const TileKey broken{1, 0};
  RebuildFixture() {
    surface = repair_test::sample_surfaces(scene(), 0.05, {0.0, 0.0}, {60.0, 20.0});
    for (int ix : {0, 2}) map.put(tile_from(surface, {ix, 0}, Eigen::Vector3d::Zero()));
    map.put(tile_from(surface, broken, Eigen::Vector3d(0.7, -0.4, 0.3)));  // the corrupt head being replaced
  }
};

// The replaced head's heights do not bound the rebuild: a tile whose map
// lost everything above the ground (removed points) is rebuilt with its
// walls and pillars, which rise metres above what the head held.
TEST(TileRebuild, RebuildsAboveTheHeightsTheReplacedTileHeld) {
  RebuildFixture f;
  TileCloud ground_only = tile_from(f.surface, f.broken, Eigen::Vector3d::Zero());
  ground_only.points.erase(std::remove_if(ground_only.points.begin(), ground_only.points.end(),
                                          [](const TilePoint& p) { return p.z_m > 0.2f; }),
                           ground_only.points.end());
  f.map.put(ground_only);
  const Drive drive(6.0);
  TileRebuildSettings settings;
  settings.pose_source = RepairPoseSource::kTrajectory;
  settings.fuse_every = 3;
  auto r = rebuild_tiles(drive.source(), drive.truth, f.map, f.grid, drive.stretch(), {f.broken}, {f.broken}, settings);
  ASSERT_TRUE(r.ok()) << r.status().to_string();
  std::size_t high = 0;
  for (const TilePoint& p : r->clouds.at(f.broken).points) high += p.z_m > 2.0f ? 1 : 0;
  EXPECT_GT(high, 500u) << "the rebuild was clipped to the old tile's heights";
}

TEST(TileRebuild, FusingSweepsAtKnownPosesReproducesTheSceneWithinACentimetre) {
  RebuildFixture f;
  const Drive drive(6.0);
  TileRebuildSettings settings;
  settings.pose_source = RepairPoseSource::kTrajectory;
  settings.fuse_every = 3;
  auto r = rebuild_tiles(drive.source(), drive.truth, f.map, f.grid, drive.stretch(), {f.broken}, {f.broken}, settings);
  ASSERT_TRUE(r.ok()) << r.status().to_string();
  EXPECT_EQ(r->stats.pose_source, "trajectory");
  const TileCloud& cloud = r->clouds.at(f.broken);
  ASSERT_GT(cloud.points.size(), 5000u);
  auto a = measure_cloud_accuracy(cloud, f.grid, f.surface);
  ASSERT_TRUE(a.ok()) << a.status().to_string();
  EXPECT_LT(a->mean_m, 0.01) << "point mean " << a->mean_point_m;
  EXPECT_LT(a->median_m, 0.005);
  EXPECT_LT(a->mean_offset_m.cwiseAbs().maxCoeff(), 0.005);
  EXPECT_GT(a->completeness, 0.1);  // a 6 s drive sees part of the tile
  // The rebuilt version was seen from the fused sweeps: it carries where
  // they were (relative to the tile origin) and how far they reached.
  ASSERT_EQ(cloud.viewpoints.size(), r->stats.fused_sweeps);
  const Eigen::Vector3d origin = f.grid.origin(f.broken);
  for (const TileViewpoint& v : cloud.viewpoints) {
    const Eigen::Vector3d at = origin + Eigen::Vector3d(v.x_m, v.y_m, v.z_m);
    double nearest = 1e9;
    for (const PoseEstimate& e : drive.truth) {
      const Eigen::Isometry3d T = Eigen::Translation3d(e.position_m) * e.orientation * drive.T_base_lidar;
      nearest = std::min(nearest, (T.translation() - at).norm());
    }
    EXPECT_LT(nearest, 0.05);
    EXPECT_EQ(v.max_range_m, static_cast<float>(settings.fusion.max_range_m));
  }

  // The same sweeps placed 0.3 m off: the measure sees it.
  std::vector<PoseEstimate> shifted = drive.truth;
  for (PoseEstimate& e : shifted) e.position_m.y() += 0.3;
  auto off = rebuild_tiles(drive.source(), shifted, f.map, f.grid, drive.stretch(), {f.broken}, {f.broken}, settings);
  ASSERT_TRUE(off.ok()) << off.status().to_string();
  auto b = measure_cloud_accuracy(off->clouds.at(f.broken), f.grid, f.surface);
  ASSERT_TRUE(b.ok());
  EXPECT_GT(b->mean_m, 0.1);
  EXPECT_NEAR(b->mean_offset_m.y(), 0.3, 0.05);
}

TEST(TileRebuild, WhatTheRecordingNeverSawStaysAsTheOldTileHadIt) {
  // A tile whose head is right (flagged by mistake, or changed in one
  // corner): a 6 s drive sees part of it. The rebuilt tile keeps the old
  // points where no ray went (behind the facades, above the rings); keeping
  // nothing of the old tile leaves most of it empty. Where rays went but
  // found little (far ground between the rings) the recording's sparse
  // points replace the old ones. The corrupt
  // head of the fixture (0.8 m off where the drive saw it) keeps nothing
  // (FusingSweepsAtKnownPoses... above stays within a centimetre).
  RebuildFixture f;
  TileCloud right = tile_from(f.surface, f.broken, Eigen::Vector3d::Zero());
  right.viewpoints = {{10.0f, -5.0f, 1.8f, 70.0f}};  // where its survey saw it from
  f.map.put(right);
  const Drive drive(6.0);
  double completeness[2] = {0.0, 0.0};
  for (const bool keep : {true, false}) {
    TileRebuildSettings settings;
    settings.pose_source = RepairPoseSource::kTrajectory;
    settings.fuse_every = 3;
    if (!keep) settings.keep_unobserved_cell_m = 0.0;
    auto r =
        rebuild_tiles(drive.source(), drive.truth, f.map, f.grid, drive.stretch(), {f.broken}, {f.broken}, settings);
    ASSERT_TRUE(r.ok()) << r.status().to_string();
    auto a = measure_cloud_accuracy(r->clouds.at(f.broken), f.grid, f.surface);
    ASSERT_TRUE(a.ok()) << a.status().to_string();
    EXPECT_LT(a->mean_m, 0.01);
    completeness[keep] = a->completeness;
    // What the tile keeps of the old version keeps the old viewpoints too.
    const std::vector<TileViewpoint>& seen_from = r->clouds.at(f.broken).viewpoints;
    ASSERT_FALSE(seen_from.empty());
    if (keep) {
      EXPECT_GT(r->stats.kept_unobserved_points, 1000u);
      EXPECT_EQ(seen_from.size(), r->stats.fused_sweeps + 1);
      EXPECT_EQ(seen_from.front().max_range_m, 70.0f);
    } else {
      EXPECT_EQ(r->stats.kept_unobserved_points, 0u);
      EXPECT_EQ(seen_from.size(), r->stats.fused_sweeps);
    }
  }
  EXPECT_GT(completeness[1], completeness[0] + 0.3) << completeness[1] << " vs " << completeness[0];
}

// The fallback chain (no LOAM): the localizer's motion de-skews the sweeps,
// NDT on the valid neighbours anchors them, the graph keeps them in place.
TEST(TileRebuild, LocalizerPosesWithoutLoamStillDeskewAndAnchor) {
  RebuildFixture f;
  const Drive drive(6.0);
  TileRebuildSettings settings;
  settings.pose_source = RepairPoseSource::kLocalizer;
  settings.fuse_every = 3;
  auto r = rebuild_tiles(drive.source(), drive.truth, f.map, f.grid, drive.stretch(), {f.broken}, {f.broken}, settings);
  ASSERT_TRUE(r.ok()) << r.status().to_string();
  EXPECT_EQ(r->stats.pose_source, "localizer");
  EXPECT_EQ(r->stats.loam_sweeps, 0u);
  EXPECT_GT(r->stats.anchors, 0u);
  auto a = measure_cloud_accuracy(r->clouds.at(f.broken), f.grid, f.surface);
  ASSERT_TRUE(a.ok()) << a.status().to_string();
  EXPECT_LT(a->mean_m, 0.02);
}

// "auto" with a LOAM that cannot run: the localizer's chain, and the
// report says why.
TEST(TileRebuild, AutoFallsBackToTheLocalizerWhenLoamIsUnavailable) {
  RebuildFixture f;
  const Drive drive(3.0);
  TileRebuildSettings settings;
  settings.pose_source = RepairPoseSource::kAuto;
  settings.fuse_every = 3;
  settings.loam.min_correspondences = 0;  // LoamOdometry::create refuses it
  auto r = rebuild_tiles(drive.source(), drive.truth, f.map, f.grid, drive.stretch(), {f.broken}, {f.broken}, settings);
  ASSERT_TRUE(r.ok()) << r.status().to_string();
  EXPECT_EQ(r->stats.pose_source, "localizer");
  EXPECT_NE(r->stats.pose_source_note.find("LOAM unavailable"), std::string::npos) << r->stats.pose_source_note;
  // Asked for LOAM explicitly, the same settings are an error.
  settings.pose_source = RepairPoseSource::kLoam;
  EXPECT_EQ(rebuild_tiles(drive.source(), drive.truth, f.map, f.grid, drive.stretch(), {f.broken}, {f.broken}, settings)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
}

TEST(TileRebuild, ParsesPoseSources) {
  EXPECT_EQ(parse_repair_pose_source("auto").value(), RepairPoseSource::kAuto);
  EXPECT_EQ(parse_repair_pose_source("loam").value(), RepairPoseSource::kLoam);
  EXPECT_EQ(parse_repair_pose_source("localizer").value(), RepairPoseSource::kLocalizer);
  EXPECT_EQ(parse_repair_pose_source("trajectory").value(), RepairPoseSource::kTrajectory);
  EXPECT_EQ(parse_repair_pose_source("gps").status().code(), StatusCode::kInvalidArgument);
  TileRebuildSettings bad;
  bad.loam_max_untrusted_fraction = 1.5;
  EXPECT_EQ(bad.validate().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
