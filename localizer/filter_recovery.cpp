#include "localizer/filter_recovery.hpp"

#include <algorithm>
#include <cmath>

#include "localizer/ndt_matcher.hpp"
#include "localizer/se3.hpp"

namespace fleetmap {
namespace {

// Position variance after a relocalization: the winning match's (0.2 m).
constexpr double kRelocalizedPositionVariance = 0.04;

}  // namespace

void FilterRecovery::restart() {
  initial_search_ = true;
  if (guard_) guard_->reset();
}

RelocalizationSettings FilterRecovery::search_around(const ErrorStateUkf& filter) const {
  // The cost of a search grows with the square of its radius; the gyro
  // keeps the yaw uncertainty of a running filter small.
  RelocalizationSettings s = settings_.relocalization;
  const ErrorCovariance& P = filter.covariance();
  const double sigma_xy = std::sqrt(std::max(P(0, 0), P(1, 1)));
  const double sigma_yaw = std::sqrt(P(ErrorIndex::kOrientation + 2, ErrorIndex::kOrientation + 2));
  s.position_radius_m = std::clamp(settings_.lost_search_sigmas * sigma_xy, settings_.relocalization.position_radius_m,
                                   std::max(settings_.lost_max_radius_m, settings_.relocalization.position_radius_m));
  if (!initial_search_) {
    s.yaw_range_rad = std::min(settings_.relocalization.yaw_range_rad, settings_.lost_search_sigmas * sigma_yaw);
  }
  return s;
}

bool FilterRecovery::reset_filter_to(ErrorStateUkf& filter, const RelocalizationResult& reloc,
                                     bool keep_filter_along_weak_directions) {
  NavState reset = filter.state();
  reset.position_m = reloc.T_map_base.translation();
  ErrorCovariance P = filter.covariance();
  P.block<3, 3>(ErrorIndex::kVelocity, ErrorIndex::kVelocity) += Eigen::Matrix3d::Identity() * 0.04;
  // Cross terms with the replaced states no longer hold.
  P.block<kErrorStateDim, 3>(0, 0).setZero();
  P.block<3, kErrorStateDim>(0, 0).setZero();
  P.topLeftCorner<3, 3>() = Eigen::Matrix3d::Identity() * kRelocalizedPositionVariance;
  // Orientation: at start-up the filter's attitude is GNSS heading and a
  // gravity guess, so the match's replaces it whole. Once running, roll and
  // pitch are the filter's, held by gravity and every match before: a
  // recovery corrects a slide in position and heading, and one match in a
  // damaged part of the map can be tilted (a small tilt leaks gravity into
  // the velocity within seconds of dead reckoning).
  const int yaw = ErrorIndex::kOrientation + 2;
  if (initial_search_) {
    reset.q_map_base = Eigen::Quaterniond(reloc.T_map_base.linear());
    P.block<kErrorStateDim, 3>(0, ErrorIndex::kOrientation).setZero();
    P.block<3, kErrorStateDim>(ErrorIndex::kOrientation, 0).setZero();
    P.block<3, 3>(ErrorIndex::kOrientation, ErrorIndex::kOrientation) = Eigen::Matrix3d::Identity() * 1e-4;
  } else {
    if (keep_filter_along_weak_directions) {
      // Along a direction the winning match does not constrain (the length of
      // a plain street) any position scores alike, and a search around the
      // filter picks one by chance; the filter keeps its own estimate, and
      // its variance, along it.
      const NdtDegeneracy weak = ndt_translation_degeneracy(reloc.match.hessian, settings_.ndt_degenerate_eigen_ratio);
      const Eigen::Vector3d before_m = filter.state().position_m;
      const Eigen::Matrix3d P_before = filter.covariance().topLeftCorner<3, 3>();
      Eigen::Vector3d step_m = reset.position_m - before_m;
      for (int k = 0; k < weak.degenerate_dims; ++k) {
        const Eigen::Vector3d u = weak.eigenvectors.col(k);
        step_m -= u * u.dot(step_m);
        P.topLeftCorner<3, 3>() += (u.dot(P_before * u) - kRelocalizedPositionVariance) * u * u.transpose();
      }
      reset.position_m = before_m + step_m;
    }
    const double heading_change = yaw_of(Eigen::Quaterniond(reloc.T_map_base.linear())) - yaw_of(reset.q_map_base);
    reset.q_map_base = Eigen::AngleAxisd(heading_change, Eigen::Vector3d::UnitZ()) * reset.q_map_base;
    P.col(yaw).setZero();
    P.row(yaw).setZero();
    P(yaw, yaw) = 1e-4;
  }
  const Eigen::Vector2d step_m = (reset.position_m - filter.state().position_m).head<2>();
  if (!filter.reset(reset, P).ok()) return false;
  if (guard_) {
    if (initial_search_) {
      guard_->reset();
    } else {
      guard_->shift(step_m);
    }
  }
  initial_search_ = false;
  return true;
}

}  // namespace fleetmap
