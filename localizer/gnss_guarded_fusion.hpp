// GnssGuardedFusion: ndt++'s GNSS policy, where the fix is the only
// position along a featureless street and so must not let multipath in.
// A fix enters the filter as a horizontal position with the receiver bias
// as a state, unless the multipath guard (gnss_multipath_guard.hpp) skips
// it; fixes the guard takes but the χ² gate keeps refusing for
// gnss_lockout_s widen the filter's position variance, since then the
// filter is sure of a wrong position (a match that pins it along a street
// it cannot see).
#pragma once

#include <optional>

#include "localizer/gnss_measurement.hpp"
#include "localizer/gnss_multipath_guard.hpp"
#include "localizer/localizer_settings.hpp"
#include "localizer/ukf.hpp"

namespace fleetmap {

class GnssGuardedFusion {
 public:
  explicit GnssGuardedFusion(const LocalizerSettings& settings)
      : settings_(settings), guard_(settings.gnss_multipath) {}

  void fuse(ErrorStateUkf& filter, const GnssMeasurement& m);
  // The guard, whose reference follows the filter (FilterRecovery).
  GnssMultipathGuard& guard() { return guard_; }

 private:
  const LocalizerSettings& settings_;
  GnssMultipathGuard guard_;
  std::optional<double> gated_since_s_;  // first of the fixes the χ² gate refused in a row
};

}  // namespace fleetmap
