// GnssBiasTracker: the slowly varying offset of a GNSS receiver, learnt
// against a pose the localizer trusts more (NDT on a valid map).
//
// The paper measured a steady GNSS bias (−0.46 m in x on its robot) and
// names it as the limit of GNSS-based localization. While the map holds the
// pose, fix − pose is that bias plus noise; a small Kalman filter per
// horizontal axis (random-walk bias, Groves 2013 §14.3.2 uses the same
// first-order model for slowly varying GNSS errors) averages it without
// touching the pose. When the map can no longer hold the pose (a tile judged
// broken and left out, points removed, a scan-matching outage), the guard
// falls back on GNSS corrected by this bias instead of the raw fix, which is
// what keeps dead reckoning bounded to GNSS accuracy and not to the bias.
//
// Multipath: fixes further than gate_sigmas of the innovation std (at least
// min_gate_m) from the current estimate are not learnt from: a receiver near
// tall buildings jumps by metres for seconds, and those fixes are exactly
// the ones the estimate must not follow.
#pragma once

#include <Eigen/Core>

#include "storage/status.hpp"

namespace fleetmap {

struct GnssBiasTrackerSettings {
  double initial_std_m = 2.0;            // nothing known at the start
  double drift_m_per_sqrt_s = 0.03;      // random-walk density of the bias
  double gate_sigmas = 3.0;
  double min_gate_m = 0.6;
  // The estimate is usable once its std falls below this.
  double usable_std_m = 0.3;

  Status validate() const;
};

class GnssBiasTracker {
 public:
  explicit GnssBiasTracker(const GnssBiasTrackerSettings& settings = {});

  // One fix against the trusted pose: measured and predicted antenna
  // positions (map frame, horizontal), the fix's own std and the trusted
  // pose's std. Returns false when the fix was gated out (multipath).
  bool observe(double stamp_s, const Eigen::Vector2d& measured_m, const Eigen::Vector2d& predicted_m, double fix_std_m,
               double pose_std_m);

  // Bias = measured − true antenna position.
  const Eigen::Vector2d& bias_m() const { return bias_m_; }
  // Std of the bias estimate at stamp_s (it grows between observations).
  double std_m(double stamp_s) const;
  bool usable(double stamp_s) const { return std_m(stamp_s) <= settings_.usable_std_m; }

 private:
  GnssBiasTrackerSettings settings_;
  Eigen::Vector2d bias_m_ = Eigen::Vector2d::Zero();
  double variance_m2_;
  double stamp_s_ = -1.0;  // of the last observation (−1: none yet)
};

}  // namespace fleetmap
