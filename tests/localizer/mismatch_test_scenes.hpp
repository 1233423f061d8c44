// A small world of axis-aligned boxes for the mismatch tests: a map is cut
// from samples of the boxes' surfaces, and scans come from casting a
// spinning lidar's rays against the boxes (with occlusion, like a real
// sweep), so "the world changed" is simply another list of boxes.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <random>
#include <vector>

#include "storage/tile_cloud.hpp"

namespace fleetmap::testing {

struct WorldBox {
  Eigen::Vector3d lo, hi;
};

// Two 20 m tiles side by side, (0,0) and (1,0): a floor, walls around, a
// few pillars. Index 0 is the floor.
inline std::vector<WorldBox> two_tile_world() {
  return {
      {{0.0, 0.0, -0.2}, {39.9, 19.9, 0.0}},                                         // floor (inside the two tiles)
      {{0.0, 19.0, 0.0}, {39.9, 19.3, 4.0}},                                         // north wall
      {{0.5, 0.0, 0.0}, {0.8, 19.0, 4.0}},                                           // west wall
      {{39.2, 0.0, 0.0}, {39.5, 19.0, 4.0}},                                         // east wall
      {{5.0, 3.0, 0.0}, {6.0, 4.0, 3.0}},                                            // pillars, tile (0,0)
      {{12.0, 14.0, 0.0}, {13.5, 15.0, 2.5}}, {{33.0, 4.0, 0.0}, {34.0, 5.0, 3.0}},  // pillars, tile (1,0)
      {{26.0, 12.0, 0.0}, {27.0, 13.0, 2.5}},
  };
}

// Dense samples of the boxes' surfaces (a survey): all six faces.
inline std::vector<Eigen::Vector3d> sample_world(const std::vector<WorldBox>& boxes, double density_per_m2,
                                                 unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<Eigen::Vector3d> out;
  for (const WorldBox& b : boxes) {
    const Eigen::Vector3d s = b.hi - b.lo;
    for (int axis = 0; axis < 3; ++axis) {
      const int a = (axis + 1) % 3, c = (axis + 2) % 3;
      const auto n = static_cast<std::size_t>(s(a) * s(c) * density_per_m2);
      std::uniform_real_distribution<double> ua(b.lo(a), b.hi(a)), uc(b.lo(c), b.hi(c));
      for (double face : {b.lo(axis), b.hi(axis)}) {
        for (std::size_t i = 0; i < n; ++i) {
          Eigen::Vector3d p;
          p(axis) = face;
          p(a) = ua(rng);
          p(c) = uc(rng);
          out.push_back(p);
        }
      }
    }
  }
  return out;
}

// Slab test: distance along the unit ray to its first box, if any.
inline std::optional<double> cast_ray(const std::vector<WorldBox>& boxes, const Eigen::Vector3d& origin,
                                      const Eigen::Vector3d& direction, double max_range_m) {
  double best = max_range_m;
  bool hit = false;
  for (const WorldBox& b : boxes) {
    double t0 = 0.0, t1 = best;
    bool miss = false;
    for (int k = 0; k < 3 && !miss; ++k) {
      if (std::abs(direction(k)) < 1e-12) {
        if (origin(k) < b.lo(k) || origin(k) > b.hi(k)) miss = true;
        continue;
      }
      double ta = (b.lo(k) - origin(k)) / direction(k), tb = (b.hi(k) - origin(k)) / direction(k);
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
      if (t0 > t1) miss = true;
    }
    if (!miss && t0 > 1e-6 && t0 < best) {
      best = t0;
      hit = true;
    }
  }
  if (!hit) return std::nullopt;
  return best;
}

// Outward normal of the box face a surface point lies on (zero if none).
inline Eigen::Vector3f surface_normal(const std::vector<WorldBox>& boxes, const Eigen::Vector3d& p) {
  for (const WorldBox& b : boxes) {
    if ((p.array() < b.lo.array() - 1e-6).any() || (p.array() > b.hi.array() + 1e-6).any()) continue;
    for (int k = 0; k < 3; ++k) {
      if (std::abs(p(k) - b.lo(k)) < 1e-6) return -Eigen::Vector3f::Unit(k);
      if (std::abs(p(k) - b.hi(k)) < 1e-6) return Eigen::Vector3f::Unit(k);
    }
  }
  return Eigen::Vector3f::Zero();
}

// A permeable volume (a hedge, a canopy): a beam entering it returns from
// a depth d with P(d > x) = exp(-extinction_per_m * x) (Beer-Lambert) or,
// past its far side, goes on to what lies behind.
struct FoliageBox {
  Eigen::Vector3d lo, hi;
  double extinction_per_m = 3.0;
};

// A survey of foliage: points filling the volume (returns from every depth,
// seen from many places), density_per_m3 of them.
inline std::vector<Eigen::Vector3d> sample_foliage(const std::vector<FoliageBox>& foliage, double density_per_m3,
                                                   unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<Eigen::Vector3d> out;
  for (const FoliageBox& f : foliage) {
    const Eigen::Vector3d s = f.hi - f.lo;
    const auto n = static_cast<std::size_t>(s.prod() * density_per_m3);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (std::size_t i = 0; i < n; ++i) {
      out.push_back(f.lo + Eigen::Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(s));
    }
  }
  return out;
}

// Entry and exit distances of a unit ray through an axis-aligned box, if it crosses it.
inline std::optional<std::pair<double, double>> box_chord(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                                                          const Eigen::Vector3d& origin, const Eigen::Vector3d& d) {
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d(k)) < 1e-12) {
      if (origin(k) < lo(k) || origin(k) > hi(k)) return std::nullopt;
      continue;
    }
    double ta = (lo(k) - origin(k)) / d(k), tb = (hi(k) - origin(k)) / d(k);
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return std::nullopt;
  }
  return std::make_pair(t0, t1);
}

