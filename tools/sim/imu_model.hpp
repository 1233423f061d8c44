// A MEMS IMU: the true specific force and angular rate of the IMU frame
// (from the Trajectory, lever arm included), plus for each axis a constant
// turn-on bias, a bias random walk and white noise. This is the standard
// continuous-time model used by Kalibr and most VIO/INS filters
// (Furgale et al., "Unified temporal and spatial calibration", IROS 2013):
//   measured = true + b(t) + n(t),  db/dt = w(t),
//   n ~ white with density sigma_n [unit/sqrt(Hz)]  -> per sample sigma_n * sqrt(rate)
//   w ~ white with density sigma_b [unit/s/sqrt(Hz)] -> per sample step sigma_b / sqrt(rate)
// Specific force is what an accelerometer measures: f = R^T (a - g), with
// g = (0, 0, -gravity) in the ENU map frame, so a level IMU at rest reads +g on z.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/sim/trajectory.hpp"

namespace fleetmap::sim {

struct ImuModelConfig {
  double rate_hz = 100.0;
  double gravity_mps2 = 9.80665;
  // Densities of a good consumer MEMS part (BMI088 / ICM-42688 class).
  double gyro_noise_density_radps_sqrthz = 1.7e-4;     // 0.01 deg/s/sqrt(Hz)
  double accel_noise_density_mps2_sqrthz = 1.5e-3;     // ~150 ug/sqrt(Hz)
  double gyro_bias_random_walk_radps2_sqrthz = 2.0e-5;
  double accel_bias_random_walk_mps3_sqrthz = 3.0e-4;
  double gyro_turn_on_bias_std_radps = 1.0e-3;         // 0.06 deg/s
  double accel_turn_on_bias_std_mps2 = 0.02;
};

Status validate(const ImuModelConfig& config);
// The parameters as written to metadata.json's noise["imu"].
std::map<std::string, double> imu_noise_parameters(const ImuModelConfig& config);

struct ImuBiasSample {
  double stamp_s = 0.0;
  Eigen::Vector3d gyro_bias_radps = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_bias_mps2 = Eigen::Vector3d::Zero();
};

struct ImuSimulation {
  std::vector<ImuSample> samples;
  std::vector<ImuBiasSample> biases;  // the truth, one per sample
};

// Samples at t = k / rate for t in [0, trajectory.duration_s()].
// `T_base_imu` is the IMU's extrinsic. Deterministic in `seed`.
ImuSimulation simulate_imu(const Trajectory& trajectory, const Eigen::Isometry3d& T_base_imu,
                           const ImuModelConfig& config, std::uint64_t seed);

// The noise-free measurement of the IMU frame at t (for tests and as the
// model's core): specific force and angular rate in the IMU frame.
ImuSample ideal_imu_sample(const Trajectory& trajectory, const Eigen::Isometry3d& T_base_imu, double t_s,
                           double gravity_mps2);

}  // namespace fleetmap::sim
