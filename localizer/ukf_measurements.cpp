#include "localizer/ukf_measurements.hpp"

namespace fleetmap {

MeasurementUpdateResult update_gnss_position(ErrorStateUkf& ukf, const Eigen::Vector3d& antenna_map_m,
                                             const Eigen::Vector3d& lever_arm_base_m, double horizontal_std_m,
                                             double vertical_std_m, bool estimate_bias, double gate_nis) {
  const auto residual = [&](const NavState& x) {
    Eigen::Vector3d predicted = x.position_m + x.q_map_base * lever_arm_base_m;
    if (estimate_bias) predicted.head<2>() += x.gnss_bias_m;
    MeasurementVector r = predicted - antenna_map_m;
    return r;
  };
  MeasurementMatrix noise = MeasurementMatrix::Zero(3, 3);
  noise(0, 0) = noise(1, 1) = horizontal_std_m * horizontal_std_m;
  noise(2, 2) = vertical_std_m * vertical_std_m;
  return ukf.update(residual, noise, gate_nis);
}

MeasurementUpdateResult update_yaw(ErrorStateUkf& ukf, double yaw_rad, double std_rad, double gate_nis) {
  const auto residual = [&](const NavState& x) {
    MeasurementVector r(1);
    r(0) = wrap_angle_rad(yaw_of(x.q_map_base) - yaw_rad);
    return r;
  };
  MeasurementMatrix noise(1, 1);
  noise(0, 0) = std_rad * std_rad;
  return ukf.update(residual, noise, gate_nis);
}

MeasurementUpdateResult update_pose(ErrorStateUkf& ukf, const Eigen::Isometry3d& T_map_base,
                                    const Eigen::Matrix<double, 6, 6>& covariance, double gate_nis) {
  const Eigen::Vector3d p_z = T_map_base.translation();
  const Eigen::Quaterniond q_z(T_map_base.linear());
  const Eigen::Quaterniond q_z_inv = q_z.conjugate();
  const auto residual = [&](const NavState& x) {
    MeasurementVector r(6);
    r.head<3>() = x.position_m - p_z;
    r.tail<3>() = so3_log(q_z_inv * x.q_map_base);
    return r;
  };
  const MeasurementMatrix noise = covariance;
  return ukf.update(residual, noise, gate_nis);
}

MeasurementUpdateResult update_sensor_pose(ErrorStateUkf& ukf, const Eigen::Isometry3d& T_map_sensor,
                                           const Eigen::Isometry3d& T_base_sensor,
                                           const Eigen::Matrix<double, 6, 6>& covariance, double gate_nis) {
  const Eigen::Vector3d t_z = T_map_sensor.translation();
  const Eigen::Quaterniond q_z_inv = Eigen::Quaterniond(T_map_sensor.linear()).conjugate();
  const Eigen::Vector3d p_base_sensor = T_base_sensor.translation();
  const Eigen::Quaterniond q_base_sensor(T_base_sensor.linear());
  const auto residual = [&](const NavState& x) {
    MeasurementVector r(6);
    r.head<3>() = x.position_m + x.q_map_base * p_base_sensor - t_z;
    r.tail<3>() = so3_log(x.q_map_base * q_base_sensor * q_z_inv);  // R(x) = Exp(w) R_z
    return r;
  };
  const MeasurementMatrix noise = covariance;
  return ukf.update(residual, noise, gate_nis);
}

MeasurementUpdateResult update_wheel_speed(ErrorStateUkf& ukf, double speed_mps, double std_mps,
                                           bool estimate_scale, double gate_nis) {
  const auto residual = [&](const NavState& x) {
    MeasurementVector r(1);
    const double scale = estimate_scale ? x.wheel_scale : 1.0;
    r(0) = scale * x.forward_speed_mps() - speed_mps;
    return r;
  };
  MeasurementMatrix noise(1, 1);
  noise(0, 0) = std_mps * std_mps;
  return ukf.update(residual, noise, gate_nis);
}

MeasurementUpdateResult update_nonholonomic(ErrorStateUkf& ukf, double std_mps) {
  const auto residual = [](const NavState& x) {
    const Eigen::Vector3d v_base = x.q_map_base.conjugate() * x.velocity_mps;
    MeasurementVector r(2);
    r << v_base.y(), v_base.z();
    return r;
  };
  MeasurementMatrix noise = MeasurementMatrix::Identity(2, 2) * (std_mps * std_mps);
  return ukf.update(residual, noise);
}

MeasurementUpdateResult update_zero_velocity(ErrorStateUkf& ukf, double std_mps) {
  const auto residual = [](const NavState& x) {
    MeasurementVector r = x.velocity_mps;
    return r;
  };
  MeasurementMatrix noise = MeasurementMatrix::Identity(3, 3) * (std_mps * std_mps);
  return ukf.update(residual, noise);
}

}  // namespace fleetmap
