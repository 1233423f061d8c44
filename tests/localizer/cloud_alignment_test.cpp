#include "localizer/cloud_alignment.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <random>
#include <string>

#include "mapserver/pcd_stream_reader.hpp"
#include "tests/localizer/ndt_test_scenes.hpp"

namespace fleetmap {
namespace {

using testing::pose_xyz_yaw;
using testing::rotation_error_rad;
using testing::translation_error_m;

std::vector<Eigen::Vector3d> transformed(const std::vector<Eigen::Vector3d>& points, const Eigen::Isometry3d& T) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(points.size());
  for (const auto& p : points) out.push_back(T * p);
  return out;
}

std::unique_ptr<CloudAligner> make_aligner(const std::vector<Eigen::Vector3d>& target,
                                           const CloudAlignmentSettings& settings = {}) {
  auto aligner = CloudAligner::create(target, settings);
  EXPECT_TRUE(aligner.ok()) << aligner.status().to_string();
  return aligner.ok() ? std::move(*aligner) : nullptr;
}

std::vector<Eigen::Vector3d> load_pcd(const std::string& path) {
  std::vector<Eigen::Vector3d> out;
  auto reader = PcdStreamReader::open(path);
  if (!reader.ok()) return out;
  std::vector<SourcePoint> chunk(1 << 16);
  while (true) {
    auto n = (*reader)->read(chunk.data(), chunk.size());
    if (!n.ok() || *n == 0) break;
    for (std::size_t i = 0; i < *n; ++i) out.emplace_back(chunk[i].x, chunk[i].y, chunk[i].z);
  }
  return out;
}

// Two independent samples of one scene, the source seen from T_true, far
// from the origin (UTM-like coordinates): the result comes back in the
// clouds' own coordinates, from the edge of the basin.
TEST(CloudAligner, RecoversAKnownTransformAtLargeCoordinates) {
  const Eigen::Isometry3d far = pose_xyz_yaw(652'341.0, 5'772'118.0, 48.0, 0.0);
  const auto target = transformed(testing::three_planes_with_clutter(3), far);
  const Eigen::Isometry3d T_true = far * pose_xyz_yaw(1.0, -0.5, 0.3, 0.2);
  const auto source = transformed(testing::three_planes_with_clutter(4), T_true.inverse() * far);
  CloudAlignmentSettings settings;
  settings.leaf_m = 0.3;
  settings.sparse_points = 600;
  auto aligner = make_aligner(target, settings);
  ASSERT_TRUE(aligner);
  const double yaw = 15.0 * M_PI / 180.0;
  for (const Eigen::Vector4d& o : {Eigen::Vector4d(1.5, 1.5, 0.0, yaw), Eigen::Vector4d(-1.5, 1.5, 0.0, -yaw),
                                   Eigen::Vector4d(1.5, -1.5, 0.2, -yaw), Eigen::Vector4d(0.0, 0.0, 0.0, 0.0)}) {
    auto result = aligner->align(source, T_true * pose_xyz_yaw(o(0), o(1), o(2), o(3)));
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_TRUE(result->ndt.converged) << result->ndt.reason;
    EXPECT_LT(translation_error_m(result->T_target_source, T_true), 0.02) << "offset " << o.transpose();
    EXPECT_LT(rotation_error_rad(result->T_target_source, T_true), 0.2 * M_PI / 180.0);
    EXPECT_GT(result->sparse_points, 0u);
    EXPECT_LT(result->sparse_points, result->source_points_downsampled);
  }
}

// The sparse stages only change the way to the answer: with and without
// them the final (whole-source) minimum is the same to a millimetre, and the
// single-stage match needs at least as many whole-source iterations.
TEST(CloudAligner, SparseStagesEndAtTheWholeSourceMinimum) {
  const auto target = testing::three_planes_with_clutter(5);
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.4, 0.3, 0.1, -0.15);
  const auto source = transformed(testing::three_planes_with_clutter(6), T_true.inverse());
  CloudAlignmentSettings staged;
  staged.leaf_m = 0.2;
  staged.sparse_points = 500;
  CloudAlignmentSettings whole = staged;
  whole.sparse_points = 0;
  whole.matcher = NdtMatcherSettings{};  // the localizer's thresholds: every step below 1 mm
  auto a = make_aligner(target, staged);
  auto b = make_aligner(target, whole);
  ASSERT_TRUE(a && b);
  const Eigen::Isometry3d guess = T_true * pose_xyz_yaw(0.8, -0.6, 0.0, 0.1);
  auto ra = a->align(source, guess);
  auto rb = b->align(source, guess);
  ASSERT_TRUE(ra.ok() && rb.ok());
  ASSERT_TRUE(ra->ndt.converged && rb->ndt.converged);
  EXPECT_GT(ra->sparse_iterations, 0);
  EXPECT_EQ(rb->sparse_points, 0u);
  EXPECT_LT(translation_error_m(ra->T_target_source, rb->T_target_source), 1e-3);
  EXPECT_LT(rotation_error_rad(ra->T_target_source, rb->T_target_source), 1e-4);
  EXPECT_LE(ra->fine_iterations, rb->fine_iterations);
}

// The real room pair of PCL's NDT tutorial (tests/data/pcl_ndt_tutorial),
// at the benchmark's 0.1 m leaf: from the tutorial's guess and from the
// edges of the +-1.5 m / +-15 deg basin the answer is within 2 cm of PCL's
// tightly converged reference (docs/performance.md).
TEST(CloudAligner, RealRoomPairLandsOnTheReference) {
  const std::string dir = std::string(FLEETMAP_SHARED_DATA_DIR) + "/pcl_ndt_tutorial/";
  const auto target = load_pcd(dir + "room_scan1.pcd");
  const auto source = load_pcd(dir + "room_scan2.pcd");
  if (target.empty() || source.empty()) GTEST_SKIP() << "no room pair in " << dir;
  // PCL 1.13's NDT at epsilon 1e-6 (fleetmap_bench_ndt prints it).
  const Eigen::Isometry3d reference = pose_xyz_yaw(1.9727, 0.0610, 0.0307, 40.7742 * M_PI / 180.0);
  CloudAlignmentSettings settings;
  settings.leaf_m = 0.1;
  auto aligner = make_aligner(target, settings);
  ASSERT_TRUE(aligner);
  const double yaw = 15.0 * M_PI / 180.0;
  const Eigen::Isometry3d starts[] = {
      pose_xyz_yaw(1.79387, 0.720047, 0.0, 0.6931), reference * pose_xyz_yaw(1.5, 1.5, 0.0, yaw),
      reference * pose_xyz_yaw(-1.5, -1.5, 0.0, -yaw), reference * pose_xyz_yaw(1.5, -1.5, 0.0, yaw)};
  for (const auto& start : starts) {
    auto result = aligner->align(source, start);
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_TRUE(result->ndt.converged) << result->ndt.reason;
    EXPECT_GT(result->source_points_downsampled, 15'000u);
    // The reference's pitch and roll are not in pose_xyz_yaw: compare the
    // translation and the yaw.
    EXPECT_LT(translation_error_m(result->T_target_source, reference), 0.02);
    const Eigen::Matrix3d R = result->T_target_source.linear();
    EXPECT_NEAR(std::atan2(R(1, 0), R(0, 0)) * 180.0 / M_PI, 40.7742, 0.1);
  }
}

TEST(CloudAligner, BadInputIsAClearError) {
  const auto target = testing::three_planes_with_clutter(7);
  EXPECT_EQ(CloudAligner::create({}, {}).status().code(), StatusCode::kInvalidArgument);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(CloudAligner::create({Eigen::Vector3d(nan, 0, 0)}, {}).status().code(), StatusCode::kInvalidArgument);
  CloudAlignmentSettings small;
  small.max_points = 100;
  EXPECT_EQ(CloudAligner::create(target, small).status().code(), StatusCode::kInvalidArgument);
  CloudAlignmentSettings bad;
  bad.sparse_points = 3;  // fewer than the matcher's min_inliers
  EXPECT_EQ(CloudAligner::create(target, bad).status().code(), StatusCode::kInvalidArgument);
  bad = {};
  bad.coarse_factors = {1};
  EXPECT_EQ(CloudAligner::create(target, bad).status().code(), StatusCode::kInvalidArgument);
  bad = {};
  bad.matcher.newton_epsilon_scale = 0.5;
  EXPECT_EQ(CloudAligner::create(target, bad).status().code(), StatusCode::kInvalidArgument);

  auto aligner = make_aligner(target);
  ASSERT_TRUE(aligner);
  EXPECT_EQ(aligner->align({}, Eigen::Isometry3d::Identity()).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(aligner->align({Eigen::Vector3d(nan, nan, nan)}, Eigen::Isometry3d::Identity()).status().code(),
            StatusCode::kInvalidArgument);
  Eigen::Isometry3d not_finite = Eigen::Isometry3d::Identity();
  not_finite(0, 3) = nan;
  EXPECT_EQ(aligner->align(target, not_finite).status().code(), StatusCode::kInvalidArgument);
  // A source far from every cell is a result that did not converge, not an error.
  auto away = aligner->align(target, pose_xyz_yaw(500.0, 0.0, 0.0, 0.0));
  ASSERT_TRUE(away.ok()) << away.status();
  EXPECT_FALSE(away->ndt.converged);
}

}  // namespace
}  // namespace fleetmap
