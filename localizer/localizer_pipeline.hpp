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
// Each method is a unit of its own (localizer/methods/, one per method of
// localizer_method.hpp) over shared parts: the filter (ukf.hpp), the map
// side (map_matching.hpp), the mismatch hooks (mismatch_hooks.hpp), the
// GNSS guard (gnss_guarded_fusion.hpp) and recovery (filter_recovery.hpp).
// The Localizer checks each message, keeps the sensor history and hands the
// message to its method. Settings: localizer_settings.hpp.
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
#include "localizer/localizer_settings.hpp"
#include "localizer/map_matching.hpp"
#include "localizer/map_target_manager.hpp"
#include "localizer/methods/localization_method.hpp"
#include "localizer/mismatch_hooks.hpp"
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
  const TileMismatchMonitor* mismatch_monitor() const { return mismatch_ ? &mismatch_->monitor() : nullptr; }

  const LocalizerSettings& settings() const { return settings_; }
  // Filter state (methods with a UKF), for diagnostics and tests.
  const ErrorStateUkf& filter() const { return ukf_; }
  MapWindowStatus map_status() const;
  int resets() const;
  // IMU samples the gate took and refused so far.
  const ImuGateCounts& imu_gate_counts() const { return imu_gate_.counts(); }
  // Where the last on_scan call spent its time (benchmarks).
  const ScanStageTimes& last_scan_stage_times() const { return stage_times_; }

 private:
  Localizer(const LocalizerSettings& settings, const MapFrame& frame, TileSource* tiles);

  // Flags every output carries; marks the IMU rejections as reported.
  std::uint32_t common_flags(double stamp_s);

  LocalizerSettings settings_;
  MapFrame frame_;
  TileSource* tiles_;
  ImuToBase imu_to_base_;
  ImuSampleGate imu_gate_;
  std::size_t imu_rejected_reported_ = 0;  // gate rejections already flagged on an output
  SensorHistory sensors_;
  double last_scan_stamp_s_ = -1.0;
  ErrorStateUkf ukf_;
  ScanStageTimes stage_times_;  // of the scan being processed
  std::function<void(const MismatchReport&)> report_sink_;
  // Declared before map_ so it outlives the tile loader that feeds it.
  std::unique_ptr<MismatchHooks> mismatch_;
  std::unique_ptr<MapMatching> map_;
  std::unique_ptr<LocalizationMethod> method_;
  std::vector<PoseEstimate> estimates_;
};

}  // namespace fleetmap
