// Gravity alignment of LOAM's roll and pitch.
//
// Lidar odometry observes roll and pitch only relative to its own local
// map, so their absolute error is a random walk that tilts the trajectory
// (0.5 deg of pitch is 0.9 m of height per 100 m and shows in every
// relative-pose error). The accelerometer measures the absolute up
// direction. Systems in the LOAM family tie the two with a complementary
// filter: LOAM's mapping blends its roll/pitch with the IMU's (weight 0.002
// per sweep, Zhang & Singh's loam_velodyne), LeGO-LOAM and LIO-SAM (Shan et
// al. 2018, 2020) with the IMU's attitude (LIO-SAM's imuRPYWeight = 0.01);
// the filter itself is Mahony et al.'s (IEEE TAC 2008), with the lidar in
// the place of the gyro.
//
// Where the correction is applied matters. Blending the registered pose
// (or, equivalently, adding a roll/pitch prior to the scan-to-map solve)
// is undone by the next sweep: the local map keeps its first points per
// cell (feature_voxel_map.hpp) and pulls every sweep back to its own
// attitude, so the correction only reaches the map as fast as the map is
// renewed. On /work/data/sim800 a prior of gain 0.01 in scan-to-map left
// the pitch error exactly as without it (-0.42 deg after 150 s). So the
// registration runs untouched in its local-map frame `lmap`, and the
// output frame `odom` is related to it by a rotation T_odom_lmap that the
// filter turns, a fraction `gain` per sweep, towards the accelerometer's
// up direction. It turns about the sensor's current position, so the
// output does not jump: the height already gained is kept, and only the
// motion from then on is levelled.
//
// The accelerometer does not read gravity alone: a delivery robot's
// accelerations (0.4 m/s^2 braking or in a turn, 2.3 deg of tilt if taken
// as gravity) are removed with the odometry's own trajectory. Over a
// window [t_a, t_b] of registered sweeps, in the lmap frame:
//     mean specific force  F = mean_i R_lmap_imu(t_i) f_i
//     mean acceleration    A = (v(t_b) - v(t_a)) / (t_b - t_a)
// with v the velocity of the IMU's own point (so the lever arm's
// centripetal part is included) from positions velocity_span_s apart.
// F - A is the reaction to gravity, +g along up. Windows whose |F - A| is
// not within max_force_error_mps2 of g (a bump, a bad velocity) are
// dropped; a Cauchy kernel of scale std_rad on the tilt lowers the gain of
// measurements far from the current attitude, and beyond max_tilt_rad they
// are ignored.
//
// Not estimated: the accelerometer's bias, which tilts the reference by
// bias / g (0.02 m/s^2 is 0.12 deg).
//
// Requirement: the odom frame's z axis must point up when the odometry is
// reset (the localizer starts it level from the accelerometer).
// Thread safety: one instance per odometry; not thread-safe.
#pragma once

#include <deque>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct LoamGravityConfig {
  bool enabled = true;
  double gain = 0.02;                           // per sweep, in (0, 1): time constant sweep / gain
  double std_rad = 0.0174532925199432958;       // 1 deg: Cauchy scale of the measured tilt
  double max_tilt_rad = 0.0872664625997164788;  // 5 deg: beyond, a measurement is ignored
  double window_s = 1.0;                        // averaging window of F and A
  double velocity_span_s = 0.3;                 // positions this far apart give v
  double gravity_mps2 = 9.80665;
  double max_force_error_mps2 = 0.3;  // | |F - A| - g | above: window dropped

  Status validate() const;
};

// The accelerometer's up direction over one window, in the lmap frame.
struct GravityMeasurement {
  Eigen::Vector3d up_lmap = Eigen::Vector3d::UnitZ();  // unit
  double window_begin_s = 0.0, window_end_s = 0.0;
  int samples = 0;
  double force_error_mps2 = 0.0;  // |F - A| - g
};

// What one update did.
struct GravityUpdate {
  bool applied = false;
  // The odom frame's tilt the measurement showed, before the update, as a
  // rotation vector (x, y; z = 0) taking the measured up onto +z: for a
  // small attitude error e of the odom frame this is -e.
  Eigen::Vector3d tilt_rad = Eigen::Vector3d::Zero();
  double robust_weight = 0.0;  // Cauchy weight of |tilt|
  std::optional<GravityMeasurement> measurement;
};

class LoamGravityAlignment {
 public:
  LoamGravityAlignment(LoamGravityConfig config, const Eigen::Isometry3d& T_lidar_imu);

  // Forgets samples and poses; T_odom_lmap back to the identity.
  void reset();

  // IMU samples in stamp order; calls may overlap (only samples newer than
  // the last one kept are taken).
  void add_imu(const std::vector<ImuSample>& imu);

  // After a sweep is registered: records its pose (lmap frame, at its
  // stamp, stamps increasing), measures gravity over the latest window and
  // turns T_odom_lmap towards it about the sensor's position.
  GravityUpdate update(double stamp_s, const Eigen::Isometry3d& T_lmap_lidar);

  // Gravity over the window ending velocity_span_s / 2 before the newest
  // pose; nullopt until poses and samples cover it, or when it fails the
  // specific-force gate.
  std::optional<GravityMeasurement> measure() const;

  const Eigen::Isometry3d& T_odom_lmap() const { return T_odom_lmap_; }
  const LoamGravityConfig& config() const { return config_; }

 private:
  struct StampedPose {
    double stamp_s;
    Eigen::Quaterniond q_lmap_lidar;
    Eigen::Vector3d p_lmap_lidar_m;
  };
  bool pose_at(double t_s, Eigen::Quaterniond& q, Eigen::Vector3d& p) const;
  bool imu_velocity_at(double t_s, Eigen::Vector3d& v_lmap_mps) const;

  LoamGravityConfig config_;
  Eigen::Matrix3d R_lidar_imu_;
  Eigen::Vector3d p_lidar_imu_m_;
  std::deque<StampedPose> poses_;
  std::deque<ImuSample> imu_;
  Eigen::Isometry3d T_odom_lmap_ = Eigen::Isometry3d::Identity();
};

}  // namespace fleetmap
