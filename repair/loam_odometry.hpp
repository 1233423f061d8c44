// LoamOdometry: lidar odometry in the manner of LOAM (Zhang & Singh, RSS
// 2014), one call per sweep (a config in, a result per scan out, modules held
// as members, as kiss-icp's pipeline does).
//
// Per sweep k:
//  1. features (loam_features.hpp) from the raw sweep;
//  2. prediction of T_prev_curr: constant velocity, its rotation replaced by
//     the integrated gyro when IMU samples cover the interval;
//  3. de-skew of the feature points to the sweep's start (loam_deskew.hpp),
//     with the IMU rotation and/or the predicted motion;
//  4. scan-to-scan (Section V-C/D): sharp points to lines through two edge
//     points of sweep k-1 on different nearby rings, flat points to planes
//     through three planar points of k-1 (two on one ring, one on a nearby
//     ring), kd-tree search, robust Gauss-Newton/LM on SE(3);
//  5. re-de-skew with the estimated motion, then scan-to-local-map (Section
//     VI): less-sharp/less-flat points against a sliding voxel-hash map of
//     earlier features; each correspondence is a PCA fit of the 5 nearest map
//     points (a line when one eigenvalue dominates, a plane when one is small
//     and the points lie on it);
//  6. the sweep's features, de-skewed with the final motion, join the map;
//  7. with IMU samples, the output's roll and pitch are levelled towards the
//     accelerometer's gravity (loam_gravity_alignment.hpp);
//  8. with config.motion_prior.enabled (and IMU samples), an IMU filter of
//     velocity and accelerometer bias (loam_motion_prior.hpp) follows LOAM
//     where it is well constrained, predicts each sweep's translation, and
//     in the registration's degenerate directions its motion replaces the
//     lidar's (Zhang, Kaess & Singh 2016's solution remapping with an IMU
//     prior): a street with structure only along it no longer stalls it.
//
// Poses: T_odom_lidar is the lidar at the sweep's stamp (its first point) in
// the odometry frame, which is the first sweep's lidar frame unless reset()
// placed it (e.g. level from the accelerometer and at a GNSS fix, as
// `fleetmap localize --method loam` does). Registration and the local map
// live in the frame `lmap`; odom = T_odom_lmap * lmap, the identity unless
// the gravity alignment is on.
//
// Allocation: the hot loops (correspondence search, residual accumulation,
// de-skew) use buffers kept across sweeps; only the map's new cells
// allocate. Search and accumulation run in parallel with TBB.
// Thread safety: one instance per stream; not thread-safe itself.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/sensor_data.hpp"
#include "repair/feature_voxel_map.hpp"
#include "repair/kd_tree.hpp"
#include "repair/loam_deskew.hpp"
#include "repair/loam_features.hpp"
#include "repair/loam_gravity_alignment.hpp"
#include "repair/loam_motion_prior.hpp"
#include "repair/loam_registration.hpp"
#include "repair/ring_model.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct LoamOdometryConfig {
  LoamFeatureConfig features;
  double sweep_duration_s = 0.1;
  bool deskew = true;
  // Use gyro samples for the prediction and the de-skew rotation when the
  // caller passes them (imu frame; T_lidar_imu rotates them into the lidar).
  bool use_imu = true;
  Eigen::Isometry3d T_lidar_imu = Eigen::Isometry3d::Identity();
  Eigen::Vector3d gyro_bias_radps = Eigen::Vector3d::Zero();

  // Scan-to-scan.
  int scan_to_scan_iterations = 12;
  double scan_to_scan_nearest_m = 1.0;       // first target point of a correspondence
  double scan_to_scan_neighbour_m = 2.5;     // the other points of its line / plane
  int scan_to_scan_ring_window = 2;          // "nearby ring": |ring difference| <= this

  // Scan-to-map.
  bool scan_to_map = true;
  int scan_to_map_iterations = 10;
  double map_cell_m = 1.0;           // voxel-hash cell (also the k-NN reach)
  double map_edge_spacing_m = 0.1;   // minimum spacing of map edge points
  // Of map planar points: wider than a sparse lidar's spacing along a ring,
  // so that a point's five map neighbours come from several rings and span
  // a patch of the plane instead of one ring's arc.
  double map_plane_spacing_m = 0.6;
  double map_radius_m = 80.0;        // cells further from the lidar are dropped
  double map_plane_fit_tolerance_m = 0.1;  // every neighbour within this of the fitted plane
  double map_line_eigen_ratio = 3.0;       // largest / middle eigenvalue for a line
  // Middle / largest eigenvalue a plane patch needs: five points along one
  // ring arc are a line whose fitted "normal" is set by noise, not geometry.
  double map_plane_min_spread_ratio = 0.05;
  // Smallest |z| of a map line's direction. Edges from vertical structure
  // (poles, building corners, trunks) only: horizontal "edges" are mostly
  // curbs and ledges at ring crossings, whose points straddle the step and
  // bias height and pitch (on /work/data/sim800, 60 s: pitch error 0.35 deg
  // with every line, 0.13 deg with vertical ones).
  double map_line_min_vertical = 0.7;

  RobustKernel kernel = RobustKernel::kCauchy;
  double kernel_scale_m = 0.1;
  double lm_lambda = 1e-3;
  // Per correspondence (see loam_registration.hpp). Well-conditioned
  // street scenes give about 0.1-0.2, a corridor along its axis < 0.015.
  double degeneracy_eigenvalue = 0.02;
  // Directions are dropped from the step (Zhang 2016's solution remapping,
  // kept at the prediction) only below this. With the increment about the
  // sensor (loam_registration.hpp) a street gives ~0.1 per correspondence
  // in every direction, a street whose only structure runs along it ~0.003
  // along its axis (/work/data/sim800, 490-610 s). Freezing that at the
  // prediction does not help there (the prediction is the last, already
  // locked, motion: 0.01 was tried and lost the same 110 m), so only
  // directions with next to no information are dropped. With the motion
  // prior on, directions below motion_prior.prior_eigenvalue take the IMU
  // filter's motion instead (see motion_prior).
  double degeneracy_remap_eigenvalue = 0.001;
  double converged_translation_m = 1e-4;
  double converged_rotation_rad = 1e-5;
  int min_correspondences = 30;

  // Roll and pitch of the output levelled towards the accelerometer's
  // gravity (needs use_imu, IMU samples with accelerations, and a reset()
  // pose whose frame has z up: see loam_gravity_alignment.hpp).
  LoamGravityConfig gravity;

  // The IMU motion prior for degenerate directions (needs use_imu and IMU
  // samples with accelerations). Off by default: it needs warmup_s of well
  // constrained sweeps to learn velocity and bias, which short stretches
  // (the repair engine's) do not give; the loam localizer turns it on.
  LoamMotionPriorConfig motion_prior;

  Status validate() const;
};

