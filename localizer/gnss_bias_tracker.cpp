#include "localizer/gnss_bias_tracker.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap {

Status GnssBiasTrackerSettings::validate() const {
  const bool positive = initial_std_m > 0.0 && drift_m_per_sqrt_s >= 0.0 && gate_sigmas > 0.0 && min_gate_m >= 0.0 &&
                        usable_std_m > 0.0;
  const bool finite = std::isfinite(initial_std_m) && std::isfinite(drift_m_per_sqrt_s) && std::isfinite(gate_sigmas) &&
                      std::isfinite(min_gate_m) && std::isfinite(usable_std_m);
  if (!positive || !finite) return InvalidArgument("gnss bias tracker: stds, drift and gate must be finite and positive");
  return Status::Ok();
}

GnssBiasTracker::GnssBiasTracker(const GnssBiasTrackerSettings& settings)
    : settings_(settings), variance_m2_(settings.initial_std_m * settings.initial_std_m) {}

double GnssBiasTracker::std_m(double stamp_s) const {
  const double dt = stamp_s_ < 0.0 ? 0.0 : std::max(0.0, stamp_s - stamp_s_);
  return std::sqrt(variance_m2_ + settings_.drift_m_per_sqrt_s * settings_.drift_m_per_sqrt_s * dt);
}

bool GnssBiasTracker::observe(double stamp_s, const Eigen::Vector2d& measured_m, const Eigen::Vector2d& predicted_m,
                              double fix_std_m, double pose_std_m) {
  const double prior = std::pow(std_m(stamp_s), 2);
  const double noise = fix_std_m * fix_std_m + pose_std_m * pose_std_m;
  const Eigen::Vector2d innovation = measured_m - predicted_m - bias_m_;
  const double gate = std::max(settings_.min_gate_m, settings_.gate_sigmas * std::sqrt(prior + noise));
  if (!innovation.allFinite() || innovation.norm() > gate) return false;
  const double gain = prior / (prior + noise);
  bias_m_ += gain * innovation;
  variance_m2_ = (1.0 - gain) * prior;
  stamp_s_ = stamp_s;
  return true;
}

}  // namespace fleetmap
