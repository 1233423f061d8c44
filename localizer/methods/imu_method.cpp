#include "localizer/methods/imu_method.hpp"

#include "localizer/ukf_measurements.hpp"

namespace fleetmap {

void ImuMethod::fuse_gnss(const GnssMeasurement& m) {
  if (!parts_.sensors.is_stationary()) return;
  update_gnss_position(parts_.filter, m.antenna_map_m, parts_.settings.gnss_lever_arm_base_m, m.horizontal_std_m,
                       m.vertical_std_m, false);
  if (m.yaw_rad) update_yaw(parts_.filter, *m.yaw_rad, m.yaw_std_rad);
}

void ImuMethod::track_scan(const LidarScan&, double, PoseEstimate& out) {
  out.status = parts_.sensors.is_stationary() ? LocalizerStatus::kTracking : LocalizerStatus::kDeadReckoning;
}

}  // namespace fleetmap