// simulate_sweep with foliage: each beam's depth into each volume it
// crosses is drawn afresh (seed: one sweep's draws), as leaves return.
inline std::vector<Eigen::Vector3f> simulate_sweep_with_foliage(const std::vector<WorldBox>& boxes,
                                                                const std::vector<FoliageBox>& foliage,
                                                                const Eigen::Isometry3d& T_world_sensor, unsigned seed,
                                                                double azimuth_step_deg = 1.0,
                                                                double max_range_m = 60.0) {
  std::mt19937 rng(seed);
  std::exponential_distribution<double> unit_depth(1.0);
  std::vector<Eigen::Vector3f> out;
  const double deg = M_PI / 180.0;
  const Eigen::Vector3d o = T_world_sensor.translation();
  for (int ring = 0; ring < 16; ++ring) {
    const double el = (-15.0 + 2.0 * ring) * deg;
    for (double az = 0.0; az < 360.0; az += azimuth_step_deg) {
      const Eigen::Vector3d d_sensor(std::cos(el) * std::cos(az * deg), std::cos(el) * std::sin(az * deg),
                                     std::sin(el));
      const Eigen::Vector3d d_world = T_world_sensor.linear() * d_sensor;
      double range = cast_ray(boxes, o, d_world, max_range_m).value_or(std::numeric_limits<double>::infinity());
      for (const FoliageBox& f : foliage) {
        const auto chord = box_chord(f.lo, f.hi, o, d_world);
        if (!chord || chord->first >= range) continue;
        const double depth = unit_depth(rng) / f.extinction_per_m;
        if (chord->first + depth < std::min(chord->second, range)) range = chord->first + depth;
      }
      if (range < max_range_m) out.push_back((d_sensor * range).cast<float>());
    }
  }
  return out;
}

// One sweep of a 16-ring lidar (±15°) at T_world_sensor, points in the sensor frame.
inline std::vector<Eigen::Vector3f> simulate_sweep(const std::vector<WorldBox>& boxes,
                                                   const Eigen::Isometry3d& T_world_sensor,
                                                   double azimuth_step_deg = 1.0, double max_range_m = 60.0) {
  return simulate_sweep_with_foliage(boxes, {}, T_world_sensor, 0, azimuth_step_deg, max_range_m);
}

// Map-frame points cut into tiles (points relative to the tile origin).
inline std::map<TileKey, TileCloud> cut_tiles(const std::vector<Eigen::Vector3d>& points_map, double tile_size_m) {
  std::map<TileKey, TileCloud> tiles;
  for (const Eigen::Vector3d& p : points_map) {
    const TileKey key{static_cast<std::int32_t>(std::floor(p.x() / tile_size_m)),
                      static_cast<std::int32_t>(std::floor(p.y() / tile_size_m))};
    TileCloud& t = tiles[key];
    t.key = key;
    t.points.push_back({static_cast<float>(p.x() - key.ix * tile_size_m),
                        static_cast<float>(p.y() - key.iy * tile_size_m), static_cast<float>(p.z()), 0.f});
  }
  return tiles;
}

}  // namespace fleetmap::testing
