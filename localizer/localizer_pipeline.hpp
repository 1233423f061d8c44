// Localizer: runs one of the methods of localizer_method.hpp on a
// time-ordered stream of sensor messages and emits PoseEstimates.
//
// One call per message (on_imu / on_gnss / on_wheel / on_scan), in stamp
// order, as a dataset replay or a robot's driver delivers them. Outputs are
// collected and taken with take_estimates(): one per lidar scan for every
// method that uses the filter or the map, one per GNSS fix for `gnss`.
//
// Nothing is given by hand: the pose starts from the first GNSS fix with a
// heading; NDT methods then relocalize around it (relocalizer.hpp). A GNSS
// outage, a missing tile or dropped scans never end a run: the localizer
// keeps going on the sensors it still has, says so in the status and flags,
// and recovers when they return.
//
// Map tiles come through a TileSource (store-backed or the HTTP client's),
// injected by the caller; the localizer keeps only a window of them.
//
// Thread safety: one thread feeds a Localizer; its tile loading runs on a
// worker thread of its own.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "localizer/divergence_detector.hpp"
#include "localizer/gnss_measurement.hpp"
#include "localizer/gnss_multipath_guard.hpp"
#include "localizer/imu_frame.hpp"
#include "localizer/imu_sample_gate.hpp"
#include "localizer/localizer_method.hpp"
#include "localizer/map_target_manager.hpp"
#include "localizer/ndt_matcher.hpp"
#include "localizer/pose_estimate.hpp"
#include "localizer/relocalizer.hpp"
#include "localizer/scan_stage_times.hpp"
#include "localizer/sensor_data.hpp"
#include "localizer/tile_mismatch_monitor.hpp"
#include "localizer/ukf.hpp"
#include "mapserver/map_frame.hpp"
#include "mapserver/tile_source.hpp"

namespace fleetmap {

struct ScanFilterSettings {
  double min_range_m = 1.0;  // the robot's own body and very near clutter
  // The sensor's own limit (VLP-16: 100 m). The far returns are few, but on
  // a street lined by plain walls they are the only ones that see anything
  // along it (the buildings across the next junction): cutting them at 80 m
  // left a ~60 m stretch of the simulated loop with no along-track
  // information at all.
  double max_range_m = 100.0;
  double leaf_size_m = 0.6;  // voxel-grid downsampling of the source
  bool deskew = true;
};

struct LocalizerSettings {
  LocalizerMethod method = LocalizerMethod::kNdtPlusPlus;
  Eigen::Isometry3d T_base_imu = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_base_lidar = Eigen::Isometry3d::Identity();
  Eigen::Vector3d gnss_lever_arm_base_m = Eigen::Vector3d::Zero();
  double sweep_period_s = 0.1;

  UkfSettings ukf;
  // IMU samples beyond physical limits or jumping from their neighbours are
  // dropped before they reach the filter (imu_sample_gate.hpp).
  ImuGateSettings imu_gate;
  GnssConversionSettings gnss;
  NdtMatcherSettings ndt;
  // 1 m cells with 5 m and 2 m levels composed from them: coarse to fine
  // gives the ±1.5 m / ±15° basin at ≥ 10× PCL's speed (tools/bench/ndt_bench.cpp;
  // 4 m and 2 m lost 3 of 20 starts on the simulated street).
  NdtVoxelSettings voxel = NdtVoxelSettings::with_coarse_factors(1.0, {5, 2});
  MapWindowSettings window;
  ScanFilterSettings scan;
  RelocalizationSettings relocalization;
  DivergenceSettings divergence;
  // NDT+ resets at once on a jump (the paper's rule), each GNSS fix judged
  // alone.
  DivergenceSettings ndt_plus_divergence{0.0, 0.3, 1e9, 0.25, 1.0, 0.15, 5.0, 3.0, 10.0, 0.0, 1, 1};
  // NDT+ resets: first one match from the GNSS pose, kept when it scores
  // at least this fraction of the recent tracking score per point (a full
  // search only when it does not). After a reset that GNSS asked for, GNSS
  // alone cannot ask again for ndt_plus_gnss_holdoff_s: in a multipath burst
  // the fix stays metres off for many seconds, and resetting onto the map
  // every scan only repeats the same search (hysteresis).
  double ndt_plus_quick_reset_score_ratio = 0.9;
  double ndt_plus_gnss_holdoff_s = 10.0;

