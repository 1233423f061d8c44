#include "localizer/methods/gnss_method.hpp"

namespace fleetmap {

Status GnssMethod::on_gnss(const GnssMeasurement& m, std::vector<PoseEstimate>& estimates) {
  PoseEstimate e;
  e.stamp_s = m.stamp_s;
  const Eigen::Isometry3d T = gnss_base_pose(m, parts_.settings.gnss_lever_arm_base_m, parts_.filter);
  e.position_m = T.translation();
  e.orientation = Eigen::Quaterniond(T.linear());
  // A fix without heading keeps the heading of the output before it.
  if (!m.yaw_rad && !estimates.empty()) e.orientation = estimates.back().orientation;
  e.std_x_m = e.std_y_m = m.horizontal_std_m;
  e.std_yaw_rad = m.yaw_std_rad;
  e.status = LocalizerStatus::kTracking;
  estimates.push_back(e);
  return Status::Ok();
}

}  // namespace fleetmap
