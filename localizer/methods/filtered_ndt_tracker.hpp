// FilteredNdtTracker: the scan side shared by ndt++ and ndt++w. Each scan
// is matched against the map from the filter's prediction; the match
// enters the filter as a sensor-pose measurement with a degeneracy-aware
// covariance, judged first by the divergence detector. Recovery: a search
// around the filter at start-up and when lost (too many scans without a
// usable match), and while the divergence alarm is up a search around GNSS
// (when GNSS has disagreed) or around the prediction (when the match itself
// is suspect). With mismatch detection on, each tracked scan is judged by
// the tile monitor.
#pragma once

#include "localizer/divergence_detector.hpp"
#include "localizer/filter_recovery.hpp"
#include "localizer/methods/localization_method.hpp"

namespace fleetmap {

class FilteredNdtTracker {
 public:
  // degenerate_std_m: the least std of the match along a translation
  // direction its Hessian barely constrains (ndt_translation_degeneracy).
  // guard: the method's GNSS guard, kept in step with the filter's resets.
  FilteredNdtTracker(const MethodParts& parts, double degenerate_std_m, GnssMultipathGuard* guard);

  // The filter was (re)initialized from GNSS.
  void restart() { recovery_.restart(); }
  // One scan with the filter predicted to scan.stamp_s + reference_offset_s.
  void track(const LidarScan& scan, double reference_offset_s, PoseEstimate& out);
  // Waiting for a start-up or lost search to place the filter on the map.
  bool need_relocalization() const { return need_relocalization_; }
  int resets() const { return resets_; }

 private:
  // track() once; false (and nothing changed but `out` and the window's
  // position) when a settled judgement changed the tiles it had matched on.
  bool track_once(const LidarScan& scan, double reference_offset_s, PoseEstimate& out);
  // Settles the previous scan's overlapped judgement; true when its
  // verdicts changed the trusted tiles.
  bool settle_mismatch();
  // The match's covariance as the filter takes it (`weak`: its translation
  // degeneracy).
  Eigen::Matrix<double, 6, 6> measurement_covariance(const NdtResult& match, const NdtDegeneracy& weak) const;
  // The start-up or lost search around the filter's pose; `out` says how it went.
  void search_around_filter(const NdtTarget& target, const std::vector<Eigen::Vector3f>& points,
                            const Eigen::Isometry3d& T_pred, PoseEstimate& out);

  const MethodParts parts_;
  const double degenerate_std_m_;
  FilterRecovery recovery_;
  DivergenceDetector detector_;
  bool need_relocalization_ = true;
  int lost_attempt_countdown_ = 0;  // scans until the next lost search
  int unusable_scans_ = 0;          // consecutive scans without a usable match
  int alarm_scans_ = 0;             // scans since the alarm rose
  int resets_ = 0;
};

}  // namespace fleetmap
