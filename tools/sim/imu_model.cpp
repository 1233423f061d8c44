#include "tools/sim/imu_model.hpp"

#include <cmath>

#include "tools/dataset/stamp_ns.hpp"
#include "tools/sim/random.hpp"

namespace fleetmap::sim {

Status validate(const ImuModelConfig& c) {
  if (!(c.rate_hz > 0.0)) return InvalidArgument("imu: rate_hz must be > 0");
  if (!(c.gravity_mps2 > 0.0)) return InvalidArgument("imu: gravity_mps2 must be > 0");
  for (double v :
       {c.gyro_noise_density_radps_sqrthz, c.accel_noise_density_mps2_sqrthz, c.gyro_bias_random_walk_radps2_sqrthz,
        c.accel_bias_random_walk_mps3_sqrthz, c.gyro_turn_on_bias_std_radps, c.accel_turn_on_bias_std_mps2}) {
    if (!(v >= 0.0) || !std::isfinite(v)) return InvalidArgument("imu: noise parameters must be finite and >= 0");
  }
  return Status::Ok();
}

std::map<std::string, double> imu_noise_parameters(const ImuModelConfig& c) {
  return {{"gravity_mps2", c.gravity_mps2},
          {"gyro_noise_density_radps_sqrthz", c.gyro_noise_density_radps_sqrthz},
          {"accel_noise_density_mps2_sqrthz", c.accel_noise_density_mps2_sqrthz},
          {"gyro_bias_random_walk_radps2_sqrthz", c.gyro_bias_random_walk_radps2_sqrthz},
          {"accel_bias_random_walk_mps3_sqrthz", c.accel_bias_random_walk_mps3_sqrthz},
          {"gyro_turn_on_bias_std_radps", c.gyro_turn_on_bias_std_radps},
          {"accel_turn_on_bias_std_mps2", c.accel_turn_on_bias_std_mps2}};
}

ImuSample ideal_imu_sample(const Trajectory& trajectory, const Eigen::Isometry3d& T_base_imu, double t_s,
                           double gravity_mps2) {
  const FrameKinematics k = trajectory.kinematics(t_s, T_base_imu);
  const Eigen::Vector3d g_map(0.0, 0.0, -gravity_mps2);
  ImuSample s;
  s.stamp_s = t_s;
  s.angular_velocity_radps = k.angular_velocity_frame_radps;
  s.linear_acceleration_mps2 = k.T_map_frame.linear().transpose() * (k.acceleration_map_mps2 - g_map);
  return s;
}

ImuSimulation simulate_imu(const Trajectory& trajectory, const Eigen::Isometry3d& T_base_imu, const ImuModelConfig& c,
                           std::uint64_t seed) {
  Rng rng(derive_seed(seed, 0x494d55 /* "IMU" */));
  const double dt = 1.0 / c.rate_hz;
  const double gyro_sigma = c.gyro_noise_density_radps_sqrthz * std::sqrt(c.rate_hz);
  const double accel_sigma = c.accel_noise_density_mps2_sqrthz * std::sqrt(c.rate_hz);
  const double gyro_walk = c.gyro_bias_random_walk_radps2_sqrthz * std::sqrt(dt);
  const double accel_walk = c.accel_bias_random_walk_mps3_sqrthz * std::sqrt(dt);
  Eigen::Vector3d bg, ba;
  for (int i = 0; i < 3; ++i) bg[i] = c.gyro_turn_on_bias_std_radps * rng.gaussian();
  for (int i = 0; i < 3; ++i) ba[i] = c.accel_turn_on_bias_std_mps2 * rng.gaussian();

  const std::int64_t step_ns = dataset::period_ns(c.rate_hz);  // stamps on an integer-ns clock
  ImuSimulation out;
  const auto count = static_cast<std::size_t>(std::floor(trajectory.duration_s() * c.rate_hz + 1e-9)) + 1;
  out.samples.reserve(count);
  out.biases.reserve(count);
  for (std::size_t k = 0; k < count; ++k) {
    const double t = dataset::seconds_from_ns(static_cast<std::int64_t>(k) * step_ns);
    ImuSample s = ideal_imu_sample(trajectory, T_base_imu, t, c.gravity_mps2);
    for (int i = 0; i < 3; ++i) {
      s.angular_velocity_radps[i] += bg[i] + gyro_sigma * rng.gaussian();
      s.linear_acceleration_mps2[i] += ba[i] + accel_sigma * rng.gaussian();
    }
    out.samples.push_back(s);
    out.biases.push_back({t, bg, ba});
    for (int i = 0; i < 3; ++i) {
      bg[i] += gyro_walk * rng.gaussian();
      ba[i] += accel_walk * rng.gaussian();
    }
  }
  return out;
}

}  // namespace fleetmap::sim
