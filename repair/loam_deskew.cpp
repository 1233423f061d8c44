#include "repair/loam_deskew.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap {
namespace {

// Linearly interpolated gyro rate (lidar frame, bias removed) at absolute
// time t; held constant beyond the first/last sample. `imu` sorted by time.
Eigen::Vector3d rate_at(const std::vector<ImuSample>& imu, double t_s, const Eigen::Matrix3d& R_lidar_imu,
                        const Eigen::Vector3d& bias) {
  const auto later = std::lower_bound(imu.begin(), imu.end(), t_s,
                                      [](const ImuSample& s, double t) { return s.stamp_s < t; });
  Eigen::Vector3d w_imu;
  if (later == imu.begin()) {
    w_imu = later->angular_velocity_radps;
  } else if (later == imu.end()) {
    w_imu = imu.back().angular_velocity_radps;
  } else {
    const ImuSample& a = *(later - 1);
    const ImuSample& b = *later;
    const double span = b.stamp_s - a.stamp_s;
    const double u = span > 0.0 ? (t_s - a.stamp_s) / span : 0.0;
    w_imu = (1.0 - u) * a.angular_velocity_radps + u * b.angular_velocity_radps;
  }
  return R_lidar_imu * (w_imu - bias);
}

bool covers(const std::vector<ImuSample>& imu, double t0, double t1, double max_gap_s) {
  if (imu.empty()) return false;
  if (imu.front().stamp_s > t0 + max_gap_s || imu.back().stamp_s < t1 - max_gap_s) return false;
  for (std::size_t i = 1; i < imu.size(); ++i) {
    if (imu[i].stamp_s < imu[i - 1].stamp_s) return false;  // must be sorted
    if (imu[i].stamp_s > t0 && imu[i - 1].stamp_s < t1 && imu[i].stamp_s - imu[i - 1].stamp_s > 2.0 * max_gap_s) {
      return false;
    }
  }
  return true;
}

}  // namespace

Eigen::Matrix3d loam_so3_exp(const Eigen::Vector3d& omega_rad) {
  const double angle = omega_rad.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, omega_rad / angle).toRotationMatrix();
}

