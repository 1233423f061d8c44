// A tiny ray-cast world for the LOAM tests and benchmark: a ground plane,
// yawed boxes, vertical poles and (optionally) a closed room, seen by a
// spinning multi-beam lidar that moves during its sweep.
//
// The lidar model matches the contract of localizer/sensor_data.hpp and the
// simulator (tools/sim/lidar_model.hpp): ring 0 lowest, clockwise spin from
// azimuth 180 deg, each column cast from the pose at its own firing time and
// reported in the lidar frame of that instant, time_offset_s since stamp.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/sensor_data.hpp"

namespace fleetmap::testing {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

struct Box {  // footprint centred at (cx, cy), yawed, from z = 0 to height
  double cx, cy, half_x, half_y, height, yaw_rad;
};
struct Pole {
  double cx, cy, radius, height;
};
struct Room {  // the inside of an axis-aligned box [min, max]
  Eigen::Vector3d min_m, max_m;
};

struct Scene {
  bool ground = true;
  std::vector<Box> boxes;
  std::vector<Pole> poles;
  std::optional<Room> room;

  // Distance along the unit ray o + t d to the first surface, or +inf.
  double cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const {
    double best = std::numeric_limits<double>::infinity();
    if (ground && d.z() < -1e-9) best = std::min(best, -o.z() / d.z());
    for (const Box& b : boxes) {
      // Into the box frame, then slabs (Kay & Kajiya).
      const double c = std::cos(-b.yaw_rad), s = std::sin(-b.yaw_rad);
      const Eigen::Vector3d ol(c * (o.x() - b.cx) - s * (o.y() - b.cy), s * (o.x() - b.cx) + c * (o.y() - b.cy),
                               o.z() - 0.5 * b.height);
      const Eigen::Vector3d dl(c * d.x() - s * d.y(), s * d.x() + c * d.y(), d.z());
      const Eigen::Vector3d half(b.half_x, b.half_y, 0.5 * b.height);
      double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
      bool hit = true;
      for (int a = 0; a < 3 && hit; ++a) {
        if (std::abs(dl[a]) < 1e-12) {
          hit = std::abs(ol[a]) <= half[a];
          continue;
        }
        double ta = (-half[a] - ol[a]) / dl[a], tb = (half[a] - ol[a]) / dl[a];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        hit = t0 <= t1;
      }
      if (hit && t0 > 0.0) best = std::min(best, t0);
    }
    for (const Pole& p : poles) {
      const double ox = o.x() - p.cx, oy = o.y() - p.cy;
      const double a = d.x() * d.x() + d.y() * d.y();
      const double bq = 2.0 * (ox * d.x() + oy * d.y());
      const double cq = ox * ox + oy * oy - p.radius * p.radius;
      const double disc = bq * bq - 4.0 * a * cq;
      if (a < 1e-12 || disc < 0.0) continue;
      const double t = (-bq - std::sqrt(disc)) / (2.0 * a);
      const double z = o.z() + t * d.z();
      if (t > 0.0 && z >= 0.0 && z <= p.height) best = std::min(best, t);
    }
    if (room) {
      double t_exit = std::numeric_limits<double>::infinity();
      for (int a = 0; a < 3; ++a) {
        if (d[a] > 1e-12) t_exit = std::min(t_exit, (room->max_m[a] - o[a]) / d[a]);
        if (d[a] < -1e-12) t_exit = std::min(t_exit, (room->min_m[a] - o[a]) / d[a]);
      }
      best = std::min(best, t_exit);
    }
    return best;
  }
};

// Ground, boxes of several sizes and yaws around the route, and poles: every
// direction of SE(3) constrained (ground: z, roll, pitch; faces: x, y, yaw).
inline Scene make_street_scene() {
  Scene s;
  s.boxes = {{12.0, 8.0, 3.0, 2.0, 6.0, 0.2},    {15.0, -9.0, 4.0, 2.5, 4.0, -0.3}, {-8.0, 10.0, 2.5, 3.0, 5.0, 0.7},
             {-10.0, -7.0, 3.0, 3.0, 8.0, 0.0},  {25.0, 2.0, 2.0, 5.0, 7.0, 0.1},  {5.0, 14.0, 6.0, 1.5, 3.5, 0.0},
             {4.0, -13.0, 5.0, 1.0, 3.0, 0.4},   {-20.0, 1.0, 2.0, 6.0, 6.0, -0.2}, {30.0, -15.0, 4.0, 4.0, 9.0, 0.5},
             {22.0, 16.0, 3.0, 3.0, 10.0, -0.6}, {38.0, 5.0, 3.0, 6.0, 8.0, 0.0}};
  s.poles = {{6.0, 4.0, 0.15, 5.0},  {9.0, -4.0, 0.2, 6.0},  {14.0, 3.5, 0.15, 5.0}, {18.0, -4.5, 0.2, 6.0},
             {-3.0, 5.0, 0.15, 4.0}, {-4.0, -5.0, 0.2, 5.0}, {21.0, 6.0, 0.15, 5.0}, {26.0, -6.0, 0.15, 5.0},
             {2.0, -6.0, 0.25, 4.0}, {11.0, 0.0 + 6.5, 0.2, 5.0}};
  return s;
}

struct SpinningLidar {
  std::vector<double> elevations_deg;
  int columns = 1800;
  double sweep_s = 0.1;
  double min_range_m = 0.5;
  double max_range_m = 80.0;
  double range_noise_m = 0.01;

