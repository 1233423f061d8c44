// Feature extraction and odometry must not allocate per scan once warm:
// global operator new is counted around the second pass over the same scans.
#include <atomic>
#include <cstdlib>
#include <new>

#include <gtest/gtest.h>

#include "repair/loam_features.hpp"
#include "repair/loam_motion_prior.hpp"
#include "tests/repair/synthetic_lidar_scene.hpp"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace fleetmap {
namespace {

TEST(LoamAllocationTest, FeatureExtractionIsAllocationFreeWhenWarm) {
  const testing::Scene scene = testing::make_street_scene();
  const testing::PlanarTrajectory trajectory(1.5, 0.3, 3.0, 1.0);
  std::vector<LidarScan> scans;
  for (int k = 0; k < 3; ++k) {
    scans.push_back(testing::simulate_sweep(
        scene, testing::SpinningLidar::uniform16(), [&](double t) { return trajectory.T_world_lidar(t); }, 0.1 * k,
        static_cast<std::uint32_t>(k)));
  }
  auto extractor = LoamFeatureExtractor::create(*RingModel::uniform(16, -15.0, 15.0, 0.2), LoamFeatureConfig{});
  ASSERT_TRUE(extractor.ok());
  LoamFeatures features;
  for (const auto& scan : scans) ASSERT_TRUE(extractor->extract(scan, features).ok());  // warm-up
  g_allocations = 0;
  g_counting = true;
  for (const auto& scan : scans) ASSERT_TRUE(extractor->extract(scan, features).ok());
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
}

// The IMU motion prior runs once per sweep inside the odometry: its
// propagation and update must not allocate either.
TEST(LoamAllocationTest, MotionPriorFilterIsAllocationFree) {
  LoamMotionPriorConfig config;
  config.enabled = true;
  LoamMotionFilter filter(config, Eigen::Isometry3d::Identity());
  filter.reset(0.0, Eigen::Vector3d::Zero());
  std::vector<ImuSample> imu(11);
  for (std::size_t i = 0; i < imu.size(); ++i) {
    imu[i].stamp_s = 0.01 * static_cast<double>(i);
    imu[i].linear_acceleration_mps2 = Eigen::Vector3d(0.1, 0.0, 9.80665);
  }
  const Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d g(0.0, 0.0, -9.80665);
  g_allocations = 0;
  g_counting = true;
  filter.propagate(imu, 0.1, R, R, g);
  const int measured = filter.update_position(Eigen::Vector3d(0.0005, 0.0, 0.0), Eigen::Matrix3d::Identity());
  const Eigen::Matrix3d S = translational_information(Eigen::Matrix<double, 6, 6>::Identity());
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
  EXPECT_EQ(measured, 3);
  EXPECT_NEAR(S(0, 0), 1.0, 1e-12);
}

}  // namespace
}  // namespace fleetmap
