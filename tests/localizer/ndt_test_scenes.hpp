// Seeded synthetic scenes for the NDT tests, named for what they draw.
#pragma once

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fleetmap::testing {

// Uniform samples on an axis-aligned rectangle: `fixed_axis` held at
// `fixed_value`, the other two axes spanning [lo, hi] of their own.
inline void sample_rectangle(int fixed_axis, double fixed_value, const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
                             std::size_t count, double noise_m, std::mt19937& rng, std::vector<Eigen::Vector3d>& out) {
  std::uniform_real_distribution<double> u0(lo.x(), hi.x()), u1(lo.y(), hi.y());
  std::normal_distribution<double> noise(0.0, noise_m);
  const int a = (fixed_axis + 1) % 3, b = (fixed_axis + 2) % 3;
  for (std::size_t i = 0; i < count; ++i) {
    Eigen::Vector3d p;
    p(fixed_axis) = fixed_value + noise(rng);
    p(a) = u0(rng);
    p(b) = u1(rng);
    out.push_back(p);
  }
}

// Surface samples of an axis-aligned box (its four sides and top).
inline void sample_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double density_per_m2, double noise_m,
                       std::mt19937& rng, std::vector<Eigen::Vector3d>& out) {
  auto count = [&](double w, double h) { return static_cast<std::size_t>(w * h * density_per_m2); };
  const Eigen::Vector3d s = hi - lo;
  // x sides: axes y (a) and z (b); y sides: axes z (a) and x (b); top: x, y.
  sample_rectangle(0, lo.x(), {lo.y(), lo.z()}, {hi.y(), hi.z()}, count(s.y(), s.z()), noise_m, rng, out);
  sample_rectangle(0, hi.x(), {lo.y(), lo.z()}, {hi.y(), hi.z()}, count(s.y(), s.z()), noise_m, rng, out);
  sample_rectangle(1, lo.y(), {lo.z(), lo.x()}, {hi.z(), hi.x()}, count(s.z(), s.x()), noise_m, rng, out);
  sample_rectangle(1, hi.y(), {lo.z(), lo.x()}, {hi.z(), hi.x()}, count(s.z(), s.x()), noise_m, rng, out);
  sample_rectangle(2, hi.z(), {lo.x(), lo.y()}, {hi.x(), hi.y()}, count(s.x(), s.y()), noise_m, rng, out);
}

// A floor and two perpendicular walls (they constrain all six degrees of
// freedom: Autoware's ndt_scan_matcher test_util idea) plus boxes as clutter,
// about 20 x 20 x 4 m around the origin.
inline std::vector<Eigen::Vector3d> three_planes_with_clutter(unsigned seed, double density_per_m2 = 20.0) {
  std::mt19937 rng(seed);
  std::vector<Eigen::Vector3d> points;
  const double noise = 0.01;
  auto n = [&](double area) { return static_cast<std::size_t>(area * density_per_m2); };
  sample_rectangle(2, 0.0, {-10.0, -10.0}, {10.0, 10.0}, n(400.0), noise, rng, points);  // floor
  sample_rectangle(0, 10.0, {-10.0, 0.0}, {10.0, 4.0}, n(80.0), noise, rng, points);     // wall x = 10
  sample_rectangle(1, 10.0, {0.0, -10.0}, {4.0, 10.0}, n(80.0), noise, rng, points);     // wall y = 10
  sample_box({-6.0, -6.0, 0.0}, {-4.0, -3.0, 2.0}, density_per_m2, noise, rng, points);
  sample_box({3.0, -7.0, 0.0}, {4.0, -6.0, 3.0}, density_per_m2, noise, rng, points);
  sample_box({-3.0, 4.0, 0.0}, {-1.0, 7.0, 1.5}, density_per_m2, noise, rng, points);
  sample_box({5.0, 2.0, 0.0}, {5.5, 2.5, 3.5}, density_per_m2, noise, rng, points);
  return points;
}

// A straight corridor along x: floor, ceiling and two walls, 60 m long and
// featureless along its axis, so x is poorly constrained.
inline std::vector<Eigen::Vector3d> long_corridor(unsigned seed, double density_per_m2 = 20.0) {
  std::mt19937 rng(seed);
  std::vector<Eigen::Vector3d> points;
  const double noise = 0.01;
  auto n = [&](double area) { return static_cast<std::size_t>(area * density_per_m2); };
  sample_rectangle(2, 0.0, {-30.0, -2.0}, {30.0, 2.0}, n(240.0), noise, rng, points);
  sample_rectangle(2, 3.0, {-30.0, -2.0}, {30.0, 2.0}, n(240.0), noise, rng, points);
  sample_rectangle(1, -2.0, {0.0, -30.0}, {3.0, 30.0}, n(180.0), noise, rng, points);
  sample_rectangle(1, 2.0, {0.0, -30.0}, {3.0, 30.0}, n(180.0), noise, rng, points);
  return points;
}

inline Eigen::Isometry3d pose_xyz_yaw(double x, double y, double z, double yaw_rad, double roll_rad = 0.0,
                                      double pitch_rad = 0.0) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(pitch_rad, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(roll_rad, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

// Points of a world-frame cloud expressed in a sensor frame at T_world_sensor.
inline std::vector<Eigen::Vector3f> to_sensor_frame(const std::vector<Eigen::Vector3d>& world,
                                                    const Eigen::Isometry3d& T_world_sensor) {
  const Eigen::Isometry3d T_sensor_world = T_world_sensor.inverse();
  std::vector<Eigen::Vector3f> out;
  out.reserve(world.size());
  for (const auto& p : world) out.push_back((T_sensor_world * p).cast<float>());
  return out;
}

inline double translation_error_m(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}
inline double rotation_error_rad(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle();
}

}  // namespace fleetmap::testing
