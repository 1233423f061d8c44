// The paper's "NDT++": NDT matches correct a UKF that the IMU propagates
// between scans (FilteredNdtTracker), GNSS enters as a guarded horizontal
// position with its bias as a state (GnssGuardedFusion). Without wheel
// speed the match says next to nothing along a featureless street, so its
// weak directions get a wide std (ndt_degenerate_std_m) and GNSS carries
// the filter there.
#pragma once

#include "localizer/gnss_guarded_fusion.hpp"
#include "localizer/methods/filtered_method.hpp"
#include "localizer/methods/filtered_ndt_tracker.hpp"

namespace fleetmap {

class NdtPlusPlusMethod final : public FilteredMethod {
 public:
  explicit NdtPlusPlusMethod(const MethodParts& parts)
      : FilteredMethod(parts),
        gnss_(parts.settings),
        tracker_(parts, parts.settings.ndt_degenerate_std_m, &gnss_.guard()) {}

  int resets() const override { return tracker_.resets(); }

 private:
  void on_filter_initialized() override { tracker_.restart(); }
  void fuse_gnss(const GnssMeasurement& m) override { gnss_.fuse(parts_.filter, m); }
  void track_scan(const LidarScan& scan, double reference_offset_s, PoseEstimate& out) override {
    tracker_.track(scan, reference_offset_s, out);
  }

  GnssGuardedFusion gnss_;
  FilteredNdtTracker tracker_;
};

}  // namespace fleetmap
