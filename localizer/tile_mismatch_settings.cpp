// TileMismatchSettings::validate: the limits every mismatch setting must keep.
#include <cmath>

#include "localizer/tile_mismatch_monitor.hpp"

namespace fleetmap {

Status TileMismatchSettings::validate() const {
  FLEETMAP_RETURN_IF_ERROR(free_space.validate());
  if (robot_id.empty()) return InvalidArgument("mismatch: robot_id must not be empty");
  if (survey_lines < 1 || survey_lines > 64) return InvalidArgument("mismatch: survey_lines must be in [1, 64]");
  if (!(window_s > 0.0) || !std::isfinite(window_s) || !(max_range_m > 0.0) || !(inlier_gate_mahalanobis2 > 0.0)) {
    return InvalidArgument("mismatch: window, range and gate must be positive");
  }
  auto ratio_ok = [](double lo, double hi) { return lo >= 0.0 && lo <= hi && hi <= 1.0; };
  if (!ratio_ok(suspect_unexplained, broken_unexplained) || !ratio_ok(suspect_violation, broken_violation)) {
    return InvalidArgument("mismatch: need 0 <= suspect <= broken <= 1 thresholds");
  }
  if (!ratio_ok(suspect_violation_floor, broken_violation_floor)) {
    return InvalidArgument("mismatch: need 0 <= suspect_violation_floor <= broken_violation_floor <= 1");
  }
  if (!(condemn_evidence > 0.0) || !std::isfinite(condemn_evidence) || !(ok_credit >= 0.0) ||
      !std::isfinite(ok_credit)) {
    return InvalidArgument("mismatch: condemn_evidence must be > 0 and ok_credit >= 0");
  }
  if (clear_after < 1 || min_points == 0 || min_rays == 0 || min_static_scans == 0 ||
      suspect_new_structure_points == 0 || suspect_new_structure_points > broken_new_structure_points) {
    return InvalidArgument(
        "mismatch: clear_after, min_points, min_rays and min_static_scans must be >= 1, "
        "0 < suspect_new_structure_points <= broken_new_structure_points");
  }
  if (suspect_new_structure_clusters == 0 || suspect_new_structure_clusters >= broken_new_structure_clusters) {
    return InvalidArgument("mismatch: 0 < suspect_new_structure_clusters < broken_new_structure_clusters");
  }
  if (!(max_pose_disagreement_m > 0.0)) return InvalidArgument("mismatch: max_pose_disagreement_m must be > 0");
  const auto rates_ok = [](double intact, double broken) { return intact > 0.0 && intact < broken && broken < 1.0; };
  if (!rates_ok(ray_violation_rate_intact, ray_violation_rate_broken) ||
      !rates_ok(point_unexplained_rate_intact, point_unexplained_rate_broken) || !ratio_ok(ray_correlation, 1.0) ||
      !ratio_ok(point_correlation, 1.0) || !(observation_window_cap > 0.0) || !std::isfinite(observation_window_cap) ||
      !(observation_condemn_llr >= 0.0) || !std::isfinite(observation_condemn_llr)) {
    return InvalidArgument(
        "mismatch: observation test needs 0 < intact rate < broken rate < 1, correlations in [0, 1], "
        "a window cap > 0 and observation_condemn_llr >= 0");
  }
  if (!(violated_place_condemn_llr >= 0.0) || !std::isfinite(violated_place_condemn_llr) ||
      !rates_ok(place_violation_rate_intact, place_violation_rate_broken)) {
    return InvalidArgument(
        "mismatch: violated_place_condemn_llr finite and >= 0, 0 < place_violation_rate_intact < "
        "place_violation_rate_broken < 1");
  }
  if (place_foliage_radius_voxels < 0 || place_foliage_radius_voxels > 4 || place_foliage_min_voxels < 1 ||
      place_foliage_min_voxels > 728 || !(place_foliage_min_share >= 0.0 && place_foliage_min_share <= 1.0)) {
    return InvalidArgument(
        "mismatch: place_foliage_radius_voxels in [0, 4], place_foliage_min_voxels in [1, 728], "
        "place_foliage_min_share in [0, 1]");
  }
  if (!ratio_ok(suspect_static_unsupported_ratio, broken_static_unsupported_ratio)) {
    return InvalidArgument("mismatch: need 0 <= suspect <= broken <= 1 static unsupported ratios");
  }
  if (!(blob_min_sigma_m > 0.0) || !(blob_isotropy > 0.0 && blob_isotropy <= 1.0) ||
      !ratio_ok(suspect_blob_ratio, broken_blob_ratio)) {
    return InvalidArgument(
        "mismatch: blurred-map test needs sigma > 0, isotropy in (0, 1] and "
        "0 <= suspect <= broken <= 1 blob ratios");
  }
  if (suspect_blob_cells < 1 || broken_blob_cells <= suspect_blob_cells) {
    return InvalidArgument("mismatch: 0 < suspect_blob_cells < broken_blob_cells");
  }
  if (blob_min_cell_points < 4 || !(blob_max_scan_thickness > 0.0) ||
      !(blob_ring_plane_cos > 0.0 && blob_ring_plane_cos <= 1.0)) {
    return InvalidArgument(
        "mismatch: blob_min_cell_points >= 4, blob_max_scan_thickness > 0, "
        "blob_ring_plane_cos in (0, 1]");
  }
  if (!(blob_front_margin_sigmas >= 0.0 && blob_front_margin_sigmas <= 1.0)) {
    return InvalidArgument("mismatch: blob_front_margin_sigmas in [0, 1]");
  }
  if (region_grid < 1 || region_grid > 4 || !(region_alpha > 0.0 && region_alpha < 0.5)) {
    return InvalidArgument("mismatch: region_grid in [1, 4], region_alpha in (0, 0.5)");
  }
  if (vegetation_radius_voxels < 0 || vegetation_radius_voxels > 4) {
    return InvalidArgument("mismatch: vegetation_radius_voxels in [0, 4]");
  }
  if (scatter_foliage_min_points < 3 || scatter_foliage_min_points > 1000000 ||
      !(scatter_foliage_min_thickness_m >= 0.0 && scatter_foliage_min_thickness_m <= 1.0) ||
      !(scatter_foliage_min_share >= 0.0 && scatter_foliage_min_share <= 1.0) ||
      !(scatter_foliage_ground_reach_m > 0.0 && scatter_foliage_ground_reach_m <= 10.0) || scatter_history_voxels < 1 ||
      scatter_history_voxels > 1000000) {
    return InvalidArgument(
        "mismatch: scatter_foliage_min_points in [3, 1e6], scatter_foliage_min_thickness_m in [0, 1], "
        "scatter_foliage_min_share in [0, 1], scatter_foliage_ground_reach_m in (0, 10], scatter_history_voxels in "
        "[1, 1e6]");
  }
  if (new_structure_persistent_windows > 1000) {
    return InvalidArgument("mismatch: new_structure_persistent_windows in [0, 1000]");
  }
  if (coverage_bins < 0 || coverage_bins > 4096 || !(coverage_margin_m >= 0.0) || !(coverage_min_range_m >= 0.0)) {
    return InvalidArgument("mismatch: coverage_bins in [0, 4096], coverage margins >= 0");
  }
  if (shift_test_min_misfits < 1 || shift_test_points < 1 || !ratio_ok(shift_test_min_misfit_share, 1.0) ||
      !(shift_test_step_m > 0.0) || !(shift_test_max_m >= shift_test_step_m) ||
      shift_test_max_m / shift_test_step_m > 31.0 || !(shift_test_min_m >= 0.0) ||
      !(shift_test_fit_share > 0.0 && shift_test_fit_share <= 1.0)) {
    return InvalidArgument(
        "mismatch: shift test needs >= 1 misfit and point, a step > 0, at most 31 steps each way and "
        "a fit share in (0, 1]");
  }
  if (!(survey_seen_surface_min_distance_m >= 0.0 && survey_seen_surface_min_distance_m <= 1000.0)) {
    return InvalidArgument("mismatch: survey_seen_surface_min_distance_m in [0, 1000]");
  }
  const NewStructureRangeWeight& rw = new_structure_range_weight;
  if (!(rw.reference_range_m >= 0.0 && rw.reference_range_m <= 1000.0) ||
      !(rw.max_weight >= 1.0 && rw.max_weight <= 1000.0) || rw.min_clusters < 1 ||
      !(rw.min_elevation_deg >= -90.0 && rw.min_elevation_deg <= 90.0) ||
      !(rw.max_hidden_share >= 0.0 && rw.max_hidden_share <= 1.0)) {
    return InvalidArgument(
        "mismatch: new_structure_range_reference_m in [0, 1000], new_structure_max_range_weight in [1, 1000], "
        "new_structure_range_min_clusters >= 1, new_structure_range_min_elevation_deg in [-90, 90], "
        "new_structure_range_max_hidden_share in [0, 1]");
  }
  if (!(traced_faces.radius_m > 0.0 && traced_faces.radius_m <= 10.0) || traced_faces.min_points < 3 ||
      !(traced_faces.max_line_spread >= 0.0 && traced_faces.max_line_spread < 1.0) ||
      !(traced_faces.max_ray_angle_deg >= 0.0 && traced_faces.max_ray_angle_deg < 90.0)) {
    return InvalidArgument(
        "mismatch: traced faces need a radius in (0, 10] m, >= 3 points, a line spread in [0, 1) and a ray "
        "angle in [0, 90) deg");
  }
  if (!(level_places.radius_m > 0.0 && level_places.radius_m <= 10.0) || !(level_places.min_rise_m >= 0.0) ||
      !(level_places.max_rise_m > level_places.min_rise_m && level_places.max_rise_m <= 100.0)) {
    return InvalidArgument(
        "mismatch: level places need a radius in (0, 10] m and 0 <= level_place_min_rise_m < "
        "level_place_max_rise_m <= 100 m");
  }
  if (!std::isfinite(unix_offset_s) || !(ok_report_interval_s >= 0.0)) {
    return InvalidArgument("mismatch: unix_offset_s finite, ok_report_interval_s >= 0");
  }
  return Status::Ok();
}

}  // namespace fleetmap
