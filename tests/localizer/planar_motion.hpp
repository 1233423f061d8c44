// PlanarMotionGenerator: a seeded unicycle trajectory on flat ground and the
// exact IMU readings it produces, for filter tests. The body moves along its
// x axis with speed v(t) and turns at yaw rate ω(t), so in the base frame the
// specific force is (v̇, v·ω, g) and the angular velocity (0, 0, ω) exactly.
#pragma once

#include <cmath>
#include <functional>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/nav_state.hpp"

namespace fleetmap::testing {

struct PlanarSample {
  double stamp_s = 0.0;
  NavState truth;                       // position, velocity, orientation (biases zero)
  Eigen::Vector3d gyro_radps;           // exact, base frame
  Eigen::Vector3d accel_mps2;           // exact specific force, base frame
};

// Integrates at 1 kHz internally and returns samples every `dt_s`.
inline std::vector<PlanarSample> generate_planar_motion(const std::function<double(double)>& speed_mps,
                                                        const std::function<double(double)>& yaw_rate_radps,
                                                        double duration_s, double dt_s, double yaw0_rad = 0.0) {
  constexpr double kGravity = 9.80665;
  std::vector<PlanarSample> out;
  const int substeps = std::max(1, static_cast<int>(std::lround(dt_s / 1e-3)));
  const double h = dt_s / substeps;
  double x = 0.0, y = 0.0, yaw = yaw0_rad, t = 0.0;
  auto emit = [&]() {
    PlanarSample s;
    s.stamp_s = t;
    const double v = speed_mps(t), w = yaw_rate_radps(t);
    const double dv = (speed_mps(t + 1e-4) - speed_mps(t - 1e-4)) / 2e-4;
    s.truth.stamp_s = t;
    s.truth.position_m = {x, y, 0.0};
    s.truth.q_map_base = quaternion_from_rpy(0.0, 0.0, yaw);
    s.truth.velocity_mps = {v * std::cos(yaw), v * std::sin(yaw), 0.0};
    s.gyro_radps = {0.0, 0.0, w};
    s.accel_mps2 = {dv, v * w, kGravity};
    out.push_back(s);
  };
  emit();
  const int n = static_cast<int>(std::lround(duration_s / dt_s));
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < substeps; ++k) {
      // Midpoint rule in yaw; exact enough at 1 kHz for millimetre truth.
      const double v = speed_mps(t + 0.5 * h), w = yaw_rate_radps(t + 0.5 * h);
      const double yaw_mid = yaw + 0.5 * h * w;
      x += h * v * std::cos(yaw_mid);
      y += h * v * std::sin(yaw_mid);
      yaw += h * w;
      t += h;
    }
    emit();
  }
  return out;
}

// Adds white noise and a constant bias to the exact readings, as an IMU with
// the given noise densities sampled at rate 1/dt would.
struct NoisyImu {
  double gyro_density = 2e-3, accel_density = 2e-2;
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero(), accel_bias = Eigen::Vector3d::Zero();
  std::mt19937_64 rng{42};

  void corrupt(PlanarSample& s, double dt_s) {
    std::normal_distribution<double> n(0.0, 1.0);
    const double sg = gyro_density / std::sqrt(dt_s), sa = accel_density / std::sqrt(dt_s);
    s.gyro_radps += gyro_bias + sg * Eigen::Vector3d(n(rng), n(rng), n(rng));
    s.accel_mps2 += accel_bias + sa * Eigen::Vector3d(n(rng), n(rng), n(rng));
  }
};

}  // namespace fleetmap::testing