Eigen::Vector3d loam_so3_log(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

void SweepMotion::set_identity() {
  knots_.resize(1);
  knots_[0] = Knot{};
  velocity_mps_.setZero();
}

Status SweepMotion::set_constant_velocity(const Eigen::Isometry3d& T_start_end, double duration_s) {
  if (!(duration_s > 0.0)) return InvalidArgument("sweep motion: duration must be positive");
  duration_s_ = duration_s;
  knots_.resize(1);
  knots_[0] = Knot{};
  knots_[0].omega_radps = loam_so3_log(T_start_end.linear()) / duration_s;
  velocity_mps_ = T_start_end.translation() / duration_s;
  return Status::Ok();
}

Status SweepMotion::set_from_imu(const std::vector<ImuSample>& imu, double sweep_stamp_s, double duration_s,
                                 const Eigen::Matrix3d& R_lidar_imu, const Eigen::Vector3d& velocity_start_mps,
                                 const Eigen::Vector3d& gyro_bias_radps, double max_gap_s) {
  if (!(duration_s > 0.0)) return InvalidArgument("sweep motion: duration must be positive");
  if (!covers(imu, sweep_stamp_s, sweep_stamp_s + duration_s, max_gap_s)) {
    return InvalidArgument("sweep motion: IMU samples do not cover the sweep (sorted, gaps <= 2 * max_gap_s)");
  }
  duration_s_ = duration_s;
  velocity_mps_ = velocity_start_mps;
  knots_.clear();
  knots_.push_back(Knot{});
  // Knots at 0, every sample inside the sweep; the rate over each interval
  // is the interpolated rate at its midpoint.
  const auto first_inside = std::upper_bound(imu.begin(), imu.end(), sweep_stamp_s,
                                             [](double t, const ImuSample& s) { return t < s.stamp_s; });
  for (auto it = first_inside; it != imu.end() && it->stamp_s < sweep_stamp_s + duration_s; ++it) {
    Knot k;
    k.t_s = it->stamp_s - sweep_stamp_s;
    knots_.push_back(k);
  }
  for (std::size_t i = 0; i < knots_.size(); ++i) {
    const double t_end = i + 1 < knots_.size() ? knots_[i + 1].t_s : duration_s;
    knots_[i].omega_radps =
        rate_at(imu, sweep_stamp_s + 0.5 * (knots_[i].t_s + t_end), R_lidar_imu, gyro_bias_radps);
    if (i + 1 < knots_.size()) {
      knots_[i + 1].q_start_t = (knots_[i].q_start_t *
                                 Eigen::Quaterniond(loam_so3_exp(knots_[i].omega_radps * (t_end - knots_[i].t_s))))
                                    .normalized();
    }
  }
  return Status::Ok();
}

Eigen::Matrix3d SweepMotion::rotation_at(double t_s) const {
  if (knots_.empty()) return Eigen::Matrix3d::Identity();
  const auto later = std::upper_bound(knots_.begin(), knots_.end(), t_s,
                                      [](double t, const Knot& k) { return t < k.t_s; });
  const Knot& k = later == knots_.begin() ? knots_.front() : *(later - 1);
  return k.q_start_t.toRotationMatrix() * loam_so3_exp(k.omega_radps * (t_s - k.t_s));
}

Eigen::Isometry3d SweepMotion::T_start_at(double t_s) const {
  const double t = std::clamp(t_s, 0.0, duration_s_);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = rotation_at(t);
  T.translation() = velocity_mps_ * t;
  return T;
}

Eigen::Vector3f SweepMotion::to_start(const Eigen::Vector3f& p_m, float t_s) const {
  const Eigen::Isometry3d T = T_start_at(static_cast<double>(t_s));
  return (T * p_m.cast<double>()).cast<float>();
}

Result<Eigen::Matrix3d> integrate_gyro(const std::vector<ImuSample>& imu, double t0_s, double t1_s,
                                       const Eigen::Matrix3d& R_lidar_imu, const Eigen::Vector3d& gyro_bias_radps,
                                       double max_gap_s) {
  if (!(t1_s >= t0_s)) return InvalidArgument("integrate_gyro: t1 must not precede t0");
  if (!covers(imu, t0_s, t1_s, max_gap_s)) return InvalidArgument("integrate_gyro: IMU samples do not cover the span");
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  double t = t0_s;
  auto it = std::upper_bound(imu.begin(), imu.end(), t0_s, [](double x, const ImuSample& s) { return x < s.stamp_s; });
  while (t < t1_s) {
    const double next = (it != imu.end() && it->stamp_s < t1_s) ? it->stamp_s : t1_s;
    const Eigen::Vector3d w = rate_at(imu, 0.5 * (t + next), R_lidar_imu, gyro_bias_radps);
    q = (q * Eigen::Quaterniond(loam_so3_exp(w * (next - t)))).normalized();
    t = next;
    if (it != imu.end()) ++it;
  }
  return q.toRotationMatrix();
}

void deskew_scan(const SweepMotion& motion, LidarScan& scan) {
  for (LidarPoint& p : scan.points) {
    const Eigen::Vector3f q = motion.to_start(Eigen::Vector3f(p.x_m, p.y_m, p.z_m), p.time_offset_s);
    p.x_m = q.x();
    p.y_m = q.y();
    p.z_m = q.z();
    p.time_offset_s = 0.0f;
  }
}

void deskew_features(const SweepMotion& motion, const std::vector<FeaturePoint>& features,
                     std::vector<Eigen::Vector3f>& out_m) {
  out_m.resize(features.size());
  for (std::size_t i = 0; i < features.size(); ++i) out_m[i] = motion.to_start(features[i].p_m, features[i].time_offset_s);
}

}  // namespace fleetmap