struct LoamResult {
  double stamp_s = 0.0;
  bool first_scan = false;
  Eigen::Isometry3d T_odom_lidar = Eigen::Isometry3d::Identity();  // at stamp_s
  Eigen::Isometry3d T_prev_curr = Eigen::Isometry3d::Identity();   // final estimate
  Eigen::Isometry3d T_sweep_start_end = Eigen::Isometry3d::Identity();  // motion used to de-skew
  bool imu_used = false;

  std::size_t sharp = 0, less_sharp = 0, flat = 0, less_flat = 0;
  int scan_to_scan_correspondences = 0;
  int scan_to_scan_iterations = 0;
  int scan_to_map_correspondences = 0;
  int scan_to_map_iterations = 0;
  // Of the final scan-to-map correspondences: planes facing up (the
  // ground, which alone fixes height), planes and lines.
  int scan_to_map_ground = 0, scan_to_map_planes = 0, scan_to_map_lines = 0;
  double ground_mean_residual_m = 0.0;  // mean |point-to-plane distance| of the ground ones
  // Smallest eigenvalue of the final normal matrix per correspondence, and
  // the number of directions below config.degeneracy_eigenvalue (0 = well
  // constrained). From scan-to-map when it ran, else scan-to-scan.
  double min_eigenvalue = 0.0;
  Vector6d weakest_direction = Vector6d::Zero();  // eigenvector of min_eigenvalue (rho, phi)
  int degenerate_directions = 0;
  bool degenerate() const { return degenerate_directions > 0; }
  // Gravity alignment (loam_gravity_alignment.hpp) of this sweep: whether
  // it turned the output, the tilt it measured (rotation vector taking the
  // measured up onto +z, = minus the odom attitude error) and the
  // correction T_odom_lmap after it.
  bool gravity_applied = false;
  Eigen::Vector3d gravity_tilt_rad = Eigen::Vector3d::Zero();
  Eigen::Isometry3d T_odom_lmap = Eigen::Isometry3d::Identity();
  // Motion prior (loam_motion_prior.hpp): whether the filter predicted
  // this sweep, how many registration directions took its motion (final
  // stage), how many directions LOAM's position then measured in it, and
  // its state after the update (lmap frame; bias in the imu frame).
  bool prior_used = false;
  int prior_directions = 0;
  int prior_measured_directions = 0;
  Eigen::Vector3d prior_velocity_mps = Eigen::Vector3d::Zero();
  Eigen::Vector3d prior_accel_bias_mps2 = Eigen::Vector3d::Zero();

