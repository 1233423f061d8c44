// Sweep de-skew: a spinning lidar measures each point from a different pose
// during the sweep; LOAM (Zhang & Singh 2014, Section V-B, Eq. 4) re-projects
// every point to one instant by interpolating the sensor motion over the
// sweep with the point's own time. Here that instant is the sweep's stamp
// (its first point, localizer/sensor_data.hpp), so a de-skewed scan is in the
// lidar frame at stamp_s, the frame the odometry reports.
//
// SweepMotion is the lidar's pose over the sweep relative to its start,
// T_start_t for t in [0, duration]:
//  - constant velocity: rotation Exp(t/D * Log(R_start_end)) and translation
//    t/D * p_start_end (the paper's linear interpolation), from the previous
//    scan-to-scan estimate or from the odometry's own solution;
//  - IMU: the rotation integrated from the gyro (midpoint rule on the
//    linearly interpolated rate, body-frame right products), the
//    translation still from a velocity estimate. LOAM's IMU variant uses the
//    IMU the same way: rotation from the gyro, translation from the model.
//
// The object keeps its knot buffer, so re-filling it each scan does not
// allocate after warm-up. Thread safety: const methods may run concurrently.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/sensor_data.hpp"
#include "repair/loam_features.hpp"
#include "storage/status.hpp"

namespace fleetmap {

// Exp and Log on SO(3) (rotation vectors), as rotation matrices. Prefixed
// loam_ so that they do not clash with localizer/nav_state.hpp's quaternion
// so3_exp / so3_log when both headers are included in one translation unit.
Eigen::Matrix3d loam_so3_exp(const Eigen::Vector3d& omega_rad);
Eigen::Vector3d loam_so3_log(const Eigen::Matrix3d& R);

class SweepMotion {
 public:
  // No motion: de-skewing is the identity.
  void set_identity();

  // Constant velocity: T_start_end is the lidar pose at the end of the
  // sweep (time `duration_s` after its stamp) in the frame of its start.
  // kInvalidArgument for a non-positive duration.
  Status set_constant_velocity(const Eigen::Isometry3d& T_start_end, double duration_s);

  // Rotation from the gyro samples around [sweep_stamp_s, sweep_stamp_s +
  // duration_s], rotated into the lidar frame by R_lidar_imu, minus
  // `gyro_bias_radps` (imu frame); translation t * velocity_start_mps (the
  // lidar's velocity expressed in the start frame). kInvalidArgument when
  // no sample lies within `max_gap_s` of the sweep or the duration is not
  // positive.
  Status set_from_imu(const std::vector<ImuSample>& imu, double sweep_stamp_s, double duration_s,
                      const Eigen::Matrix3d& R_lidar_imu, const Eigen::Vector3d& velocity_start_mps,
                      const Eigen::Vector3d& gyro_bias_radps = Eigen::Vector3d::Zero(), double max_gap_s = 0.05);

  // Lidar pose at time offset t in the start frame (t clamped to [0, D]).
  Eigen::Isometry3d T_start_at(double t_s) const;
  Eigen::Isometry3d T_start_end() const { return T_start_at(duration_s_); }
  double duration_s() const { return duration_s_; }

  // A point measured at time offset t, in the start frame.
  Eigen::Vector3f to_start(const Eigen::Vector3f& p_m, float t_s) const;

 private:
  struct Knot {
    double t_s = 0.0;
    Eigen::Quaterniond q_start_t = Eigen::Quaterniond::Identity();  // at t_s
    Eigen::Vector3d omega_radps = Eigen::Vector3d::Zero();           // over [t_s, next t_s)
  };
  Eigen::Matrix3d rotation_at(double t_s) const;

  double duration_s_ = 0.1;
  Eigen::Vector3d velocity_mps_ = Eigen::Vector3d::Zero();
  std::vector<Knot> knots_;  // at least one, knots_[0].t_s = 0
};

// Rotation of the lidar between absolute times t0 and t1 (R_t0_t1) from
// gyro samples (imu frame), used to predict the next sweep's rotation.
// kInvalidArgument when the samples do not come within `max_gap_s` of the span.
Result<Eigen::Matrix3d> integrate_gyro(const std::vector<ImuSample>& imu, double t0_s, double t1_s,
                                       const Eigen::Matrix3d& R_lidar_imu,
                                       const Eigen::Vector3d& gyro_bias_radps = Eigen::Vector3d::Zero(),
                                       double max_gap_s = 0.05);

// De-skews in place: every point to the sweep's start frame, time offsets
// then set to 0.
void deskew_scan(const SweepMotion& motion, LidarScan& scan);

// De-skewed positions of feature points into `out_m` (resized, capacity kept).
void deskew_features(const SweepMotion& motion, const std::vector<FeaturePoint>& features,
                     std::vector<Eigen::Vector3f>& out_m);

}  // namespace fleetmap
