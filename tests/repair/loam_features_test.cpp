// Feature extraction on ray-cast scans: a box room (its vertical corners are
// the only edges, its walls the planes), occlusion and bad input.
#include "repair/loam_features.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "tests/repair/synthetic_lidar_scene.hpp"

namespace fleetmap {
namespace {

Eigen::Isometry3d lidar_at(double x, double y, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, 1.8);
  return T;
}

LoamFeatureExtractor make_extractor(LoamFeatureConfig config = {}) {
  auto extractor = LoamFeatureExtractor::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), config);
  EXPECT_TRUE(extractor.ok()) << extractor.status();
  return std::move(extractor).value();
}

// Horizontal distance of a world point to the nearest vertical corner of the room.
double distance_to_corner(const Eigen::Vector3d& p, const testing::Room& room) {
  double best = 1e9;
  for (double cx : {room.min_m.x(), room.max_m.x()}) {
    for (double cy : {room.min_m.y(), room.max_m.y()}) best = std::min(best, std::hypot(p.x() - cx, p.y() - cy));
  }
  return best;
}

// Distance of a world point to the nearest edge of the room: a vertical
// corner, or the line where a wall meets the floor (the lowest beams cross
// from floor to wall there: a real, concave edge).
double distance_to_room_edge(const Eigen::Vector3d& p, const testing::Room& room) {
  double best = distance_to_corner(p, room);
  const double to_wall = std::min({std::abs(p.x() - room.min_m.x()), std::abs(p.x() - room.max_m.x()),
                                   std::abs(p.y() - room.min_m.y()), std::abs(p.y() - room.max_m.y())});
  return std::min(best, std::hypot(to_wall, p.z() - room.min_m.z()));
}

TEST(LoamFeaturesTest, BoxRoomCornersAreEdgesWallsArePlanes) {
  testing::Scene scene;
  scene.ground = false;  // the room has its own floor; the ceiling is above the top beam
  scene.room = testing::Room{Eigen::Vector3d(-5.0, -4.0, 0.0), Eigen::Vector3d(5.0, 4.0, 4.5)};
  const Eigen::Isometry3d T_world_lidar = lidar_at(0.7, 0.3, 0.3);
  const LidarScan scan = testing::simulate_sweep(scene, testing::SpinningLidar::uniform16(),
                                                 [&](double) { return T_world_lidar; }, 0.0, 42u);
  LoamFeatureConfig config;
  config.range_noise_m = 0.01;  // the simulated sensor's
  LoamFeatureExtractor extractor = make_extractor(config);
  LoamFeatures features;
  ASSERT_TRUE(extractor.extract(scan, features).ok());

  ASSERT_GE(features.sharp.size(), 4u * 8u);  // four corners, seen by most rings
  // Range noise makes a few wall points look curved (the noise-aware
  // threshold sits at 4 sigma): nearly all edges, and all the strongest,
  // lie on the room's edges.
  auto fraction_on_edges = [&](const std::vector<FeaturePoint>& set) {
    int on = 0;
    for (const FeaturePoint& f : set) on += distance_to_room_edge(T_world_lidar * f.p_m.cast<double>(), *scene.room) < 0.3 ? 1 : 0;
    return static_cast<double>(on) / static_cast<double>(set.size());
  };
  EXPECT_GE(fraction_on_edges(features.sharp), 0.95);
  EXPECT_GE(fraction_on_edges(features.less_sharp), 0.85);
  // Each of the four corners is found.
  for (double cx : {scene.room->min_m.x(), scene.room->max_m.x()}) {
    for (double cy : {scene.room->min_m.y(), scene.room->max_m.y()}) {
      int near = 0;
      for (const FeaturePoint& f : features.sharp) {
        const Eigen::Vector3d w = T_world_lidar * f.p_m.cast<double>();
        if (std::hypot(w.x() - cx, w.y() - cy) < 0.15) ++near;
      }
      EXPECT_GE(near, 6) << "corner (" << cx << ", " << cy << ")";
    }
  }
  ASSERT_GE(features.flat.size(), 16u * 6u * 2u);
  for (const FeaturePoint& f : features.flat) {
    const Eigen::Vector3d w = T_world_lidar * f.p_m.cast<double>();
    EXPECT_GT(distance_to_corner(w, *scene.room), 0.1) << "planar point at a corner: " << w.transpose();
  }
  EXPECT_GE(features.less_flat.size(), features.flat.size());
  // At most the configured count per sector.
  EXPECT_LE(features.sharp.size(), 16u * 6u * 2u);
  EXPECT_LE(features.flat.size(), 16u * 6u * 4u);
}

