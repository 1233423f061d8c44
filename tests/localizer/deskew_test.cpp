#include "localizer/deskew.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "localizer/se3.hpp"

namespace fleetmap {
namespace {

Eigen::Isometry3d pose_at(const Eigen::Vector3d& v_mps, double yaw_rate_radps, double t) {
  Twist6d xi;
  xi << v_mps * t, Eigen::Vector3d(0.0, 0.0, yaw_rate_radps * t);
  return se3_exp(xi);
}

// Ray distance to a room of walls |x| = 12, |y| = 9, floor z = -1.5, ceiling z = 3.
double room_range(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
  double best = 1e9;
  const double planes[6][2] = {{0, 12.0}, {0, -12.0}, {1, 9.0}, {1, -9.0}, {2, -1.5}, {2, 3.0}};
  for (const auto& pl : planes) {
    const int axis = static_cast<int>(pl[0]);
    if (std::abs(dir(axis)) < 1e-12) continue;
    const double t = (pl[1] - origin(axis)) / dir(axis);
    if (t > 0.0) best = std::min(best, t);
  }
  return best;
}

// A 16-beam, 10 Hz sweep of the room while the sensor moves: every point is
// measured from the pose at its own time (world = sensor frame at sweep start).
LidarScan distorted_sweep(const Eigen::Vector3d& v_mps, double yaw_rate_radps, double duration_s,
                          std::vector<Eigen::Vector3d>* world_points) {
  LidarScan scan;
  scan.stamp_s = 42.0;
  const int columns = 900;
  for (int c = 0; c < columns; ++c) {
    const double t = duration_s * c / columns;
    const Eigen::Isometry3d T_world_sensor = pose_at(v_mps, yaw_rate_radps, t);
    const double azimuth = 2.0 * M_PI * c / columns;
    for (int ring = 0; ring < 16; ++ring) {
      const double elevation = (-15.0 + 2.0 * ring) * M_PI / 180.0;
      const Eigen::Vector3d dir_sensor(std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth),
                                       std::sin(elevation));
      const Eigen::Vector3d dir_world = T_world_sensor.linear() * dir_sensor;
      const Eigen::Vector3d p_world =
          T_world_sensor.translation() + room_range(T_world_sensor.translation(), dir_world) * dir_world;
      const Eigen::Vector3d p_sensor = T_world_sensor.inverse() * p_world;
      LidarPoint p;
      p.x_m = static_cast<float>(p_sensor.x());
      p.y_m = static_cast<float>(p_sensor.y());
      p.z_m = static_cast<float>(p_sensor.z());
      p.ring = static_cast<std::uint16_t>(ring);
      p.time_offset_s = static_cast<float>(t);
      scan.points.push_back(p);
      world_points->push_back(p_world);
    }
  }
  return scan;
}

struct ErrorStats {
  double mean_m = 0.0;
  double max_m = 0.0;
};

ErrorStats errors_at_end(const LidarScan& scan, const std::vector<Eigen::Vector3d>& world,
                         const Eigen::Isometry3d& T_world_end) {
  const Eigen::Isometry3d T_end_world = T_world_end.inverse();
  ErrorStats s;
  for (std::size_t i = 0; i < scan.points.size(); ++i) {
    const auto& p = scan.points[i];
    const double e = (Eigen::Vector3d(p.x_m, p.y_m, p.z_m) - T_end_world * world[i]).norm();
    s.mean_m += e;
    s.max_m = std::max(s.max_m, e);
  }
  s.mean_m /= static_cast<double>(scan.points.size());
  return s;
}

TEST(Deskew, RestoresASweepDistortedByTwoMetresPerSecond) {
  const Eigen::Vector3d v(2.0, 0.0, 0.0);
  const double duration = 0.1;
  std::vector<Eigen::Vector3d> world;
  const LidarScan raw = distorted_sweep(v, 0.0, duration, &world);
  const Eigen::Isometry3d T_world_end = pose_at(v, 0.0, duration);

  // Without correction the points, read as a snapshot at the sweep's end,
  // lag by up to 20 cm (7-10 cm on average): the "7 cm behind".
  const ErrorStats before = errors_at_end(raw, world, T_world_end);
  EXPECT_GT(before.mean_m, 0.07);
  EXPECT_GT(before.max_m, 0.19);

  auto fixed = deskew_scan(raw, SweepMotion::from_velocity(v, Eigen::Vector3d::Zero(), duration), duration);
  ASSERT_TRUE(fixed.ok()) << fixed.status();
  const ErrorStats after = errors_at_end(*fixed, world, T_world_end);
  EXPECT_LT(after.max_m, 1e-4);  // float storage limits it, not the model
  EXPECT_EQ(fixed->points.size(), raw.points.size());
  EXPECT_EQ(fixed->points[100].ring, raw.points[100].ring);
  EXPECT_EQ(fixed->stamp_s, raw.stamp_s);
}

TEST(Deskew, HandlesTurningMotionFromPosesAndTrajectories) {
  const Eigen::Vector3d v(1.5, 0.2, 0.0);
  const double yaw_rate = 0.8;  // rad/s: a tight turn
  const double duration = 0.1;
  std::vector<Eigen::Vector3d> world;
  const LidarScan raw = distorted_sweep(v, yaw_rate, duration, &world);
  const Eigen::Isometry3d T_world_end = pose_at(v, yaw_rate, duration);

  auto from_poses =
      deskew_scan(raw, SweepMotion::from_poses(Eigen::Isometry3d::Identity(), T_world_end, duration), duration);
  ASSERT_TRUE(from_poses.ok());
  EXPECT_LT(errors_at_end(*from_poses, world, T_world_end).max_m, 1e-4);

  // To the sweep's start instead: the trajectory form.
  const SweepTrajectory trajectory = [&](double t) { return pose_at(v, yaw_rate, t); };
  auto to_start = deskew_scan(raw, trajectory, 0.0);
  ASSERT_TRUE(to_start.ok());
  EXPECT_LT(errors_at_end(*to_start, world, Eigen::Isometry3d::Identity()).max_m, 1e-4);
}

// The constant-twist form (closed-form per point) against the trajectory
// form evaluated with se3_exp for every point: a 3D twist about a tilted
// axis, a reference time inside the sweep, and a twist with almost no
// rotation (the small-angle branch).
TEST(Deskew, ConstantTwistMatchesPerPointExponential) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> coord(-60.0, 60.0), time(0.0, 0.1);
  LidarScan scan;
  for (int i = 0; i < 2000; ++i) {
    LidarPoint p;
    p.x_m = static_cast<float>(coord(rng));
    p.y_m = static_cast<float>(coord(rng));
    p.z_m = static_cast<float>(0.1 * coord(rng));
    p.time_offset_s = static_cast<float>(time(rng));
    scan.points.push_back(p);
  }
  for (const double rate_scale : {1.0, 1e-9}) {
    Twist6d xi_per_s;
    xi_per_s << 3.0, -1.0, 0.2, 0.3 * rate_scale, -0.2 * rate_scale, 1.1 * rate_scale;
    const double duration = 0.1, reference = 0.06;
    const SweepTrajectory trajectory = [&](double t) { return se3_exp(xi_per_s * t); };
    auto reference_scan = deskew_scan(scan, trajectory, reference);
    auto fast =
        deskew_scan(scan, SweepMotion::from_velocity(xi_per_s.head<3>(), xi_per_s.tail<3>(), duration), reference);
    ASSERT_TRUE(reference_scan.ok() && fast.ok());
    double max_error = 0.0;
    for (std::size_t i = 0; i < scan.points.size(); ++i) {
      const auto& a = reference_scan->points[i];
      const auto& b = fast->points[i];
      max_error =
          std::max(max_error, (Eigen::Vector3d(a.x_m, a.y_m, a.z_m) - Eigen::Vector3d(b.x_m, b.y_m, b.z_m)).norm());
    }
    EXPECT_LT(max_error, 2e-5) << "rate scale " << rate_scale;  // float storage of 60 m coordinates
  }
}

TEST(Deskew, RejectsInvalidMotion) {
  LidarScan scan;
  SweepMotion motion;
  motion.duration_s = 0.0;
  EXPECT_EQ(deskew_scan(scan, motion, 0.0).status().code(), StatusCode::kInvalidArgument);
  motion.duration_s = 0.1;
  motion.T_start_end.translation().x() = std::nan("");
  EXPECT_EQ(deskew_scan(scan, motion, 0.1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(deskew_scan(scan, SweepTrajectory{}, 0.0).status().code(), StatusCode::kInvalidArgument);
}

TEST(Se3, ExpAndLogAreInverse) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 100; ++i) {
    Twist6d xi;
    for (int k = 0; k < 6; ++k) xi(k) = u(rng) * (k < 3 ? 5.0 : 1.5);
    if (i == 0) xi.tail<3>().setConstant(1e-9);  // the small-angle branch
    EXPECT_LT((se3_log(se3_exp(xi)) - xi).norm(), 1e-9) << xi.transpose();
  }
}

}  // namespace
}  // namespace fleetmap