  double features_ms = 0.0, scan_to_scan_ms = 0.0, scan_to_map_ms = 0.0, total_ms = 0.0;
};

class LoamOdometry {
 public:
  static Result<LoamOdometry> create(RingModel ring_model, LoamOdometryConfig config);

  // Forgets all state; the next sweep is placed at T_odom_lidar.
  void reset(const Eigen::Isometry3d& T_odom_lidar = Eigen::Isometry3d::Identity());

  // Processes one sweep. `imu` may be empty, or hold gyro samples covering
  // [previous stamp, stamp + sweep duration] (extra samples are ignored).
  // kInvalidArgument for a stamp not after the previous one or points that
  // do not fit the ring model; kFailedPrecondition when the sweep has too
  // few features or correspondences to register (the state is then left as
  // it was, so the caller may skip the sweep).
  Result<LoamResult> process(const LidarScan& scan, const std::vector<ImuSample>& imu = {});

  // The motion of the last accepted sweep, to de-skew its full point cloud
  // (deskew_scan) for mapping.
  const SweepMotion& last_sweep_motion() const { return motion_; }
  // The local map, in the lmap frame (see the header comment).
  const FeatureVoxelMap& edge_map() const { return edge_map_; }
  const FeatureVoxelMap& plane_map() const { return plane_map_; }
  const LoamOdometryConfig& config() const { return config_; }

 private:
  LoamOdometry(LoamFeatureExtractor extractor, LoamOdometryConfig config);

  bool set_sweep_motion(const Eigen::Isometry3d& T_prev_curr, double dt_s, double stamp_s,
                        const std::vector<ImuSample>& imu);
  Status register_sweep(double stamp_s, double dt, const std::vector<ImuSample>& imu,
                        Eigen::Isometry3d& T_prev_curr, LoamResult& result);
  void rebuild_from_first_sweep(const Eigen::Isometry3d& T_first_second, double dt);
  SolveStep scan_to_scan(Eigen::Isometry3d& T_prev_curr, LoamResult& result);
  Eigen::Vector3d gravity_lmap() const;
  SolveStep scan_to_map(Eigen::Isometry3d& T_lmap_curr, LoamResult& result);
  void find_scan_to_scan_correspondences(const Eigen::Isometry3d& T);
  void find_scan_to_map_correspondences(const Eigen::Isometry3d& T);
  void build_target();

  LoamFeatureExtractor extractor_;
  LoamOdometryConfig config_;
  LoamFeatures features_;
  SweepMotion motion_;
  FeatureVoxelMap edge_map_;
  FeatureVoxelMap plane_map_;
  LoamGravityAlignment gravity_;
  LoamMotionFilter motion_filter_;
  // This sweep's prior (lidar in lmap at its stamp), when the filter is ready.
  bool prior_active_ = false;
  Eigen::Isometry3d T_lmap_prior_ = Eigen::Isometry3d::Identity();
  // The final registration's normal matrix per correspondence, in lmap axes.
  Matrix6d final_information_lmap_ = Matrix6d::Zero();

  // Source points of the current sweep, de-skewed to its start.
  std::vector<Eigen::Vector3f> src_sharp_, src_flat_, src_less_sharp_, src_less_flat_;
  // The previous sweep's less-sharp / less-flat features in its start frame.
  KdTree3f target_edges_, target_planes_;
  std::vector<std::uint16_t> target_edge_rings_, target_plane_rings_;
  std::vector<LoamCorrespondence> correspondences_;

  // The first sweep, kept until the second gives the motion to de-skew it.
  LoamFeatures first_features_;
  std::vector<ImuSample> first_imu_;
  double first_stamp_s_ = 0.0;
  bool bootstrap_pending_ = false;

  bool initialised_ = false;
  double last_stamp_s_ = 0.0;
  Eigen::Isometry3d T_lmap_prev_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_lmap_initial_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d last_T_prev_curr_ = Eigen::Isometry3d::Identity();
  double last_dt_s_ = 0.1;
};

}  // namespace fleetmap
