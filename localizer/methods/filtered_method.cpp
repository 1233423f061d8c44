#include "localizer/methods/filtered_method.hpp"

#include <algorithm>
#include <cmath>

#include "localizer/nav_state.hpp"
#include "localizer/ukf_measurements.hpp"

namespace fleetmap {

Status FilteredMethod::on_imu(const ImuInBase& imu, double stamp_s, double previous_stamp_s, bool was_stationary) {
  ErrorStateUkf& ukf = parts_.filter;
  if (!ukf.initialized()) return Status::Ok();
  Status st = ukf.predict(imu.angular_velocity_radps, imu.specific_force_mps2, stamp_s);
  if (st.code() == StatusCode::kOutOfRange) {
    // An IMU gap: jump over it with the uncertainty a gap deserves rather
    // than integrate a stale reading for seconds.
    NavState x = ukf.state();
    const double gap = stamp_s - x.stamp_s;
    x.stamp_s = stamp_s;
    x.position_m += x.velocity_mps * gap;
    ErrorCovariance P = ukf.covariance();
    for (int k = 0; k < 3; ++k) {
      P(ErrorIndex::kPosition + k, ErrorIndex::kPosition + k) += gap * gap;
      P(ErrorIndex::kVelocity + k, ErrorIndex::kVelocity + k) += 1.0;
      P(ErrorIndex::kOrientation + k, ErrorIndex::kOrientation + k) += 0.01 * gap;
    }
    FLEETMAP_RETURN_IF_ERROR(ukf.reset(x, P));
  } else if (!st.ok()) {
    return st;
  }
  // Zero-velocity updates at 10 Hz while standing still: the `imu` method's
  // "estimations when the robot movement is almost zero", and for every
  // filtered method the cheapest bias observation there is.
  const bool tick = std::floor(stamp_s * 10.0) != std::floor(previous_stamp_s * 10.0);
  if (was_stationary && tick) update_zero_velocity(ukf, 0.01);
  return Status::Ok();
}

Status FilteredMethod::initialize_filter(const GnssMeasurement& m) {
  const LocalizerSettings& settings = parts_.settings;
  const SensorHistory& sensors = parts_.sensors;
  NavState x;
  x.stamp_s = sensors.last_imu_stamp_s >= 0.0 ? sensors.last_imu_stamp_s : m.stamp_s;
  double roll = 0.0, pitch = 0.0;
  const bool stationary = sensors.is_stationary();
  if (!sensors.stationary.empty()) {
    // Tilt from gravity (valid when the robot is not accelerating).
    const Eigen::Vector3d f = sensors.stationary.mean_specific_force();
    if (std::abs(f.norm() - settings.ukf.gravity_mps2) < 0.3) {
      roll = std::atan2(f.y(), f.z());
      pitch = std::atan2(-f.x(), std::hypot(f.y(), f.z()));
    }
  }
  x.q_map_base = quaternion_from_rpy(roll, pitch, m.yaw_rad.value_or(0.0));
  x.position_m = m.antenna_map_m - x.q_map_base * settings.gnss_lever_arm_base_m;
  double speed_std = 0.05;
  if (!stationary) {
    const double speed = sensors.last_wheel_mps.value_or(0.0);
    x.velocity_mps = x.q_map_base * Eigen::Vector3d(speed, 0.0, 0.0);
    speed_std = sensors.last_wheel_mps ? 0.3 : 1.5;
  }
  ErrorCovariance P = ErrorCovariance::Zero();
  auto set = [&](int index, int size, double std) {
    for (int k = 0; k < size; ++k) P(index + k, index + k) = std * std;
  };
  set(ErrorIndex::kPosition, 2, 2.0 * m.horizontal_std_m + 0.5);
  P(2, 2) = std::pow(m.vertical_std_m + 0.5, 2);
  set(ErrorIndex::kVelocity, 3, speed_std);
  set(ErrorIndex::kOrientation, 2, 0.03);
  P(ErrorIndex::kOrientation + 2, ErrorIndex::kOrientation + 2) = std::pow(m.yaw_std_rad + 0.05, 2);
  set(ErrorIndex::kGyroBias, 3, 0.005);
  set(ErrorIndex::kAccelBias, 3, 0.1);
  set(ErrorIndex::kWheelScale, 1, 0.05);
  set(ErrorIndex::kGnssBias, 2, 1.0);
  on_filter_initialized();
  return parts_.filter.reset(x, P);
}

Status FilteredMethod::on_gnss(const GnssMeasurement& m, std::vector<PoseEstimate>&) {
  if (!parts_.filter.initialized()) {
    if (m.yaw_rad && parts_.sensors.last_imu_stamp_s >= 0.0) FLEETMAP_RETURN_IF_ERROR(initialize_filter(m));
    return Status::Ok();
  }
  fuse_gnss(m);
  return Status::Ok();
}

Result<bool> FilteredMethod::on_scan(const LidarScan& scan, PoseEstimate& out) {
  ErrorStateUkf& ukf = parts_.filter;
  if (!ukf.initialized()) return false;
  // The match is made at a reference time inside the sweep: where the
  // filter already is when the scan is delivered at the sweep's end (a
  // causal replay), else at the sweep's stamp, brought there with the
  // latest IMU reading.
  if (scan.stamp_s >= ukf.state().stamp_s) {
    const ImuInBase& imu = parts_.sensors.last_imu;
    Status st = ukf.predict(imu.angular_velocity_radps, imu.specific_force_mps2, scan.stamp_s);
    if (!st.ok() && st.code() != StatusCode::kOutOfRange) return st;
    out.stamp_s = scan.stamp_s;
  } else {
    out.stamp_s = std::min(ukf.state().stamp_s, scan.stamp_s + parts_.settings.sweep_period_s);
  }
  track_scan(scan, out.stamp_s - scan.stamp_s, out);
  const NavState& x = ukf.state();
  const ErrorCovariance& P = ukf.covariance();
  out.position_m = x.position_m;
  out.orientation = x.q_map_base;
  out.std_x_m = std::sqrt(P(0, 0));
  out.std_y_m = std::sqrt(P(1, 1));
  out.std_yaw_rad = std::sqrt(P(ErrorIndex::kOrientation + 2, ErrorIndex::kOrientation + 2));
  return true;
}

}  // namespace fleetmap
