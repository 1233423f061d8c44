// "NDT++W", beyond the paper: NDT++ plus wheel speed with an estimated
// scale and the non-holonomic constraint, GNSS fused with an estimated bias
// once the filter is on the map (the offset the paper measured but did not
// model), and low-validity tiles left out of the map window. Wheel speed
// carries the filter along a featureless street, so the match's weak
// directions keep a tight std (ndt_wheel_degenerate_std_m).
#pragma once

#include "localizer/methods/filtered_method.hpp"
#include "localizer/methods/filtered_ndt_tracker.hpp"

namespace fleetmap {

class NdtPlusPlusWheelMethod final : public FilteredMethod {
 public:
  explicit NdtPlusPlusWheelMethod(const MethodParts& parts)
      : FilteredMethod(parts), tracker_(parts, parts.settings.ndt_wheel_degenerate_std_m, nullptr) {}

  void on_wheel(double speed_mps) override;
  int resets() const override { return tracker_.resets(); }

 private:
  void on_filter_initialized() override { tracker_.restart(); }
  void fuse_gnss(const GnssMeasurement& m) override;
  void track_scan(const LidarScan& scan, double reference_offset_s, PoseEstimate& out) override {
    tracker_.track(scan, reference_offset_s, out);
  }

  FilteredNdtTracker tracker_;
};

}  // namespace fleetmap