  // The Hessian covariance treats scan points as independent, which they are
  // not (neighbouring points see the same surface): it is scaled by this
  // factor and floored before it enters the filter.
  double ndt_covariance_scale = 50.0;
  double ndt_min_std_m = 0.01;
  double ndt_min_std_rad = 0.001;
  // Degeneracy-aware measurement noise (ndt_matcher.hpp,
  // ndt_translation_degeneracy; Zhang, Kaess & Singh 2016): translation
  // eigen-directions of the Hessian weaker than this fraction of the
  // strongest get at least ndt_degenerate_std_m of std along them, so the
  // filter carries its IMU and GNSS estimate along a featureless street
  // instead of a match pinned to its own prediction. ndt++: 3 m, the match
  // says next to nothing there (at 0.2 m its ten matches a second
  // outweighed GNSS, and a match that slid 2 m along sim800c2's street was
  // taken). ndt++w: 0.2 m, its wheel speed carries the filter along the
  // street and the match held at 0.2 m smooths it (seed 1: σx 0.003 m,
  // max 0.014 m; at 3 m 0.009 / 0.043 m). A recovery search corrects the
  // pose only across such directions.
  double ndt_degenerate_eigen_ratio = 0.05;
  double ndt_degenerate_std_m = 3.0;
  double ndt_wheel_degenerate_std_m = 0.2;
  double ndt_gate_nis = 200.0;  // χ²(6) gate against a single wild match; the detector handles the rest
  // Recovery (ndt++, ndt++w). Lost: this many scans in a row without a
  // usable match, then a search around the filter's own (IMU-propagated)
  // pose, lost_search_sigmas of its position std wide, at most
  // lost_max_radius_m, retried every lost_retry_scans until it succeeds.
  int lost_after_scans = 10;
  int lost_retry_scans = 5;
  double lost_search_sigmas = 3.0;
  double lost_max_radius_m = 6.0;
  // While the divergence alarm is up, a recovery search every this many scans.
  int recovery_retry_scans = 10;
  // A search winner replaces a usable current match only if it scores this
  // much better (prediction search), or at least this fraction of it (GNSS
  // search, when GNSS has disagreed for most of its window).
  double recovery_score_margin = 1.02;
  double gnss_reset_score_ratio = 0.95;
  // Wheel speed and the non-holonomic constraint (ndt++w).
  double wheel_std_mps = 0.05;
  double nonholonomic_std_mps = 0.05;
  // GNSS in the filter (ndt++, ndt++w): a position measurement with the
  // receiver's bias as a filter state, learnt wherever the map holds the
  // pose (the paper measured a steady −0.46 m). The reported std is
  // inflated because consecutive fixes are correlated (5 Hz, slow bias):
  // ndt++w, which has wheel speed, by gnss_std_inflation; ndt++, for which
  // GNSS is the only position along a featureless street, by
  // ndt_plus_plus_gnss_std_inflation (the paper's "GNSS data is still used
  // to avoid instabilities"; the "carry on with the rest of the
  // map, IMU and GNSS" where the map is broken). Height is left to the map.
  // In ndt++ a fix is skipped as multipath when its innovation steps away
  // or disagrees where the filter is sure (gnss_multipath_guard.hpp).
  double gnss_std_inflation = 3.0;
  double ndt_plus_plus_gnss_std_inflation = 1.5;
  double gnss_gate_nis = 16.0;
  GnssMultipathSettings gnss_multipath;
  // ndt++: fixes the guard takes but the gate refuses for this long widen
  // the filter's position variance (a filter sure of a wrong position).
  double gnss_lockout_s = 10.0;
  // Stationary detection (imu method): over the last window, gyro norm and
  // accelerometer spread below these bounds, for at least stationary_min_s.
  double stationary_window_s = 0.5;
  double stationary_gyro_radps = 0.02;
  double stationary_accel_std_mps2 = 0.05;
  double stationary_wheel_mps = 0.05;
  double stationary_min_s = 1.0;
  double gnss_outage_s = 1.0;
  double scan_gap_s = 0.25;
  std::size_t min_target_cells = 200;
  bool wait_for_tiles = true;  // replays: block on tile loads (deterministic output)
  // Map-mismatch detection (ndt++, ndt++w): tiles in view are judged after
  // each match (tile_mismatch_monitor.hpp); reports go to the report sink,
  // and tiles judged broken are left out of the match until they look
  // consistent again or a new version loads.
  bool detect_mismatch = false;
  bool exclude_broken_tiles = true;
  TileMismatchSettings mismatch;