// A pole in front of a wall: the wall points next to the pole's silhouette
// have a high curvature (their neighbours jump onto the pole) but are the
// occluded side of a depth jump and must not become edges.
TEST(LoamFeaturesTest, RejectsOccludedSideOfDepthJumps) {
  testing::Scene scene;
  scene.ground = false;
  scene.boxes = {{12.0, 0.0, 0.5, 30.0, 10.0, 0.0}};  // a wall across x = 11.5
  scene.poles = {{5.0, 0.0, 0.3, 10.0}, {5.0, 2.5, 0.3, 10.0}, {5.0, -2.5, 0.3, 10.0}};
  const Eigen::Isometry3d T = lidar_at(0.0, 0.0, 0.0);
  const LidarScan scan =
      testing::simulate_sweep(scene, testing::SpinningLidar::uniform16(), [&](double) { return T; }, 0.0, 5u);

  auto wall_edges = [&](const LoamFeatureConfig& config) {
    LoamFeatureExtractor extractor = make_extractor(config);
    LoamFeatures features;
    EXPECT_TRUE(extractor.extract(scan, features).ok());
    int on_wall = 0, on_poles = 0;
    for (const FeaturePoint& f : features.less_sharp) {
      // The wall's own far corners (|y| = 30 m) are real edges.
      if (f.p_m.x() > 11.0f && std::abs(f.p_m.y()) < 20.0f) ++on_wall;
      if (f.p_m.x() < 6.0f) ++on_poles;
    }
    return std::make_pair(on_wall, on_poles);
  };
  const auto [wall, poles] = wall_edges(LoamFeatureConfig{});
  EXPECT_EQ(wall, 0);
  EXPECT_GT(poles, 16);  // the poles' own silhouettes are real edges

  LoamFeatureConfig no_rejection;
  no_rejection.occlusion_relative_depth_jump = 1e6;
  const auto [wall_unfiltered, poles_unfiltered] = wall_edges(no_rejection);
  EXPECT_GE(wall_unfiltered, 5) << "the scene must produce occluded false edges for this test to mean anything";
  (void)poles_unfiltered;
}

// A wall nearly parallel to the beams: beyond the maximum incidence its
// points are not eligible features.
TEST(LoamFeaturesTest, RejectsSurfacesParallelToTheBeam) {
  testing::Scene scene;
  scene.ground = false;
  scene.boxes = {{40.0, 2.5, 40.0, 0.5, 10.0, 0.0}};  // face at y = 2, along x
  const Eigen::Isometry3d T = lidar_at(0.0, 0.0, 0.0);
  const LidarScan scan =
      testing::simulate_sweep(scene, testing::SpinningLidar::uniform16(), [&](double) { return T; }, 0.0, 9u);
  LoamFeatureExtractor extractor = make_extractor();
  LoamFeatures features;
  ASSERT_TRUE(extractor.extract(scan, features).ok());
  ASSERT_FALSE(features.less_flat.empty());
  // Incidence from the wall normal (y): 80 deg at x = 2 / tan(10 deg) = 11.3 m.
  const double limit_x = 2.0 / std::tan(10.0 * testing::kDeg);
  for (const auto* set : {&features.less_flat, &features.less_sharp}) {
    for (const FeaturePoint& f : *set) {
      EXPECT_LT(std::abs(f.p_m.x()), limit_x * 1.15) << f.p_m.transpose();
    }
  }
}

TEST(LoamFeaturesTest, RefusesBadConfigAndMismatchedRings) {
  LoamFeatureConfig bad;
  bad.plane_curvature_threshold = 2.0;  // above the edge threshold
  EXPECT_EQ(LoamFeatureExtractor::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), bad).status().code(),
            StatusCode::kInvalidArgument);

  LoamFeatureExtractor extractor = make_extractor();
  LidarScan scan;
  LidarPoint p;
  p.x_m = 3.0f;
  p.ring = 40;
  scan.points.push_back(p);
  LoamFeatures features;
  EXPECT_EQ(extractor.extract(scan, features).code(), StatusCode::kInvalidArgument);

  // Tiny and non-finite scans are fine: no features, no crash.
  scan.points.clear();
  EXPECT_TRUE(extractor.extract(scan, features).ok());
  EXPECT_TRUE(features.sharp.empty() && features.less_flat.empty());
  p.ring = 3;
  p.x_m = std::nanf("");
  for (int i = 0; i < 5; ++i) scan.points.push_back(p);
  EXPECT_TRUE(extractor.extract(scan, features).ok());
  EXPECT_TRUE(features.flat.empty());
}

}  // namespace
}  // namespace fleetmap
