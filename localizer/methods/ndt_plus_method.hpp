// The paper's "NDT+": NDT scan matching alone, no filter. Each scan is
// matched from a constant-velocity prediction of the last two matches;
// GNSS gives the initial pose and a reset when the divergence detector
// sees a jump ("resetting the NDT localization method when a sudden change
// in position or orientation estimation is detected"). A reset first tries
// one match from the GNSS pose and searches only when that match scores
// worse than the scene's typical fit; after a reset GNSS asked for, GNSS
// alone cannot ask again for ndt_plus_gnss_holdoff_s (a multipath burst
// would otherwise repeat the same search every scan).
#pragma once

#include <optional>

#include "localizer/divergence_detector.hpp"
#include "localizer/methods/localization_method.hpp"

namespace fleetmap {

class NdtPlusMethod final : public LocalizationMethod {
 public:
  explicit NdtPlusMethod(const MethodParts& parts) : parts_(parts), detector_(parts.settings.ndt_plus_divergence) {}

  // Fixes are used at the next scan (initial pose, reset).
  Status on_gnss(const GnssMeasurement&, std::vector<PoseEstimate>&) override { return Status::Ok(); }
  Result<bool> on_scan(const LidarScan& scan, PoseEstimate& out) override;
  int resets() const override { return resets_; }

 private:
  const MethodParts parts_;
  DivergenceDetector detector_;
  // The last matched pose and the motion since the one before.
  std::optional<Eigen::Isometry3d> pose_;
  Eigen::Isometry3d motion_ = Eigen::Isometry3d::Identity();
  double motion_dt_s_ = 0.1;
  double stamp_s_ = 0.0;
  double reference_score_ = 0.0;  // running mean of tracking score per point (0: none yet)
  double gnss_holdoff_until_s_ = -1.0;
  bool need_relocalization_ = true;
  int resets_ = 0;
};

}  // namespace fleetmap