  Status validate() const;
};

class Localizer {
 public:
  // `tiles` may be null for methods that do not use the map (gnss, imu); it
  // must outlive the Localizer. kInvalidArgument for bad settings,
  // kFailedPrecondition for a map method without tiles.
  static Result<std::unique_ptr<Localizer>> create(const LocalizerSettings& settings, const MapFrame& frame,
                                                   TileSource* tiles);
  ~Localizer();

  // Each returns an error only for malformed input (non-finite values);
  // run-time failures (no match, outage) become status and flags.
  Status on_imu(const ImuSample& sample);
  Status on_gnss(const GnssFix& fix);
  Status on_wheel(const WheelSpeed& wheel);
  Status on_scan(const LidarScan& scan);

  std::vector<PoseEstimate> take_estimates();

  // Where mismatch reports go (called on the thread that feeds the Localizer).
  void set_report_sink(std::function<void(const MismatchReport&)> sink) { report_sink_ = std::move(sink); }
  // Closes the open observation window (end of a run): its reports go to the sink.
  void finish_mismatch();
  // Null unless detect_mismatch is on for a filtered map method.
  const TileMismatchMonitor* mismatch_monitor() const { return mismatch_.get(); }

  const LocalizerSettings& settings() const { return settings_; }
  // Filter state (methods with a UKF), for diagnostics and tests.
  const ErrorStateUkf& filter() const { return ukf_; }
  MapWindowStatus map_status() const;
  int resets() const { return resets_; }
  // IMU samples the gate took and refused so far.
  const ImuGateCounts& imu_gate_counts() const { return imu_gate_.counts(); }
  // Where the last on_scan call spent its time (benchmarks).
  const ScanStageTimes& last_scan_stage_times() const { return stage_times_; }

 private:
  Localizer(const LocalizerSettings& settings, const MapFrame& frame, TileSource* tiles);

  bool uses_filter() const {
    return settings_.method != LocalizerMethod::kGnss && settings_.method != LocalizerMethod::kNdtPlus;
  }
  bool is_stationary() const;
  Status initialize_filter(const GnssMeasurement& m);
  Eigen::Isometry3d gnss_pose(const GnssMeasurement& m) const;
  // Points in the sensor frame at stamp_s + reference_offset_s (de-skewed
  // with the given sensor twist), range-filtered and downsampled.
  std::vector<Eigen::Vector3f> prepare_scan(const LidarScan& scan, const Eigen::Vector3d& linear_sensor_mps,
                                            const Eigen::Vector3d& angular_sensor_radps,
                                            double reference_offset_s) const;
  void on_scan_ndt_plus(const LidarScan& scan, PoseEstimate& out);
  void on_scan_filtered(const LidarScan& scan, double reference_offset_s, PoseEstimate& out);
  // `weak`: the match's translation degeneracy (ndt_translation_degeneracy).
  Eigen::Matrix<double, 6, 6> ndt_measurement_covariance(const NdtResult& match, const NdtDegeneracy& weak) const;
  std::optional<double> gnss_disagreement(const Eigen::Vector3d& position_m, double stamp_s) const;
  // ndt++: the fix into the filter unless it is multipath (see the settings).
  void fuse_gnss_ndt_plus_plus(const GnssMeasurement& m);
  std::shared_ptr<const NdtTarget> current_target(const Eigen::Vector3d& position_m);
  RelocalizationSettings search_around_filter() const;
  // relocalize() with its time added to stage_times_.relocalize_s.
  Result<RelocalizationResult> timed_relocalize(NdtMatcher& matcher, const NdtTarget& target,
                                                const std::vector<Eigen::Vector3f>& points_sensor,
                                                const Eigen::Isometry3d& T_base_sensor,
                                                const Eigen::Isometry3d& rough_T_map_base,
                                                const RelocalizationSettings& settings);
  // The scan points that do not fall (placed with T_map_sensor) on a tile
  // left out as broken: at the border of an excluded tile its points found
  // the neighbour's edge cells and pulled the match along the street
  // (sim800c2, 0.3 m/s of drift while "tracking"). `points` itself when
  // nothing is excluded; else a member buffer reused scan after scan.
  const std::vector<Eigen::Vector3f>& points_over_trusted_tiles(const std::vector<Eigen::Vector3f>& points,
                                                                const Eigen::Isometry3d& T_map_sensor);
  // on_point(point, state) for each point (sensor frame, placed with
  // T_map_sensor) with the map window's state of the tile it falls on.
  template <typename OnPoint>
  void for_each_point_with_tile_state(const std::vector<Eigen::Vector3f>& points, const Eigen::Isometry3d& T_map_sensor,
                                      OnPoint&& on_point) const;
  // Fraction of the points (sensor frame, placed with T_map_sensor) over
  // tiles resident in the map window and not excluded.
  double map_coverage(const std::vector<Eigen::Vector3f>& points, const Eigen::Isometry3d& T_map_sensor) const;
  // Puts the filter on a relocalized pose (position and attitude replaced,
  // their covariance and cross terms reset); false if the filter refused
  // it. keep_filter_along_weak_directions (searches around the filter):
  // once running, the position moves only across the directions the
  // winning match constrains.
  bool reset_filter_to(const RelocalizationResult& reloc, bool keep_filter_along_weak_directions);
  // Flags every output carries; marks the IMU rejections as reported.
  std::uint32_t common_flags(double stamp_s);
  void observe_mismatch(double stamp_s, const std::vector<Eigen::Vector3f>& points, double disagreement_m);
  void apply_mismatch_update(const MismatchUpdate& update);

