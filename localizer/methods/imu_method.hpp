// The paper's "IMU" method: dead reckoning on the filter, GNSS for the
// start and while the robot stands still (its "estimations when the robot
// movement is almost zero"); scans only get an output.
#pragma once

#include "localizer/methods/filtered_method.hpp"

namespace fleetmap {

class ImuMethod final : public FilteredMethod {
 public:
  explicit ImuMethod(const MethodParts& parts) : FilteredMethod(parts) {}

 private:
  void fuse_gnss(const GnssMeasurement& m) override;
  void track_scan(const LidarScan& scan, double reference_offset_s, PoseEstimate& out) override;
};

}  // namespace fleetmap
