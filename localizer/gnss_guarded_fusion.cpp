#include "localizer/gnss_guarded_fusion.hpp"

#include "localizer/ukf_measurements.hpp"

namespace fleetmap {
namespace {

// GNSS height is left to the map (the receiver's vertical error is a slow
// random process of decimetres, NDT holds the height to centimetres): a
// vertical std this large makes the fix a horizontal measurement.
constexpr double kHorizontalOnlyVerticalStdM = 100.0;

}  // namespace

void GnssGuardedFusion::fuse(ErrorStateUkf& filter, const GnssMeasurement& m) {
  const NavState& x = filter.state();
  const ErrorCovariance& P = filter.covariance();
  const double std_m = settings_.ndt_plus_plus_gnss_std_inflation * m.horizontal_std_m;
  const Eigen::Vector2d innovation = (x.position_m + x.q_map_base * settings_.gnss_lever_arm_base_m).head<2>() +
                                     x.gnss_bias_m - m.antenna_map_m.head<2>();
  // Position and bias both enter the prediction (the lever arm's attitude
  // term is millimetres and left out).
  constexpr int b = ErrorIndex::kGnssBias;
  Eigen::Matrix2d S = P.topLeftCorner<2, 2>() + P.block<2, 2>(b, b) + P.block<2, 2>(0, b) + P.block<2, 2>(b, 0);
  S += Eigen::Matrix2d::Identity() * std_m * std_m;
  if (!guard_.accept(m.stamp_s, innovation, S)) return;
  const auto fuse_fix = [&] {
    return update_gnss_position(filter, m.antenna_map_m, settings_.gnss_lever_arm_base_m, std_m,
                                kHorizontalOnlyVerticalStdM,
                                /*estimate_bias=*/true, settings_.gnss_gate_nis)
        .accepted;
  };
  if (fuse_fix()) {
    gated_since_s_.reset();
    return;
  }
  // The fixes agree with each other (the guard took them) yet all fail the
  // gate: the horizontal variance is widened by the disagreement so they
  // can pull the filter back.
  if (!gated_since_s_) gated_since_s_ = m.stamp_s;
  if (m.stamp_s - *gated_since_s_ < settings_.gnss_lockout_s) return;
  ErrorCovariance widened = filter.covariance();
  widened(0, 0) += innovation.x() * innovation.x();
  widened(1, 1) += innovation.y() * innovation.y();
  if (filter.reset(filter.state(), widened).ok() && fuse_fix()) gated_since_s_.reset();
  guard_.reset();
}

}  // namespace fleetmap
