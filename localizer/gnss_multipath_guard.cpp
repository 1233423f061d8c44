#include "localizer/gnss_multipath_guard.hpp"

#include <cmath>

#include <Eigen/Eigenvalues>

namespace fleetmap {

Status GnssMultipathSettings::validate() const {
  for (double v : {max_sigmas, jump_m, max_burst_s, max_step_gap_s}) {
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

bool GnssMultipathGuard::accept(double stamp_s, const Eigen::Vector2d& innovation_m,
                                const Eigen::Matrix2d& innovation_covariance) {
  if (!innovation_m.allFinite() || !std::isfinite(stamp_s)) return false;
  const std::optional<Eigen::Vector2d> previous = last_seen_m_;
  last_seen_m_ = innovation_m;
  const bool comparable = last_taken_m_ && stamp_s - last_taken_s_ <= settings_.max_step_gap_s;
  if (burst_since_s_) {
    // Over when the fix comes back where it was before the burst, or steps
    // again (the filter may have moved meanwhile: the step is what shows).
    const bool back = last_taken_m_ && (innovation_m - *last_taken_m_).norm() < 0.5 * settings_.jump_m;
    const bool stepped = previous && (innovation_m - *previous).norm() > settings_.jump_m;
    if (!back && !stepped && stamp_s - *burst_since_s_ < settings_.max_burst_s) return false;
    burst_since_s_.reset();
  } else if (comparable && (innovation_m - *last_taken_m_).norm() > settings_.jump_m) {
    burst_since_s_ = stamp_s;
    return false;
  }
  if (!gnss_consistent_where_filter_is_sure(innovation_m, innovation_covariance, settings_.max_sigmas)) return false;
  last_taken_m_ = innovation_m;
  last_taken_s_ = stamp_s;
  return true;
}

void GnssMultipathGuard::shift(const Eigen::Vector2d& filter_step_m) {
  if (last_taken_m_) *last_taken_m_ += filter_step_m;
  if (last_seen_m_) *last_seen_m_ += filter_step_m;
}

void GnssMultipathGuard::reset() {
  last_taken_m_.reset();
  last_seen_m_.reset();
  burst_since_s_.reset();
}

}  // namespace fleetmap
