// FreeSpaceSettings::validate: the limits every free-space setting must keep.
#include <cmath>

#include "localizer/free_space_checker.hpp"

namespace fleetmap {

Status FreeSpaceSettings::validate() const {
  if (!(resolution_m > 0.0) || !std::isfinite(resolution_m))
    return InvalidArgument("free space: resolution must be > 0");
  if (min_points_per_voxel == 0) return InvalidArgument("free space: min_points_per_voxel must be >= 1");
  if (!(stop_margin_m >= 0.0) || !(surface_clearance_m >= 0.0) || !(max_ray_length_m > stop_margin_m) ||
      !std::isfinite(max_ray_length_m) || !(max_stop_margin_m >= stop_margin_m)) {
    return InvalidArgument("free space: need margins >= 0 and a finite max_ray_length_m above the stop margin");
  }
  if (max_rays == 0) return InvalidArgument("free space: max_rays must be >= 1");
  if (!(ray_range_exponent >= 0.0 && ray_range_exponent <= 4.0)) {
    return InvalidArgument("free space: ray_range_exponent in [0, 4]");
  }
  if (region_grid < 1 || region_grid * region_grid > kMaxTileRegions) {
    return InvalidArgument("free space: region_grid in [1, 4]");
  }
  if (support_radius_voxels < 0 || support_radius_voxels > 3) {
    return InvalidArgument("free space: support_radius_voxels in [0, 3]");
  }
  if (!(edge_sparse_radius_m >= 0.0 && edge_sparse_radius_m <= 1.5 * resolution_m)) {
    return InvalidArgument("free space: edge_sparse_radius_m in [0, 1.5 * resolution_m] (the voxel block)");
  }
  if (!(side_tolerance_m >= 0.0 && side_tolerance_m <= point_clearance_m)) {
    return InvalidArgument("free space: side_tolerance_m in [0, point_clearance_m]");
  }
  if (support_scans < 1 || support_scans > 50) return InvalidArgument("free space: support_scans in [1, 50]");
  if (!(point_clearance_m > 0.0 && point_clearance_m <= resolution_m)) {
    return InvalidArgument("free space: point_clearance_m in (0, resolution_m]");
  }
  if (!(min_incidence_cos >= 0.0 && min_incidence_cos < 1.0) || !(planarity_ratio > 0.0 && planarity_ratio < 1.0)) {
    return InvalidArgument("free space: min_incidence_cos in [0, 1), planarity_ratio in (0, 1)");
  }
  if (!(coverage_column_m > 0.0) || !std::isfinite(coverage_column_m)) {
    return InvalidArgument("free space: coverage_column_m must be > 0");
  }
  if (!(survey_sample_reach_m > 0.0 && survey_sample_reach_m <= 10.0)) {
    return InvalidArgument("free space: survey_sample_reach_m must be in (0, 10] m");
  }
  if (!(survey_attitude_deg >= 0.0 && survey_attitude_deg <= 10.0)) {
    return InvalidArgument("free space: survey_attitude_deg must be in [0, 10] deg");
  }
  if (volume_min_points < 5 || !(volume_isotropy > 0.0) || !(volume_min_central_share >= 0.0)) {
    return InvalidArgument(
        "free space: volume_min_points >= 5 (a covariance), volume_isotropy > 0, "
        "volume_min_central_share >= 0");
  }
  if (!(edge_radius_m >= 0.0 && edge_radius_m <= resolution_m) ||
      !(edge_centroid_ratio > 0.0 && edge_centroid_ratio < 1.0) || edge_min_points == 0) {
    return InvalidArgument(
        "free space: edge_radius_m in [0, resolution_m], edge_centroid_ratio in (0, 1), edge_min_points >= 1");
  }
  return Status::Ok();
}

}  // namespace fleetmap
