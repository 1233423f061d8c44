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
//  - a step: the innovation moves by more than jump_m from the reference,
//    the average of the innovations of the fixes taken over the last
//    reference_tau_s (near buildings white noise moves one fix by a few
//    decimetres, so a single fix as the reference starts bursts on noise
//    and ends real ones on it: on sim800s2 a noisy fix at 514.2 s started
//    one that the real 1.1 m jump 0.6 s later ended, and the burst's fixes
//    pulled the pose 0.78 m; the filter's own drift is centimetres per
//    fix). The burst lasts until the innovation comes back within
//    jump_m / 2 of the reference, or steps away from the burst's own level
//    towards the reference (the receiver's way back, when the filter
//    drifted meanwhile), or for at most max_burst_s: an offset that stays
//    longer is taken as the filter's own error, which the fixes must then
//    correct. After a burst, an outage or a reset the reference starts
//    again and starts no burst before it averages kMinReferenceFixes fixes;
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
  double reference_tau_s = 2.0; // shorter than the bias's drift, long enough to average 10 fixes at 5 Hz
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
  static constexpr int kMinReferenceFixes = 3;

  // The reference moves towards a taken fix's innovation, by 1/n while it
  // holds n < the fixes of reference_tau_s, then by the time constant.
  void take_into_reference(double stamp_s, const Eigen::Vector2d& innovation_m);

  GnssMultipathSettings settings_;
  std::optional<Eigen::Vector2d> reference_m_;
  int reference_fixes_ = 0;
  double last_taken_s_ = 0.0;
  std::optional<double> burst_since_s_;
  Eigen::Vector2d burst_level_m_ = Eigen::Vector2d::Zero();  // the burst's innovations, averaged
  double last_burst_fix_s_ = 0.0;
};

}  // namespace fleetmap