  static SpinningLidar uniform16() {
    SpinningLidar l;
    for (int i = 0; i < 16; ++i) l.elevations_deg.push_back(-15.0 + 2.0 * i);
    return l;
  }
};

// Planar motion of the lidar (held 1.8 m above the ground, level): speed
// and a smoothly varying yaw rate, integrated finely into a table.
class PlanarTrajectory {
 public:
  PlanarTrajectory(double speed_mps, double yaw_rate_amplitude_radps, double yaw_rate_period_s, double duration_s,
                   double height_m = 1.8)
      : height_m_(height_m), amplitude_(yaw_rate_amplitude_radps), period_(yaw_rate_period_s) {
    const int n = static_cast<int>(duration_s / kStep) + 2;
    x_.resize(static_cast<std::size_t>(n));
    y_.resize(static_cast<std::size_t>(n));
    yaw_.resize(static_cast<std::size_t>(n));
    double x = 0.0, y = 0.0, yaw = 0.0;
    for (int i = 0; i < n; ++i) {
      x_[static_cast<std::size_t>(i)] = x;
      y_[static_cast<std::size_t>(i)] = y;
      yaw_[static_cast<std::size_t>(i)] = yaw;
      const double t_mid = (i + 0.5) * kStep;
      const double yaw_mid = yaw + 0.5 * kStep * yaw_rate(i * kStep);
      x += kStep * speed_mps * std::cos(yaw_mid);
      y += kStep * speed_mps * std::sin(yaw_mid);
      yaw += kStep * yaw_rate(t_mid);
    }
  }

  double yaw_rate(double t_s) const {
    return period_ > 0.0 ? amplitude_ * std::sin(2.0 * kPi * t_s / period_) : amplitude_;
  }

  Eigen::Isometry3d T_world_lidar(double t_s) const {
    const double u = std::clamp(t_s / kStep, 0.0, static_cast<double>(x_.size() - 2));
    const auto i = static_cast<std::size_t>(u);
    const double f = u - static_cast<double>(i);
    auto lerp = [&](const std::vector<double>& v) { return (1.0 - f) * v[i] + f * v[i + 1]; };
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(lerp(yaw_), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(lerp(x_), lerp(y_), height_m_);
    return T;
  }

  // An ideal IMU at `imu_in_lidar_m` (axes of the lidar): the yaw rate and
  // the specific force f = R^T (a + g up) of its own point, a from central
  // differences of the trajectory (so turns and the lever arm's centripetal
  // part are in it, as the gravity alignment expects).
  std::vector<ImuSample> imu(double t0_s, double t1_s, double rate_hz,
                             const Eigen::Vector3d& imu_in_lidar_m = Eigen::Vector3d::Zero(),
                             double gravity_mps2 = 9.80665) const {
    std::vector<ImuSample> out;
    constexpr double h = 0.01;
    auto position = [&](double t) { return T_world_lidar(t) * imu_in_lidar_m; };
    for (double t = t0_s; t <= t1_s + 1e-9; t += 1.0 / rate_hz) {
      ImuSample s;
      s.stamp_s = t;
      s.angular_velocity_radps = Eigen::Vector3d(0.0, 0.0, yaw_rate(t));
      const double tc = std::max(t, h);  // the table starts at 0
      const Eigen::Vector3d a = (position(tc + h) - 2.0 * position(tc) + position(tc - h)) / (h * h);
      s.linear_acceleration_mps2 =
          T_world_lidar(t).linear().transpose() * (a + Eigen::Vector3d(0.0, 0.0, gravity_mps2));
      out.push_back(s);
    }
    return out;
  }

 private:
  static constexpr double kStep = 1e-4;
  double height_m_;
  double amplitude_, period_;
  std::vector<double> x_, y_, yaw_;
};

// One sweep starting at stamp_s; the pose at time t is pose(stamp_s + t).
// `true_world_points`, if given, receives each point's exact world position.
template <typename PoseFn>
LidarScan simulate_sweep(const Scene& scene, const SpinningLidar& lidar, PoseFn&& pose, double stamp_s,
                         std::uint32_t seed, std::vector<Eigen::Vector3d>* true_world_points = nullptr) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, lidar.range_noise_m);
  LidarScan scan;
  scan.stamp_s = stamp_s;
  scan.points.reserve(lidar.elevations_deg.size() * static_cast<std::size_t>(lidar.columns));
  if (true_world_points) true_world_points->clear();
  for (int c = 0; c < lidar.columns; ++c) {
    const double t = lidar.sweep_s * c / lidar.columns;
    const Eigen::Isometry3d T = pose(stamp_s + t);
    const double azimuth = kPi - 2.0 * kPi * c / lidar.columns;  // clockwise from 180 deg
    for (std::size_t ring = 0; ring < lidar.elevations_deg.size(); ++ring) {
      const double el = lidar.elevations_deg[ring] * kDeg;
      const Eigen::Vector3d d_lidar(std::cos(el) * std::cos(azimuth), std::cos(el) * std::sin(azimuth), std::sin(el));
      const double range = scene.cast(T.translation(), T.linear() * d_lidar);
      if (!(range >= lidar.min_range_m && range <= lidar.max_range_m)) continue;
      const Eigen::Vector3d p = d_lidar * (range + (lidar.range_noise_m > 0.0 ? noise(rng) : 0.0));
      LidarPoint lp;
      lp.x_m = static_cast<float>(p.x());
      lp.y_m = static_cast<float>(p.y());
      lp.z_m = static_cast<float>(p.z());
      lp.ring = static_cast<std::uint16_t>(ring);
      lp.time_offset_s = static_cast<float>(t);
      scan.points.push_back(lp);
      if (true_world_points) true_world_points->push_back(T * (d_lidar * range));
    }
  }
  return scan;
}

inline double yaw_of(const Eigen::Matrix3d& R) { return std::atan2(R(1, 0), R(0, 0)); }

}  // namespace fleetmap::testing
