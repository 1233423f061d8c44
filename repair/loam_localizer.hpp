// LoamLocalizer: the paper's fifth localizer, "LOAM" (Li Qingqing et al.,
// Section III): lidar odometry and mapping (repair/loam_odometry.hpp) run on
// the robot's sensor stream, placed in the map frame once at the start from
// GNSS, then on its own. No map and no GNSS after the start: its error is
// the odometry's drift, which is what the comparison in Table I shows.
//
// Same calling convention as the map localizer (localizer_pipeline.hpp): one
// call per message in stamp order, PoseEstimates (one per lidar sweep, at the
// sweep's stamp) taken with take_estimates(), so trajectory_io writes them
// and `fleetmap eval` scores them like every other method.
//
// Frames. LOAM runs in an `odom` frame that is gravity aligned at the first
// sweep (roll and pitch from the accelerometer averaged over a short window,
// yaw 0, base at the origin) and kept level by the odometry's gravity
// alignment (loam_gravity_alignment.hpp; off with use_imu = false, which
// means no IMU at all). T_map_odom is then a rotation about the
// vertical and a translation (4 DoF), fixed once from GNSS:
//  - receiver mode (heading_alignment_distance_m == 0): the first fix with a
//    heading places the base (antenna minus lever arm) and gives the yaw;
//  - track mode (the default): the receiver's heading is biased (a few
//    tenths to a couple of degrees is common, and one degree of heading is
//    1.7 m of error per 100 m travelled), so the first estimates use the
//    receiver's heading (status kInitializing), and once the robot has
//    travelled heading_alignment_distance_m the horizontal track of the
//    odometry (antenna positions at the fix times) is fitted to the GNSS
//    track by a 2-D rigid least-squares fit (Umeyama 1991, no scale), with
//    fixes further than outlier_m from the first fit (multipath jumps)
//    dropped and the fit repeated. T_map_odom is replaced by the fit once
//    (that output is kRelocalized) and never touched again.
// After the start GNSS is ignored.
//
// Failures: a sweep that LOAM cannot register (too few features or
// correspondences) is reported at the constant-velocity prediction with
// kDeadReckoning and kFlagMatchFailed; after max_failed_sweeps in a row the
// odometry restarts at the predicted pose with an empty local map. Malformed
// input (non-finite values, stamps going backwards, points that do not fit
// the ring model) is refused with kInvalidArgument and changes no state.
//
// Uncertainty: LOAM has no covariance of its own; std_x/std_y/std_yaw are a
// drift model, the initial GNSS std plus drift_std_fraction of the distance
// travelled (and drift_yaw_std_rad_per_m for yaw), a planner's rule of thumb.
//
// Thread safety: one thread feeds a LoamLocalizer. The odometry's parallel
// loops run in a task arena of `threads` threads owned by the localizer.
#pragma once

#include <tbb/task_arena.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <deque>
#include <memory>
#include <optional>
#include <vector>

#include "localizer/gnss_measurement.hpp"
#include "localizer/imu_sample_gate.hpp"
#include "localizer/pose_estimate.hpp"
#include "localizer/sensor_data.hpp"
#include "mapserver/map_frame.hpp"
#include "repair/loam_odometry.hpp"
#include "repair/ring_model.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct LoamLocalizerSettings {
  // The odometry; its T_lidar_imu is derived from the extrinsics below.
  LoamOdometryConfig odometry;
  Eigen::Isometry3d T_base_lidar = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_base_imu = Eigen::Isometry3d::Identity();
  Eigen::Vector3d gnss_lever_arm_base_m = Eigen::Vector3d::Zero();
  GnssConversionSettings gnss;

  // Initial pose (see the header comment). 0 = the receiver's heading.
  double heading_alignment_distance_m = 30.0;
  int min_alignment_fixes = 20;
  double alignment_outlier_m = 1.0;
  // Roll and pitch: accelerometer mean over this window before the first
  // sweep, used only when its norm is within gravity_tolerance_mps2 of g
  // (the robot is not accelerating); else the odom frame starts level.
  double tilt_window_s = 1.0;
  double gravity_mps2 = 9.80665;
  double gravity_tolerance_mps2 = 0.3;

  int max_failed_sweeps = 5;
  // Gyro samples are kept this long behind the last sweep (the odometry
  // integrates them from the last sweep it registered).
  double imu_buffer_s = 1.0;
  // Drift model for the reported stds.
  double drift_std_fraction = 0.01;
  double drift_yaw_std_rad_per_m = 5e-5;
  // Threads of the odometry's parallel loops (0: TBB's default).
  int threads = 0;
  // The IMU motion prior of the odometry's degenerate directions
  // (loam_motion_prior.hpp; sets odometry.motion_prior.enabled). On here,
  // off in the bare odometry: over a whole run the filter has time to learn
  // velocity and accelerometer bias before a featureless street needs them.
  bool imu_motion_prior = true;
  // IMU samples beyond physical limits or jumping from their neighbours are
  // dropped before the tilt and the de-skew see them (imu_sample_gate.hpp).
  ImuGateSettings imu_gate;

  Status validate() const;
};

