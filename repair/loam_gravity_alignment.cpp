#include "repair/loam_gravity_alignment.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap {

Status LoamGravityConfig::validate() const {
  if (!enabled) return Status::Ok();
  if (!(gain > 0.0 && gain < 1.0)) return InvalidArgument("loam gravity alignment: gain must be in (0, 1)");
  if (!(std_rad > 0.0) || !(max_tilt_rad > 0.0)) {
    return InvalidArgument("loam gravity alignment: std_rad and max_tilt_rad must be > 0");
  }
  if (!(window_s > 0.0) || !(velocity_span_s > 0.0)) {
    return InvalidArgument("loam gravity alignment: window_s and velocity_span_s must be > 0");
  }
  if (!(gravity_mps2 > 0.0) || !(max_force_error_mps2 > 0.0)) {
    return InvalidArgument("loam gravity alignment: gravity_mps2 and max_force_error_mps2 must be > 0");
  }
  return Status::Ok();
}

LoamGravityAlignment::LoamGravityAlignment(LoamGravityConfig config, const Eigen::Isometry3d& T_lidar_imu)
    : config_(config), R_lidar_imu_(T_lidar_imu.linear()), p_lidar_imu_m_(T_lidar_imu.translation()) {}

void LoamGravityAlignment::reset() {
  poses_.clear();
  imu_.clear();
  T_odom_lmap_.setIdentity();
}

void LoamGravityAlignment::add_imu(const std::vector<ImuSample>& imu) {
  for (const ImuSample& s : imu) {
    if (!imu_.empty() && !(s.stamp_s > imu_.back().stamp_s)) continue;
    imu_.push_back(s);
  }
  // Samples older than every pose can never be rotated into lmap; before
  // the first pose keep a window's worth.
  const double horizon = !poses_.empty() ? poses_.front().stamp_s
                         : imu_.empty()  ? 0.0
                                         : imu_.back().stamp_s - config_.window_s - config_.velocity_span_s;
  while (imu_.size() > 1 && imu_.front().stamp_s < horizon) imu_.pop_front();
}

bool LoamGravityAlignment::pose_at(double t_s, Eigen::Quaterniond& q, Eigen::Vector3d& p) const {
  if (poses_.size() < 2 || t_s < poses_.front().stamp_s || t_s > poses_.back().stamp_s) return false;
  const auto later = std::lower_bound(poses_.begin(), poses_.end(), t_s,
                                      [](const StampedPose& a, double t) { return a.stamp_s < t; });
  if (later == poses_.begin()) {
    q = later->q_lmap_lidar;
    p = later->p_lmap_lidar_m;
    return true;
  }
  const StampedPose& a = *(later - 1);
  const StampedPose& b = *later;
  const double u = (t_s - a.stamp_s) / (b.stamp_s - a.stamp_s);
  q = a.q_lmap_lidar.slerp(u, b.q_lmap_lidar);
  p = (1.0 - u) * a.p_lmap_lidar_m + u * b.p_lmap_lidar_m;
  return true;
}

bool LoamGravityAlignment::imu_velocity_at(double t_s, Eigen::Vector3d& v_lmap_mps) const {
  const double h = 0.5 * config_.velocity_span_s;
  Eigen::Quaterniond q0, q1;
  Eigen::Vector3d p0, p1;
  if (!pose_at(t_s - h, q0, p0) || !pose_at(t_s + h, q1, p1)) return false;
  // The IMU's own point, not the lidar's: in a turn they move differently.
  v_lmap_mps = ((p1 + q1 * p_lidar_imu_m_) - (p0 + q0 * p_lidar_imu_m_)) / config_.velocity_span_s;
  return true;
}

