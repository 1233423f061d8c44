#include "localizer/relocalizer.hpp"

#include <gtest/gtest.h>

#include "localizer/voxel_downsample.hpp"
#include "tests/localizer/ndt_test_scenes.hpp"

namespace fleetmap {
namespace {

using testing::pose_xyz_yaw;

TEST(Relocalizer, FindsThePoseFromARoughGuessOffInPositionAndYaw) {
  const auto world = testing::three_planes_with_clutter(3);
  NdtVoxelSettings vs;
  vs.resolution_m = 1.0;
  auto target = NdtTarget::from_points(world, vs, Eigen::Vector3d::Zero());
  ASSERT_TRUE(target.ok());
  NdtMatcherSettings ms;
  ms.num_threads = 2;
  auto matcher = NdtMatcher::create(ms);
  ASSERT_TRUE(matcher.ok());
  const Eigen::Isometry3d T_base_sensor = pose_xyz_yaw(0.3, 0.0, 1.2, 0.0);
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.5, -1.0, 0.0, 0.4);
  auto scan = voxel_downsample(testing::to_sensor_frame(world, T_true * T_base_sensor), 0.5);
  ASSERT_TRUE(scan.ok());
  // Off by 1.8 m and 25°: outside a single match's basin on this scene.
  const Eigen::Isometry3d rough = pose_xyz_yaw(1.8, -2.3, 0.0, 0.4 + 25.0 * M_PI / 180.0);
  RelocalizationSettings rs;
  auto r = relocalize(**matcher, **target, *scan, T_base_sensor, rough, rs);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_TRUE(r->success);
  EXPECT_GT(r->candidates, 10);
  EXPECT_LT(testing::translation_error_m(r->T_map_base, T_true), 0.05);
  EXPECT_LT(testing::rotation_error_rad(r->T_map_base, T_true), 0.01);
  EXPECT_GT(r->match.score, r->runner_up_score);
}

TEST(Relocalizer, FailsCleanlyOnAnEmptyTargetAndRejectsBadInput) {
  auto target = NdtTarget::from_points({}, NdtVoxelSettings{}, Eigen::Vector3d::Zero());
  ASSERT_TRUE(target.ok());
  auto matcher = NdtMatcher::create(NdtMatcherSettings{});
  ASSERT_TRUE(matcher.ok());
  std::vector<Eigen::Vector3f> scan = {Eigen::Vector3f(1, 2, 3)};
  auto r = relocalize(**matcher, **target, scan, Eigen::Isometry3d::Identity(), Eigen::Isometry3d::Identity(), {});
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->success);
  RelocalizationSettings bad;
  bad.position_step_m = 0.0;
  EXPECT_EQ(relocalize(**matcher, **target, scan, Eigen::Isometry3d::Identity(), Eigen::Isometry3d::Identity(), bad)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