struct LoamLocalizerStats {
  std::size_t sweeps = 0;          // sweeps given to the odometry
  std::size_t registered = 0;      // ... that it registered
  std::size_t failed = 0;          // ... that it could not register
  int restarts = 0;                // odometry restarted after failures in a row
  bool heading_aligned = false;    // track fit done (or receiver mode anchored)
  std::size_t alignment_fixes = 0; // fixes the track fit kept
  double alignment_rms_m = 0.0;    // their residual RMS
  double alignment_yaw_change_rad = 0.0;  // fitted yaw minus the receiver's
  double distance_m = 0.0;         // travelled by the odometry's base
  double odometry_ms_sum = 0.0;    // LoamOdometry::process wall time, summed
};

class LoamLocalizer {
 public:
  // kInvalidArgument for bad settings or ring model.
  static Result<std::unique_ptr<LoamLocalizer>> create(RingModel ring_model, const LoamLocalizerSettings& settings,
                                                       const MapFrame& frame);
  ~LoamLocalizer();
  LoamLocalizer(const LoamLocalizer&) = delete;
  LoamLocalizer& operator=(const LoamLocalizer&) = delete;

  Status on_imu(const ImuSample& sample);
  Status on_gnss(const GnssFix& fix);
  Status on_scan(const LidarScan& scan);

  std::vector<PoseEstimate> take_estimates();

  const LoamLocalizerSettings& settings() const { return settings_; }
  const LoamLocalizerStats& stats() const { return stats_; }
  const ImuGateCounts& imu_gate_counts() const { return imu_gate_.counts(); }
  // The odometry's result for the last sweep it registered (diagnostics:
  // correspondence counts, degeneracy, stage times).
  const LoamResult& last_odometry_result() const { return last_result_; }
  // The odom frame in the map frame, once a fix has placed it.
  const std::optional<Eigen::Isometry3d>& T_map_odom() const { return T_map_odom_; }

 private:
  LoamLocalizer(LoamOdometry odometry, const LoamLocalizerSettings& settings, const MapFrame& frame);

  struct SweepPose {
    double stamp_s = 0.0;
    Eigen::Isometry3d T_odom_base = Eigen::Isometry3d::Identity();
  };
  struct AlignmentPair {
    Eigen::Vector3d antenna_odom_m, antenna_map_m;
  };

  Eigen::Matrix3d initial_tilt() const;
  void collect_imu(double t0_s, double t1_s);
  void anchor_pending_fixes();
  std::optional<Eigen::Isometry3d> odom_base_at(double stamp_s) const;
  void try_track_alignment();
  PoseEstimate make_estimate(double stamp_s, const Eigen::Isometry3d& T_odom_base) const;

  LoamLocalizerSettings settings_;
  MapFrame frame_;
  LoamOdometry odometry_;
  std::unique_ptr<tbb::task_arena> arena_;
  Eigen::Isometry3d T_lidar_base_;

  ImuSampleGate imu_gate_;
  std::deque<ImuSample> imu_;
  std::vector<ImuSample> imu_scratch_;  // the samples of one sweep, reused

  bool started_ = false;
  double last_scan_stamp_s_ = -1.0;
  // Last registered sweep (the prediction's base) and its motion.
  double last_registered_stamp_s_ = 0.0;
  Eigen::Isometry3d T_odom_lidar_last_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d last_step_ = Eigen::Isometry3d::Identity();  // T_prev_curr of the lidar
  double last_step_dt_s_ = 0.1;
  int failures_in_a_row_ = 0;
  bool restart_pending_ = false;
  std::deque<SweepPose> recent_;  // base poses of the last sweeps, for fix times

  // GNSS until the start is done.
  std::deque<GnssMeasurement> pending_fixes_;
  std::vector<AlignmentPair> alignment_;
  std::optional<Eigen::Isometry3d> T_map_odom_;
  double initial_std_m_ = 1.0, initial_yaw_std_rad_ = 0.05;
  double receiver_yaw_offset_rad_ = 0.0;  // yaw of T_map_odom from the receiver
  bool relocalized_pending_ = false;
  bool gnss_done_ = false;
  Eigen::Vector3d last_base_odom_m_ = Eigen::Vector3d::Zero();

  LoamLocalizerStats stats_;
  LoamResult last_result_;
  std::vector<PoseEstimate> estimates_;
};

}  // namespace fleetmap
