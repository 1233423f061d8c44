// LocalizationMethod: one method of localizer_method.hpp as a unit of its
// own over the shared parts. The Localizer (localizer_pipeline.hpp) checks
// each message, keeps the latest reading of every sensor (SensorHistory),
// and hands the message to its method; the method decides what the message
// does to the estimate and, for a scan, fills the output.
//
// Shared parts a method is given (MethodParts): the settings, the sensor
// history, the filter (ukf.hpp), the map side (map_matching.hpp) and the
// mismatch hooks (mismatch_hooks.hpp). Parts a method owns when it needs
// them: a divergence detector, FilterRecovery (filter_recovery.hpp),
// GnssGuardedFusion (gnss_guarded_fusion.hpp), FilteredNdtTracker
// (methods/filtered_ndt_tracker.hpp). docs/design.md, "Adding a
// localization method", walks through adding one.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <memory>
#include <optional>
#include <vector>

#include "localizer/gnss_measurement.hpp"
#include "localizer/imu_frame.hpp"
#include "localizer/localizer_settings.hpp"
#include "localizer/map_matching.hpp"
#include "localizer/mismatch_hooks.hpp"
#include "localizer/pose_estimate.hpp"
#include "localizer/scan_stage_times.hpp"
#include "localizer/sensor_data.hpp"
#include "localizer/stationary_detector.hpp"
#include "localizer/ukf.hpp"

namespace fleetmap {

// The latest of each sensor, as the Localizer took it in.
struct SensorHistory {
  explicit SensorHistory(const StationaryBounds& bounds) : stationary(bounds) {}

  std::optional<GnssMeasurement> last_gnss;
  std::optional<double> last_wheel_mps;
  ImuInBase last_imu;              // base frame
  double last_imu_stamp_s = -1.0;  // -1: no IMU sample yet
  StationaryDetector stationary;

  bool is_stationary() const { return stationary.stationary_at(last_imu_stamp_s); }
};

// What a method works with; all outlive it.
struct MethodParts {
  const LocalizerSettings& settings;
  const SensorHistory& sensors;
  ErrorStateUkf& filter;
  ScanStageTimes& stage_times;  // of the scan being processed
  MapMatching* map;             // null for methods without the map
  MismatchHooks* mismatch;      // null unless detect_mismatch is on (ndt++, ndt++w)
};

// Which shared parts Localizer::create builds for a method.
struct MethodNeeds {
  bool map = false;                 // a tile source and MapMatching
  bool judges_tiles = false;        // MismatchHooks, when detect_mismatch is on
  bool skips_low_validity = false;  // the map window keeps window.min_validity (else every tile)
};
MethodNeeds method_needs(LocalizerMethod method);

class LocalizationMethod {
 public:
  virtual ~LocalizationMethod() = default;

  // An accepted IMU sample, after the history took it in. previous_stamp_s:
  // the sample before (-1 for the first); was_stationary: standing still
  // as of that sample.
  virtual Status on_imu(const ImuInBase& imu, double stamp_s, double previous_stamp_s, bool was_stationary) {
    (void)imu, (void)stamp_s, (void)previous_stamp_s, (void)was_stationary;
    return Status::Ok();
  }
  // A fix in the map frame, already the history's last_gnss. A method that
  // outputs per fix appends to `estimates` (the outputs not yet taken).
  virtual Status on_gnss(const GnssMeasurement& m, std::vector<PoseEstimate>& estimates) = 0;
  virtual void on_wheel(double speed_mps) { (void)speed_mps; }
  // `out` comes with the stamp and the common flags set; the method fills
  // the rest. True when `out` is an output (it is dropped while
  // kInitializing), false when this method says nothing for a scan.
  virtual Result<bool> on_scan(const LidarScan& scan, PoseEstimate& out) = 0;
  // Resets and recoveries so far.
  virtual int resets() const { return 0; }
};

// Null for kLoam, which runs in repair/ (repair/loam_localizer.hpp).
std::unique_ptr<LocalizationMethod> make_localization_method(LocalizerMethod method, const MethodParts& parts);

// Helpers the methods share.
// The base pose a fix implies: the antenna less the lever arm, level, with
// the receiver's heading (else the filter's, when it runs, else 0).
Eigen::Isometry3d gnss_base_pose(const GnssMeasurement& m, const Eigen::Vector3d& lever_arm_base_m,
                                 const ErrorStateUkf& filter);
// Horizontal distance from position_m to the last fix, less `bias` when
// given; nullopt without a fix in the last gnss_outage_s.
std::optional<double> gnss_disagreement(const SensorHistory& sensors, double gnss_outage_s,
                                        const Eigen::Vector3d& position_m, double stamp_s, const Eigen::Vector2d* bias);
// NdtResult's score per inlier.
inline double score_per_point(const NdtResult& match) {
  return match.score / std::max<double>(1.0, static_cast<double>(match.num_inliers));
}

}  // namespace fleetmap