std::optional<GravityMeasurement> LoamGravityAlignment::measure() const {
  if (!config_.enabled || poses_.size() < 2 || imu_.empty()) return std::nullopt;
  GravityMeasurement m;
  m.window_end_s = poses_.back().stamp_s - 0.5 * config_.velocity_span_s;
  m.window_begin_s = m.window_end_s - config_.window_s;
  Eigen::Vector3d v_begin, v_end;
  if (!imu_velocity_at(m.window_begin_s, v_begin) || !imu_velocity_at(m.window_end_s, v_end)) return std::nullopt;
  Eigen::Vector3d force_sum = Eigen::Vector3d::Zero();
  const auto first = std::lower_bound(imu_.begin(), imu_.end(), m.window_begin_s,
                                      [](const ImuSample& s, double t) { return s.stamp_s < t; });
  double first_s = 0.0, last_s = 0.0, max_gap_s = 0.0;
  for (auto it = first; it != imu_.end() && it->stamp_s <= m.window_end_s; ++it) {
    Eigen::Quaterniond q;
    Eigen::Vector3d p;
    if (!pose_at(it->stamp_s, q, p)) continue;
    if (m.samples == 0) first_s = it->stamp_s;
    if (m.samples > 0) max_gap_s = std::max(max_gap_s, it->stamp_s - last_s);
    last_s = it->stamp_s;
    force_sum += q * (R_lidar_imu_ * it->linear_acceleration_mps2);
    ++m.samples;
  }
  // The mean must cover the window the velocities bound: a gap would weigh
  // one part of it more than A does.
  const double allowed_gap_s = 0.1 * config_.window_s;
  if (m.samples < 2 || first_s - m.window_begin_s > allowed_gap_s || m.window_end_s - last_s > allowed_gap_s ||
      max_gap_s > allowed_gap_s) {
    return std::nullopt;
  }
  const Eigen::Vector3d mean_force = force_sum / m.samples;
  const Eigen::Vector3d mean_acceleration = (v_end - v_begin) / (m.window_end_s - m.window_begin_s);
  const Eigen::Vector3d reaction = mean_force - mean_acceleration;
  m.force_error_mps2 = reaction.norm() - config_.gravity_mps2;
  if (!(std::abs(m.force_error_mps2) <= config_.max_force_error_mps2)) return std::nullopt;
  m.up_lmap = reaction.normalized();
  return m;
}

GravityUpdate LoamGravityAlignment::update(double stamp_s, const Eigen::Isometry3d& T_lmap_lidar) {
  GravityUpdate out;
  if (!config_.enabled) return out;
  if (poses_.empty() || stamp_s > poses_.back().stamp_s) {
    poses_.push_back({stamp_s, Eigen::Quaterniond(T_lmap_lidar.linear()).normalized(), T_lmap_lidar.translation()});
  }
  // A window and a velocity span behind the newest pose, one sweep more.
  const double keep_s = config_.window_s + 1.5 * config_.velocity_span_s;
  while (poses_.size() > 2 && poses_[1].stamp_s < stamp_s - keep_s) poses_.pop_front();

  out.measurement = measure();
  if (!out.measurement) return out;
  const Eigen::Vector3d up_odom = T_odom_lmap_.linear() * out.measurement->up_lmap;
  // The rotation about a horizontal axis that takes the measured up onto +z.
  const Eigen::Vector3d axis = up_odom.cross(Eigen::Vector3d::UnitZ());
  const double sin_angle = axis.norm();
  const double angle = std::atan2(sin_angle, up_odom.z());
  out.tilt_rad = sin_angle > 1e-12 ? Eigen::Vector3d(axis * (angle / sin_angle)) : Eigen::Vector3d::Zero();
  if (!(angle <= config_.max_tilt_rad)) return out;
  const double u = angle / config_.std_rad;
  out.robust_weight = 1.0 / (1.0 + u * u);
  const Eigen::Vector3d step = config_.gain * out.robust_weight * out.tilt_rad;
  const double step_angle = step.norm();
  if (step_angle > 0.0) {
    // About the sensor's current position in odom: the output stays put.
    const Eigen::Matrix3d R = Eigen::AngleAxisd(step_angle, step / step_angle).toRotationMatrix();
    const Eigen::Vector3d pivot = T_odom_lmap_ * T_lmap_lidar.translation();
    Eigen::Isometry3d turn = Eigen::Isometry3d::Identity();
    turn.linear() = R;
    turn.translation() = pivot - R * pivot;
    T_odom_lmap_ = turn * T_odom_lmap_;
    T_odom_lmap_.linear() = Eigen::Quaterniond(T_odom_lmap_.linear()).normalized().toRotationMatrix();
  }
  out.applied = true;
  return out;
}

}  // namespace fleetmap