  LocalizerSettings settings_;
  MapFrame frame_;
  TileSource* tiles_;
  ImuToBase imu_to_base_;
  ErrorStateUkf ukf_;
  std::unique_ptr<NdtMatcher> matcher_;
  // Declared before map_ so it outlives the tile loader that feeds it.
  std::unique_ptr<TileMismatchMonitor> mismatch_;
  std::function<void(const MismatchReport&)> report_sink_;
  std::unique_ptr<MapTargetManager> map_;
  DivergenceDetector detector_;

  std::optional<GnssMeasurement> last_gnss_;
  std::optional<double> last_wheel_mps_;
  ImuSampleGate imu_gate_;
  std::size_t imu_rejected_reported_ = 0;  // gate rejections already flagged on an output
  ImuInBase last_imu_;
  double last_imu_stamp_s_ = -1.0;
  std::deque<std::pair<double, ImuInBase>> imu_window_;
  double stationary_since_s_ = -1.0;
  double last_scan_stamp_s_ = -1.0;

  // NDT+ (no filter): the last matched pose and the motion since the one before.
  std::optional<Eigen::Isometry3d> ndt_plus_pose_;
  Eigen::Isometry3d ndt_plus_motion_ = Eigen::Isometry3d::Identity();
  double ndt_plus_motion_dt_s_ = 0.1;
  double ndt_plus_stamp_s_ = 0.0;
  double ndt_plus_reference_score_ = 0.0;  // running mean of tracking score per point (0: none yet)
  double ndt_plus_gnss_holdoff_until_s_ = -1.0;
  bool need_relocalization_ = true;
  bool initial_search_ = true;      // the first search, around a GNSS fix
  int lost_attempt_countdown_ = 0;  // scans until the next lost search
  int unusable_scans_ = 0;          // consecutive scans without a usable match
  int alarm_scans_ = 0;             // scans since the alarm rose
  bool just_reset_ = false;
  int resets_ = 0;
  GnssMultipathGuard gnss_multipath_;         // ndt++
  std::optional<double> gnss_gated_since_s_;  // ndt++: first of the fixes the χ² gate refused in a row

  std::vector<PoseEstimate> estimates_;
  std::vector<Eigen::Vector3f> trusted_points_;  // points_over_trusted_tiles' buffer
  mutable ScanStageTimes stage_times_;           // of the scan being processed (prepare_scan is const)
};

}  // namespace fleetmap
