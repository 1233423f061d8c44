// The paper's "GNSS" method: the receiver's fixes and heading as they come,
// one output per fix; scans are not used.
#pragma once

#include "localizer/methods/localization_method.hpp"

namespace fleetmap {

class GnssMethod final : public LocalizationMethod {
 public:
  explicit GnssMethod(const MethodParts& parts) : parts_(parts) {}

  Status on_gnss(const GnssMeasurement& m, std::vector<PoseEstimate>& estimates) override;
  Result<bool> on_scan(const LidarScan&, PoseEstimate&) override { return false; }

 private:
  MethodParts parts_;
};

}  // namespace fleetmap
