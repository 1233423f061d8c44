// LoamMotionFilter: the IMU motion prior for LOAM's degenerate directions.
//
// Why. LOAM's registration is blind along a street whose only structure
// runs along it (one plain facade, flat ground): along-street information
// falls to ~0.3 % of normal and what little is left is biased towards "no
// motion" (ring-arc plane fits travel with the sensor), so the odometry
// stands still. Solution remapping (Zhang, Kaess & Singh, "On degeneracy of
// optimization-based state estimation problems", ICRA 2016) keeps a
// degenerate direction at the prior; the prior has to be worth keeping, so
// here it is the IMU's motion, not the last (already stalled) lidar motion.
//
// What. A 9-state Kalman filter in the odometry's lmap frame, in the manner
// of loosely coupled lidar-inertial odometry (LIO-SAM, Shan et al. 2020,
// keeps IMU biases estimated by the lidar; here a plain EKF does it):
//   x = [p (lidar position, m), v (its velocity, m/s), b (accelerometer bias,
//        imu frame, m/s^2)]
//   propagation per IMU sample: a = R_lmap_imu (f - b) + g_lmap, plus the
//   centripetal term w x (w x r) of the lidar's lever arm r from the IMU;
//   p += v dt + a dt^2 / 2, v += a dt, b a random walk;
//   measurement per registered sweep: LOAM's lidar position, but only along
//   the directions the sweep's registration constrains (eigenvectors of the
//   translational information, the Schur complement of rotation, above a
//   threshold), so a degenerate sweep never teaches the filter its stall.
// While LOAM is well conditioned the filter follows it and learns velocity
// and bias; in the directions it is not, the filter's IMU-propagated
// position is the remapping prior.
//
// Orientation is LOAM's (lidar at the previous sweep, gyro-predicted at the
// next, slerped per sample): roll/pitch errors leak gravity into the
// horizontal acceleration, which the bias state partly absorbs (a tilt and
// a horizontal bias are indistinguishable to an accelerometer).
//
// No allocation; one instance per odometry, not thread-safe.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct LoamMotionPriorConfig {
  bool enabled = false;
  // Process noise: accelerometer white noise (with model error: interpolated
  // orientation, gravity leak) and bias random walk.
  double accel_noise_mps2_sqrthz = 0.005;
  double accel_bias_walk_mps3_sqrthz = 5e-4;
  double initial_velocity_std_mps = 2.0;
  double initial_bias_std_mps2 = 0.05;
  // LOAM's position per sweep along a constrained direction.
  double position_std_m = 0.02;
  // Translational information per correspondence (m^-2 units of the
  // registration's normal matrix, rotation marginalised) a direction needs
  // to be measured. A street gives ~0.1, the uniform street 0.003 along it.
  double measured_eigenvalue = 0.02;
  // Registration eigen-directions below this take the filter's motion
  // instead of the lidar's (solution remapping to the IMU prior).
  double prior_eigenvalue = 0.02;
  // The prior is used only after the filter has followed LOAM this long
  // (velocity and bias have settled).
  double warmup_s = 10.0;
  // Along a direction the last sweep did not measure, accelerations below
  // this are taken as zero (the speed is held). Why: there the filter is
  // dead reckoning, and a roll/pitch error e of LOAM's attitude leaks g e
  // into the integrated acceleration; on /work/data/sim800s2's uniform
  // street LOAM's pitch wandered by ~0.1 deg, a 0.01-0.017 m/s^2 leak that
  // lost 34 m in 140 s. Real speed changes (braking, starting: ~0.5 m/s^2)
  // are well above the leak and still integrated. 0: off.
  double unmeasured_accel_deadband_mps2 = 0.05;

  Status validate() const;
};

class LoamMotionFilter {
 public:
  using Matrix9d = Eigen::Matrix<double, 9, 9>;

  LoamMotionFilter(const LoamMotionPriorConfig& config, const Eigen::Isometry3d& T_lidar_imu);

  // Starts at a position with unknown velocity and bias (means 0).
  void reset(double stamp_s, const Eigen::Vector3d& p_lmap_lidar_m);
  bool initialised() const { return initialised_; }

  // Propagates to stamp_s (> the filter's stamp) with the samples in
  // (stamp, stamp_s] (others ignored; zero-order hold between samples).
  // Lidar orientation in lmap is slerped from R0 (at the filter's stamp) to
  // R1 (at stamp_s); g_lmap is gravity (m/s^2, pointing down) in lmap.
  void propagate(const std::vector<ImuSample>& imu, double stamp_s, const Eigen::Matrix3d& R_lmap_lidar_0,
                 const Eigen::Matrix3d& R_lmap_lidar_1, const Eigen::Vector3d& g_lmap_mps2);

  // LOAM's lidar position at the filter's stamp, measured along the
  // eigenvectors of `translational_information` (3x3, per correspondence,
  // lmap axes) whose eigenvalue reaches config.measured_eigenvalue.
  // Returns the number of directions measured (0..3).
  int update_position(const Eigen::Vector3d& p_lmap_lidar_m, const Eigen::Matrix3d& translational_information);

  // The prior may be used (warm-up over, velocity settled).
  bool ready() const;

  double stamp_s() const { return stamp_s_; }
  const Eigen::Vector3d& position_m() const { return p_; }
  const Eigen::Vector3d& velocity_mps() const { return v_; }
  const Eigen::Vector3d& accel_bias_mps2() const { return b_; }
  const Matrix9d& covariance() const { return P_; }
  const LoamMotionPriorConfig& config() const { return config_; }

 private:
  void step(const ImuSample& sample, double dt_s, const Eigen::Matrix3d& R_lmap_lidar,
            const Eigen::Vector3d& g_lmap_mps2);

  LoamMotionPriorConfig config_;
  Eigen::Matrix3d R_lidar_imu_;
  Eigen::Vector3d r_imu_lidar_m_;  // the lidar's position in the imu frame (lever arm)
  // The weakest direction the last update could not measure (lmap, unit).
  bool has_unmeasured_ = false;
  Eigen::Vector3d unmeasured_direction_ = Eigen::Vector3d::Zero();
  bool initialised_ = false;
  double stamp_s_ = 0.0;
  double measured_since_s_ = -1.0;  // first stamp of the current run of updates
  Eigen::Vector3d p_ = Eigen::Vector3d::Zero(), v_ = Eigen::Vector3d::Zero(), b_ = Eigen::Vector3d::Zero();
  Matrix9d P_ = Matrix9d::Identity();
};

// Translational information of a 6x6 normal matrix over (rho, phi): the
// Schur complement H_tt - H_tr H_rr^-1 H_rt (rotation marginalised out), so
// that a direction counts as measured only if it is constrained whatever
// the rotation does.
Eigen::Matrix3d translational_information(const Eigen::Matrix<double, 6, 6>& H);

}  // namespace fleetmap
