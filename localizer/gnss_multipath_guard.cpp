#include "localizer/gnss_multipath_guard.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>

namespace fleetmap {

Status GnssMultipathSettings::validate() const {
  for (double v : {max_sigmas, jump_m, reference_tau_s, max_burst_s, max_step_gap_s}) {
    if (!(v > 0.0) || !std::isfinite(v)) return InvalidArgument("gnss multipath guard: settings must be finite and > 0");
  }
  return Status::Ok();
}

bool gnss_consistent_where_filter_is_sure(const Eigen::Vector2d& innovation_m,
                                          const Eigen::Matrix2d& innovation_covariance, double max_sigmas) {
  if (!innovation_m.allFinite() || !innovation_covariance.allFinite()) return false;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(0.5 * (innovation_covariance + innovation_covariance.transpose()));
  const double variance = eigen.eigenvalues()(0);  // ascending: the best-known direction first
  if (!(variance > 0.0)) return false;
  return std::abs(eigen.eigenvectors().col(0).dot(innovation_m)) <= max_sigmas * std::sqrt(variance);
}

namespace {

// Weight of a new sample in an average with time constant tau_s, the
// previous sample dt_s ago.
double blend_weight(double dt_s, double tau_s) { return 1.0 - std::exp(-std::max(dt_s, 0.0) / tau_s); }

}  // namespace

bool GnssMultipathGuard::accept(double stamp_s, const Eigen::Vector2d& innovation_m,
                                const Eigen::Matrix2d& innovation_covariance) {
  if (!innovation_m.allFinite() || !std::isfinite(stamp_s)) return false;
  if (burst_since_s_) {
    const double to_reference = (innovation_m - *reference_m_).norm();
    const double to_burst = (innovation_m - burst_level_m_).norm();
    const bool back = to_reference < 0.5 * settings_.jump_m;
    const bool stepped_back = to_burst > settings_.jump_m && to_reference < to_burst;
    if (!back && !stepped_back && stamp_s - *burst_since_s_ < settings_.max_burst_s) {
      burst_level_m_ += blend_weight(stamp_s - last_burst_fix_s_, settings_.reference_tau_s) * (innovation_m - burst_level_m_);
      last_burst_fix_s_ = stamp_s;
      return false;
    }
    // Over. The filter drifted while the fixes were skipped: the reference
    // starts again (no burst is judged until it averages a few fixes).
    reset();
  } else if (reference_m_ && stamp_s - last_taken_s_ > settings_.max_step_gap_s) {
    reset();  // an outage: the filter drifted meanwhile
  } else if (reference_fixes_ >= kMinReferenceFixes && (innovation_m - *reference_m_).norm() > settings_.jump_m) {
    burst_since_s_ = stamp_s;
    burst_level_m_ = innovation_m;
    last_burst_fix_s_ = stamp_s;
    return false;
  }
  if (!gnss_consistent_where_filter_is_sure(innovation_m, innovation_covariance, settings_.max_sigmas)) return false;
  take_into_reference(stamp_s, innovation_m);
  return true;
}

void GnssMultipathGuard::take_into_reference(double stamp_s, const Eigen::Vector2d& innovation_m) {
  if (!reference_m_) {
    reference_m_ = innovation_m;
    reference_fixes_ = 1;
  } else {
    ++reference_fixes_;
    const double w = std::max(blend_weight(stamp_s - last_taken_s_, settings_.reference_tau_s), 1.0 / reference_fixes_);
    *reference_m_ += w * (innovation_m - *reference_m_);
  }
  last_taken_s_ = stamp_s;
}

void GnssMultipathGuard::shift(const Eigen::Vector2d& filter_step_m) {
  if (reference_m_) *reference_m_ += filter_step_m;
  burst_level_m_ += filter_step_m;
}

void GnssMultipathGuard::reset() {
  reference_m_.reset();
  reference_fixes_ = 0;
  burst_since_s_.reset();
}

}  // namespace fleetmap
