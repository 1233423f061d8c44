// FilteredMethod: what the methods built on the error-state UKF (imu,
// ndt++, ndt++w) share. The filter starts at the first GNSS fix with a
// heading (tilt from gravity when the IMU allows), is propagated by every
// IMU sample (over a gap with the uncertainty the gap deserves), takes
// zero-velocity updates while the robot stands still, and is brought to
// each scan's reference time; the output is the filter's state.
//
// A method built on it says what a fix does to a running filter
// (fuse_gnss) and what a scan does (track_scan).
#pragma once

#include "localizer/methods/localization_method.hpp"

namespace fleetmap {

class FilteredMethod : public LocalizationMethod {
 public:
  Status on_imu(const ImuInBase& imu, double stamp_s, double previous_stamp_s, bool was_stationary) final;
  Status on_gnss(const GnssMeasurement& m, std::vector<PoseEstimate>& estimates) final;
  Result<bool> on_scan(const LidarScan& scan, PoseEstimate& out) final;

 protected:
  explicit FilteredMethod(const MethodParts& parts) : parts_(parts) {}

  // The filter was (re)initialized from a fix.
  virtual void on_filter_initialized() {}
  // A fix while the filter runs.
  virtual void fuse_gnss(const GnssMeasurement& m) = 0;
  // A scan, with the filter at out.stamp_s = scan.stamp_s + reference_offset_s;
  // `out` gets status, flags and match figures (the pose is the filter's).
  virtual void track_scan(const LidarScan& scan, double reference_offset_s, PoseEstimate& out) = 0;

  const MethodParts parts_;

 private:
  Status initialize_filter(const GnssMeasurement& m);
};

}  // namespace fleetmap
