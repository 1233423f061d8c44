// The robot's true motion along the world's delivery loop.
//
// Built in three steps, each chosen so that the IMU (which differentiates
// this motion twice) sees something physically plausible:
//  1. Path: the route polyline resampled every `path_sample_m` and smoothed
//     with a Gaussian along arc length (corners become clothoid-like), then
//     represented as a periodic uniform cubic B-spline: C2, so acceleration
//     and yaw rate are continuous.
//  2. Speed: a cruise speed (chosen so one lap takes `lap_time_target_s`,
//     within walking-to-cycling speeds), capped by the route's advisory limits
//     and by lateral acceleration in turns, zero at the route's stop points
//     (held for their stop durations) and at the start and end; then the
//     classic forward/backward pass with acceleration and braking limits,
//     time-parameterised, and v(t) smoothed with a Gaussian so acceleration
//     is continuous (jerk-limited) rather than piecewise constant.
//  3. Pose: x, y from the path at s(t); the base stands on the road, so z is
//     the world's (analytic) terrain height and the base's z axis is the
//     terrain normal there; yaw follows the path tangent.
// Velocities, accelerations and angular rates of any frame rigidly attached
// to base come from central differences of that pose function (h = 5 ms on a
// C2 function: error well below any MEMS noise floor).
//
// Thread safety: a built Trajectory is immutable; all queries are const and
// may run concurrently.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim {

struct TrajectoryConfig {
  // 0: one lap, or as many laps as `duration_s` needs. > 0: that many laps.
  int laps = 0;
  // 0: the laps' natural length. > 0: stop the run at this time (the robot
  // keeps looping if the laps would end earlier and `laps` is 0).
  double duration_s = 0.0;
  double lap_time_target_s = 800.0;   // picks the cruise speed (the paper's 800 s loop)
  double cruise_speed_mps = 0.0;      // > 0 overrides lap_time_target_s
  double min_cruise_speed_mps = 1.0;  // walking ...
  double max_cruise_speed_mps = 2.5;  // ... to cycling
  double max_accel_mps2 = 0.4;
  double max_decel_mps2 = 0.6;
  double max_lateral_accel_mps2 = 0.4;
  double speed_smoothing_s = 0.5;     // Gaussian sigma on v(t)
  double path_smoothing_m = 1.5;      // Gaussian sigma along the route
  double path_sample_m = 0.1;
  double start_dwell_s = 5.0;         // at rest before moving (IMU/GNSS initialisation)
  double end_dwell_s = 3.0;
  double table_dt_s = 0.01;           // s(t), v(t) table spacing
};

Status validate(const TrajectoryConfig& config);

// Kinematics of one frame F (rigidly attached to base) at one instant.
struct FrameKinematics {
  Eigen::Isometry3d T_map_frame = Eigen::Isometry3d::Identity();
  Eigen::Vector3d velocity_map_mps = Eigen::Vector3d::Zero();
  Eigen::Vector3d acceleration_map_mps2 = Eigen::Vector3d::Zero();  // gravity not included
  Eigen::Vector3d angular_velocity_frame_radps = Eigen::Vector3d::Zero();  // in F
};

class Trajectory {
 public:
  // kInvalidArgument for a bad config or a route with fewer than 3 waypoints.
  static Result<Trajectory> build(const World& world, const TrajectoryConfig& config);

  double duration_s() const { return duration_s_; }
  double lap_length_m() const { return lap_length_m_; }
  double lap_time_s() const { return lap_time_s_; }        // of one lap, stops included
  double cruise_speed_mps() const { return cruise_speed_mps_; }
  int laps() const { return laps_; }
  double distance_m() const;                               // driven until duration_s()

  // Distance travelled and speed along the path at t (clamped to [0, duration]).
  double distance_at(double t_s) const;
  double path_speed_at(double t_s) const;

  Eigen::Isometry3d T_map_base(double t_s) const;
  PoseStamped pose_at(double t_s) const;
  FrameKinematics kinematics(double t_s, const Eigen::Isometry3d& T_base_frame = Eigen::Isometry3d::Identity()) const;

  // Base poses at t = k / rate_hz for k = 0 .. while t <= duration.
  std::vector<PoseStamped> sample(double rate_hz) const;

 private:
  Trajectory() = default;
  Eigen::Vector2d path_position(double s_m) const;
  Eigen::Vector2d path_tangent(double s_m) const;  // d position / d s (not normalised)

  TerrainModel terrain_;  // copied from the world: the base stands on the road
  std::vector<Eigen::Vector2d> control_points_;  // periodic B-spline, spacing path_sample_m
  double sample_m_ = 0.1;
  double lap_length_m_ = 0.0;
  double lap_time_s_ = 0.0;
  double cruise_speed_mps_ = 0.0;
  int laps_ = 1;
  double duration_s_ = 0.0;
  double table_dt_s_ = 0.01;
  std::vector<double> s_table_m_;  // s(t_k)
  std::vector<double> v_table_mps_;  // v(t_k)
};

}  // namespace fleetmap::sim
