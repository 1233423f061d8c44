// RingModel: derived from ring-labelled scans, assigning rings by elevation.
#include "repair/ring_model.hpp"

#include <gtest/gtest.h>

#include "tests/repair/synthetic_lidar_scene.hpp"

namespace fleetmap {
namespace {

LidarScan street_scan() {
  const Eigen::Isometry3d T = Eigen::Translation3d(0.0, 0.0, 1.8) * Eigen::Isometry3d::Identity();
  return testing::simulate_sweep(testing::make_street_scene(), testing::SpinningLidar::uniform16(),
                                 [&](double) { return T; }, 0.0, 1u);
}

TEST(RingModelTest, DerivesElevationsAndResolutionFromALabelledScan) {
  auto model = RingModel::derive_from_scan(street_scan());
  ASSERT_TRUE(model.ok()) << model.status();
  ASSERT_EQ(model->ring_count(), 16);
  for (int r = 0; r < 16; ++r) EXPECT_NEAR(model->elevation_deg(r), -15.0 + 2.0 * r, 0.01);
  EXPECT_NEAR(model->azimuth_resolution_deg(), 0.2, 0.001);
  EXPECT_EQ(model->column_count(), 1800);
}

TEST(RingModelTest, AssignsRingsFromElevation) {
  const LidarScan labelled = street_scan();
  LidarScan unlabelled = labelled;
  for (auto& p : unlabelled.points) p.ring = 0;
  auto model = RingModel::uniform(16, -15.0, 15.0, 0.2);
  ASSERT_TRUE(model.ok());
  EXPECT_EQ(model->assign_rings(unlabelled), 0u);
  ASSERT_EQ(unlabelled.points.size(), labelled.points.size());
  for (std::size_t i = 0; i < labelled.points.size(); ++i) EXPECT_EQ(unlabelled.points[i].ring, labelled.points[i].ring);

  // Outside the fan (beyond half a ring gap) or at the origin: no ring.
  EXPECT_FALSE(model->ring_of(Eigen::Vector3f(10.0f, 0.0f, 10.0f)).has_value());
  EXPECT_FALSE(model->ring_of(Eigen::Vector3f::Zero()).has_value());
  EXPECT_EQ(model->ring_of(Eigen::Vector3f(10.0f, 0.0f, 0.1f)), std::optional<std::uint16_t>(8));   // +0.6 deg: ring 8 (+1)
  EXPECT_EQ(model->ring_of(Eigen::Vector3f(10.0f, 0.0f, -0.1f)), std::optional<std::uint16_t>(7));  // -0.6 deg: ring 7 (-1)
  LidarScan with_outlier;
  with_outlier.points.resize(2);
  with_outlier.points[0].x_m = 10.0f;
  with_outlier.points[0].z_m = -1.0f;
  with_outlier.points[1].x_m = 1.0f;
  with_outlier.points[1].z_m = 5.0f;
  EXPECT_EQ(model->assign_rings(with_outlier), 1u);
  EXPECT_EQ(with_outlier.points.size(), 1u);
}

TEST(RingModelTest, RefusesBadDescriptions) {
  EXPECT_FALSE(RingModel::create({}, 0.2).ok());
  EXPECT_FALSE(RingModel::create({1.0, 0.0}, 0.2).ok());  // not ascending
  EXPECT_FALSE(RingModel::create({-95.0, 0.0}, 0.2).ok());
  EXPECT_FALSE(RingModel::create({0.0, 1.0}, 0.0).ok());
  EXPECT_FALSE(RingModel::uniform(0, -15.0, 15.0, 0.2).ok());
  LidarScan gap;  // ring 1 has no points: the ids are not beam order
  gap.points.resize(2);
  gap.points[0].x_m = 5.0f;
  gap.points[1].x_m = 5.0f;
  gap.points[1].ring = 2;
  EXPECT_EQ(RingModel::derive_from_scan(gap).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(RingModel::derive_from_scan(LidarScan{}).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
