// The simulated street of fleetmap_bench_ndt (tools/bench/ndt_bench.cpp): box
// buildings, parked cars, poles and ground, a 16-beam lidar ray cast
// against them, and the map sampled from the same surfaces.
#pragma once

#include <tbb/parallel_for.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <random>
#include <utility>
#include <vector>

namespace fleetmap::bench {

struct Box {
  Eigen::Vector3d lo, hi;
};
struct Pole {
  double x, y, radius, height;
};

// A straight street along x: ground z = 0, building blocks on both sides
// with gaps and setbacks, parked cars, poles. Deterministic for a seed.
struct StreetScene {
  std::vector<Box> boxes;
  std::vector<Pole> poles;
  double length_m = 200.0;

  static StreetScene make(unsigned seed) {
    StreetScene s;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int side = -1; side <= 1; side += 2) {
      for (double x = -10.0; x < s.length_m + 10.0;) {
        const double w = 8.0 + 20.0 * u(rng);
        const double setback = 9.0 + 3.0 * u(rng);
        const double depth = 8.0 + 8.0 * u(rng);
        const double height = 5.0 + 15.0 * u(rng);
        const double y0 = side * setback, y1 = side * (setback + depth);
        s.boxes.push_back({{x, std::min(y0, y1), 0.0}, {x + w, std::max(y0, y1), height}});
        x += w + (u(rng) < 0.3 ? 3.0 + 5.0 * u(rng) : 0.5);  // alleys now and then
      }
      for (double x = 5.0; x < s.length_m; x += 12.0 + 10.0 * u(rng)) {  // parked cars
        const double y = side * (4.2 + 0.4 * u(rng));
        s.boxes.push_back({{x, y - 0.9, 0.2}, {x + 4.3, y + 0.9, 1.5}});
      }
      for (double x = 3.0; x < s.length_m; x += 15.0) s.poles.push_back({x + 2.0 * u(rng), side * 6.5, 0.15, 6.0});
    }
    return s;
  }

  // Nearest hit of origin + t * dir (unit), t in (0, max_t]; false for none.
  bool cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_t, double* t_hit) const {
    double best = max_t;
    bool hit = false;
    if (d.z() < -1e-9) {  // ground
      const double t = -o.z() / d.z();
      if (t > 0.0 && t < best) best = t, hit = true;
    }
    for (const Box& b : boxes) {  // slab test
      double t0 = 0.0, t1 = best;
      bool miss = false;
      for (int a = 0; a < 3 && !miss; ++a) {
        if (std::abs(d(a)) < 1e-12) {
          miss = o(a) < b.lo(a) || o(a) > b.hi(a);
          continue;
        }
        double ta = (b.lo(a) - o(a)) / d(a), tb = (b.hi(a) - o(a)) / d(a);
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        miss = t0 > t1;
      }
      if (!miss && t0 > 1e-6 && t0 < best) best = t0, hit = true;
    }
    for (const Pole& p : poles) {  // vertical cylinder, side only
      const double ox = o.x() - p.x, oy = o.y() - p.y;
      const double A = d.x() * d.x() + d.y() * d.y();
      if (A < 1e-12) continue;
      const double B = 2.0 * (ox * d.x() + oy * d.y()), C = ox * ox + oy * oy - p.radius * p.radius;
      const double disc = B * B - 4.0 * A * C;
      if (disc < 0.0) continue;
      const double t = (-B - std::sqrt(disc)) / (2.0 * A);
      const double z = o.z() + t * d.z();
      if (t > 1e-6 && t < best && z >= 0.0 && z <= p.height) best = t, hit = true;
    }
    *t_hit = best;
    return hit;
  }

  // The survey map: the surfaces sampled every ~spacing (jittered), as a
  // mobile-mapping run would see them (ground only near the street).
  std::vector<Eigen::Vector3d> sample_map(double spacing_m, unsigned seed) const {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> jitter(-0.5 * spacing_m, 0.5 * spacing_m);
    std::normal_distribution<double> noise(0.0, 0.01);
    std::vector<Eigen::Vector3d> out;
    auto face = [&](int axis, double value, double a0, double a1, double b0, double b1) {
      const int ia = (axis + 1) % 3, ib = (axis + 2) % 3;
      for (double a = a0; a < a1; a += spacing_m) {
        for (double b = b0; b < b1; b += spacing_m) {
          Eigen::Vector3d p;
          p(axis) = value + noise(rng);
          p(ia) = std::clamp(a + 0.5 * spacing_m + jitter(rng), a0, a1);
          p(ib) = std::clamp(b + 0.5 * spacing_m + jitter(rng), b0, b1);
          out.push_back(p);
        }
      }
    };
    face(2, 0.0, -20.0, length_m + 20.0, -14.0, 14.0);  // ground: axes x (a), y (b)
    for (const Box& b : boxes) {
      face(0, b.lo.x(), b.lo.y(), b.hi.y(), b.lo.z(), b.hi.z());  // axes y, z
      face(0, b.hi.x(), b.lo.y(), b.hi.y(), b.lo.z(), b.hi.z());
      face(1, b.lo.y(), b.lo.z(), b.hi.z(), b.lo.x(), b.hi.x());  // axes z, x
      face(1, b.hi.y(), b.lo.z(), b.hi.z(), b.lo.x(), b.hi.x());
      face(2, b.hi.z(), b.lo.x(), b.hi.x(), b.lo.y(), b.hi.y());
    }
    for (const Pole& p : poles) {
      const int around = std::max(8, static_cast<int>(2.0 * M_PI * p.radius / spacing_m));
      for (int k = 0; k < around; ++k) {
        const double a = 2.0 * M_PI * k / around;
        for (double z = 0.0; z < p.height; z += spacing_m) {
          out.emplace_back(p.x + p.radius * std::cos(a), p.y + p.radius * std::sin(a), z);
        }
      }
    }
    return out;
  }

  // One 16-beam sweep (+-15 deg, 2 deg apart; 0.2 deg azimuth; 100 m;
  // 1 cm range noise) from a lidar at T_map_lidar, in the lidar frame.
  std::vector<Eigen::Vector3f> sweep(const Eigen::Isometry3d& T_map_lidar, unsigned seed) const {
    constexpr int kRings = 16, kColumns = 1800;
    std::vector<Eigen::Vector3f> out(static_cast<std::size_t>(kRings * kColumns),
                                     Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN()));
    tbb::parallel_for(0, kColumns, [&](int c) {
      std::mt19937 rng(seed * 7919u + static_cast<unsigned>(c));
      std::normal_distribution<double> noise(0.0, 0.01);
      const double az = 2.0 * M_PI * c / kColumns;
      for (int ring = 0; ring < kRings; ++ring) {
        const double el = (-15.0 + 2.0 * ring) * M_PI / 180.0;
        const Eigen::Vector3d d_lidar(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
        double t = 0.0;
        if (cast(T_map_lidar.translation(), T_map_lidar.linear() * d_lidar, 100.0, &t)) {
          out[static_cast<std::size_t>(c * kRings + ring)] = ((t + noise(rng)) * d_lidar).cast<float>();
        }
      }
    });
    // Misses stay NaN (as a driver reports them); the matcher skips them.
    return out;
  }
};

}  // namespace fleetmap::bench
