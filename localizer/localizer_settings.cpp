#include "localizer/localizer_settings.hpp"

namespace fleetmap {

Status LocalizerSettings::validate() const {
  FLEETMAP_RETURN_IF_ERROR(ndt.validate());
  FLEETMAP_RETURN_IF_ERROR(voxel.validate());
  FLEETMAP_RETURN_IF_ERROR(window.validate());
  FLEETMAP_RETURN_IF_ERROR(relocalization.validate());
  if (detect_mismatch) FLEETMAP_RETURN_IF_ERROR(mismatch.validate());
  FLEETMAP_RETURN_IF_ERROR(gnss_multipath.validate());
  FLEETMAP_RETURN_IF_ERROR(imu_gate.validate());
  if (!(ndt_plus_plus_gnss_std_inflation > 0.0) || !(gnss_lockout_s > 0.0)) {
    return InvalidArgument("localizer: ndt_plus_plus_gnss_std_inflation and gnss_lockout_s must be > 0");
  }
  if (!(scan.min_range_m >= 0.0) || !(scan.max_range_m > scan.min_range_m) || !(scan.leaf_size_m > 0.0)) {
    return InvalidArgument("localizer: need 0 <= min_range < max_range and leaf_size > 0");
  }
  if (!(sweep_period_s > 0.0) || !(ndt_covariance_scale > 0.0) || !(wheel_std_mps > 0.0) ||
      !(nonholonomic_std_mps > 0.0) || !(gnss_std_inflation > 0.0) ||
      !(ndt_degenerate_eigen_ratio >= 0.0 && ndt_degenerate_eigen_ratio < 1.0) || !(ndt_degenerate_std_m >= 0.0) ||
      !(ndt_wheel_degenerate_std_m >= 0.0) || !(ndt_fine_only_max_std_m >= 0.0) ||
      !(ndt_fine_only_max_std_rad >= 0.0)) {
    return InvalidArgument("localizer: periods, noise scales and stds must be positive");
  }
  if (lost_after_scans < 1 || lost_retry_scans < 0 || recovery_retry_scans < 1 || !(lost_search_sigmas > 0.0) ||
      !(lost_max_radius_m >= 0.0) || lost_max_radius_m / relocalization.position_step_m > 20.0 ||
      !(recovery_score_margin > 0.0) || !(gnss_reset_score_ratio > 0.0)) {
    return InvalidArgument("localizer: recovery settings out of range (counts >= 1, radius <= 20 search steps)");
  }
  if (!T_base_imu.matrix().allFinite() || !T_base_lidar.matrix().allFinite() || !gnss_lever_arm_base_m.allFinite()) {
    return InvalidArgument("localizer: non-finite extrinsics");
  }
  return Status::Ok();
}

}  // namespace fleetmap
