// GnssMultipathGuard: decides, fix by fix, whether a GNSS fix may enter the
// filter, by its innovation (predicted − measured antenna position, with
// the receiver bias the filter has learnt).
//
// In a street canyon a receiver jumps by metres for seconds (reflected
// signals), in any direction. Where the map holds the pose in one
// direction only (a street lined by two plain walls: across it to
// centimetres, along it hardly at all) the fix is the filter's only
// along-street position, and a χ² gate on the whole innovation lets a jump
// along the street through, because the filter is unsure there. Two tests:
//  - a step: the innovation moves by more than jump_m from that of the
//    last fix taken (white noise moves it by a few decimetres, the filter's
//    own drift by centimetres per fix). The burst lasts until the
//    innovation comes back within jump_m / 2 of where it was or steps
//    again (the receiver's way back), or for at most max_burst_s: an offset
//    that stays longer is taken as the filter's own error, which the fixes
//    must then correct;
//  - the direction the filter knows best: the innovation along the
//    eigen-direction of least innovation variance beyond max_sigmas
//    standard deviations (a jump across the street).
// Either one skips the fix whole.
#pragma once

#include <optional>

#include <Eigen/Core>

#include "storage/status.hpp"

namespace fleetmap {

struct GnssMultipathSettings {
  double max_sigmas = 3.0;
  double jump_m = 1.0;          // the simulator's and the paper's receivers jump by 1-4 m
  double max_burst_s = 10.0;    // longer than the bursts (2-8 s in the simulated canyons)
  double max_step_gap_s = 1.0;  // fixes further apart are not compared (outage: the filter drifted meanwhile)

  Status validate() const;
};

// One test alone, for the direction the filter knows best.
bool gnss_consistent_where_filter_is_sure(const Eigen::Vector2d& innovation_m,
                                          const Eigen::Matrix2d& innovation_covariance, double max_sigmas);

class GnssMultipathGuard {
 public:
  explicit GnssMultipathGuard(const GnssMultipathSettings& settings = {}) : settings_(settings) {}

  // true: the fix may enter the filter. innovation_covariance is the 2×2
  // covariance of innovation_m (filter, bias and the fix's own noise).
  bool accept(double stamp_s, const Eigen::Vector2d& innovation_m, const Eigen::Matrix2d& innovation_covariance);
  // The filter was moved by filter_step_m (a relocalization): the
  // innovations seen so far move with it, so the fixes after it are still
  // compared with those before (a reset there took the next multipath fix
  // as the reference and then refused the clean ones for max_burst_s).
  void shift(const Eigen::Vector2d& filter_step_m);
  // A new start: nothing to compare with.
  void reset();
  bool in_burst() const { return burst_since_s_.has_value(); }

 private:
  GnssMultipathSettings settings_;
  std::optional<Eigen::Vector2d> last_taken_m_;
  std::optional<Eigen::Vector2d> last_seen_m_;  // of the last fix, taken or not
  double last_taken_s_ = 0.0;
  std::optional<double> burst_since_s_;
};

}  // namespace fleetmap
