// A seeded synthetic world for the repair tests: axis-aligned boxes (ground
// slab, walls, pillars), sampled on their surfaces (a "survey map") or seen
// by an ideal ray-casting lidar (sweeps). Well conditioned on purpose:
// ground plus walls along and across the street constrain all six degrees
// of freedom, as Autoware's NDT test scenes do.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fleetmap::repair_test {

struct SceneBox {
  Eigen::Vector3d min_m, max_m;
};

// Ground slab and a street along x (walls at y = +-8, pillars every 10 m).
inline std::vector<SceneBox> street_scene(double length_m) {
  std::vector<SceneBox> s;
  s.push_back({{-5.0, -12.0, -1.0}, {length_m + 5.0, 12.0, 0.0}});  // ground, top at z = 0
  s.push_back({{-5.0, 8.0, 0.0}, {length_m + 5.0, 9.0, 6.0}});
  s.push_back({{-5.0, -9.0, 0.0}, {length_m + 5.0, -8.0, 6.0}});
  for (double x = 3.0; x < length_m; x += 7.0) {
    s.push_back({{x, 5.0, 0.0}, {x + 1.0, 6.0, 3.0 + std::fmod(x, 2.0)}});
    s.push_back({{x + 3.0, -6.0, 0.0}, {x + 3.8, -5.2, 2.5}});
  }
  return s;
}

// Ray / box slab intersection: the entry distance, or +inf.
inline double ray_box(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const SceneBox& b) {
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-12) {
      if (o[k] < b.min_m[k] || o[k] > b.max_m[k]) return std::numeric_limits<double>::infinity();
      continue;
    }
    double a = (b.min_m[k] - o[k]) / d[k], c = (b.max_m[k] - o[k]) / d[k];
    if (a > c) std::swap(a, c);
    t0 = std::max(t0, a);
    t1 = std::min(t1, c);
    if (t0 > t1) return std::numeric_limits<double>::infinity();
  }
  return t0 > 1e-9 ? t0 : std::numeric_limits<double>::infinity();
}

// One ideal sweep from T_world_lidar: 16 rings over +-15 deg, `azimuth_step_deg`.
// Points in the lidar frame.
inline std::vector<Eigen::Vector3d> cast_sweep(const std::vector<SceneBox>& scene, const Eigen::Isometry3d& T_world_lidar,
                                               double azimuth_step_deg = 1.0, double max_range_m = 40.0) {
  std::vector<Eigen::Vector3d> pts;
  const Eigen::Vector3d o = T_world_lidar.translation();
  for (int ring = 0; ring < 16; ++ring) {
    const double el = (-15.0 + 2.0 * ring) * M_PI / 180.0;
    for (double az = 0.0; az < 360.0; az += azimuth_step_deg) {
      const double a = az * M_PI / 180.0;
      const Eigen::Vector3d d_l(std::cos(el) * std::cos(a), std::cos(el) * std::sin(a), std::sin(el));
      const Eigen::Vector3d d = T_world_lidar.linear() * d_l;
      double best = max_range_m;
      for (const SceneBox& b : scene) best = std::min(best, ray_box(o, d, b));
      if (best < max_range_m) pts.push_back(d_l * best);
    }
  }
  return pts;
}

// Points on the visible faces of the boxes every `step_m` (a survey map),
// inside [min, max) in x and y.
inline std::vector<Eigen::Vector3d> sample_surfaces(const std::vector<SceneBox>& scene, double step_m,
                                                    const Eigen::Vector2d& min_xy, const Eigen::Vector2d& max_xy) {
  std::vector<Eigen::Vector3d> pts;
  auto keep = [&](const Eigen::Vector3d& p) {
    if (p.x() < min_xy.x() || p.y() < min_xy.y() || p.x() >= max_xy.x() || p.y() >= max_xy.y()) return;
    // Inside another box: hidden.
    for (const SceneBox& b : scene) {
      if ((p.array() > b.min_m.array() + 1e-6).all() && (p.array() < b.max_m.array() - 1e-6).all()) return;
    }
    pts.push_back(p);
  };
  for (const SceneBox& b : scene) {
    for (int axis = 0; axis < 3; ++axis) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      for (int side = 0; side < 2; ++side) {
        if (axis == 2 && side == 0) continue;  // bottoms are never seen
        const double w = side ? b.max_m[axis] : b.min_m[axis];
        for (double a = b.min_m[u] + step_m / 2; a < b.max_m[u]; a += step_m) {
          for (double c = b.min_m[v] + step_m / 2; c < b.max_m[v]; c += step_m) {
            Eigen::Vector3d p;
            p[axis] = w;
            p[u] = a;
            p[v] = c;
            keep(p);
          }
        }
      }
    }
  }
  return pts;
}

inline Eigen::Isometry3d pose_xyz_yaw(double x, double y, double z, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

}  // namespace fleetmap::repair_test
