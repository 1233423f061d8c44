// [localize]: `fleetmap localize` and the tables it shares with the other
// commands (settings_schema_tables.hpp).
#include "tools/config/settings_schema.hpp"

#include "tools/config/settings_schema_tables.hpp"

namespace fleetmap::tools {
namespace {

void visit_ukf(SettingsVisitor& v, UkfSettings& s) {
  v.table("ukf", "the error-state UKF (localizer/ukf.hpp)", [&] {
    v.number("alpha", s.alpha, positive(), "scaled unscented transform: spread of the sigma points");
    v.number("beta", s.beta, non_negative(),
             "scaled unscented transform: prior knowledge of the distribution (2: Gaussian)");
    v.number("kappa", s.kappa, closed(-17.0, kUnbounded), "scaled unscented transform: secondary scaling");
    v.number("gravity_mps2", s.gravity_mps2, positive(100.0), "m/s², gravity in the map frame (z up)");
    v.number("max_step_s", s.max_step_s, positive(), "s, longest IMU integration step");
    v.number("max_gap_s", s.max_gap_s, positive(), "s, longest IMU gap integrated (longer: reset)");
    v.number("min_variance", s.min_variance, positive(), "floor on every state variance");
    v.table("noise", "continuous-time noise densities of the IMU and the slow states", [&] {
      ImuNoise& n = s.noise;
      v.number("gyro_noise_density", n.gyro_noise_density, non_negative(), "rad/s/√Hz, white noise on the gyro");
      v.number("accel_noise_density", n.accel_noise_density, non_negative(),
               "m/s²/√Hz, white noise on the accelerometer");
      v.number("gyro_bias_random_walk", n.gyro_bias_random_walk, non_negative(), "rad/s²/√Hz, gyro bias drift");
      v.number("accel_bias_random_walk", n.accel_bias_random_walk, non_negative(),
               "m/s³/√Hz, accelerometer bias drift");
      v.number("wheel_scale_random_walk", n.wheel_scale_random_walk, non_negative(), "1/√s, wheel speed scale drift");
      v.number("gnss_bias_random_walk", n.gnss_bias_random_walk, non_negative(), "m/√s, GNSS receiver bias drift");
    });
  });
}

}  // namespace

void visit_imu_gate(SettingsVisitor& v, ImuGateSettings& s) {
  v.table("imu_gate", "IMU samples refused before the filter (localizer/imu_sample_gate.hpp)", [&] {
    v.flag("enabled", s.enabled, "refuse samples beyond the limits or jumping from their neighbours");
    v.number("max_angular_rate_radps", s.max_angular_rate_radps, positive(), "rad/s per axis, physical limit");
    v.number("max_specific_force_mps2", s.max_specific_force_mps2, positive(), "m/s² per axis, physical limit");
    v.number("max_gyro_step_radps", s.max_gyro_step_radps, positive(),
             "rad/s per axis, largest unconfirmed step between neighbours");
    v.number("max_accel_step_mps2", s.max_accel_step_mps2, positive(),
             "m/s² per axis, largest unconfirmed step between neighbours");
    v.number("max_neighbour_gap_s", s.max_neighbour_gap_s, positive(), "s, samples further apart are not compared");
    v.count("max_consecutive_spikes", s.max_consecutive_spikes, 0, 1000,
            "spikes in a row before a step is taken as real");
  });
}

void visit_gnss(SettingsVisitor& v, GnssConversionSettings& s) {
  v.table("gnss", "GNSS fixes into the map frame (localizer/gnss_measurement.hpp)", [&] {
    v.number("vertical_std_factor", s.vertical_std_factor, positive(), "vertical std = horizontal std times this");
    v.number("min_horizontal_std_m", s.min_horizontal_std_m, positive(), "m, floor on the reported horizontal std");
    v.number("min_heading_std_rad", s.min_heading_std_rad, positive(), "rad, floor on the reported heading std");
  });
}

namespace {

const std::vector<std::pair<NdtNeighbours, const char*>>& neighbour_names() {
  static const std::vector<std::pair<NdtNeighbours, const char*>> names = {
      {NdtNeighbours::kOne, "one"}, {NdtNeighbours::kSeven, "seven"}, {NdtNeighbours::kTwentySeven, "twenty_seven"}};
  return names;
}

}  // namespace

// Shared with repair's own matcher and voxel tables.
void visit_ndt_matcher(SettingsVisitor& v, const char* name, NdtMatcherSettings& s) {
  v.table(name, "NDT scan matcher (localizer/ndt_matcher.hpp)", [&] {
    v.choice("neighbours", s.neighbours, neighbour_names(),
             "voxels a point is scored against: one, seven, twenty_seven");
    v.flag("coarse_to_fine", s.coarse_to_fine, "align on the target's coarse levels first");
    v.choice("coarse_neighbours", s.coarse_neighbours, neighbour_names(), "neighbours on the coarse levels");
    v.count("coarse_max_points", s.coarse_max_points, 1, kMaxCount, "source points on a coarse level");
    v.number("coarse_epsilon_scale", s.coarse_epsilon_scale, positive(), "coarse levels' thresholds times this");
    v.count("coarse_max_iterations", s.coarse_max_iterations, 1, kMaxIterations, "iterations per coarse level");
    v.flag("coarse_scale_steps", s.coarse_scale_steps, "scale the step cap by the level's resolution ratio");
    v.number("coarse_skip_fraction", s.coarse_skip_fraction, non_negative(),
             "skip coarse levels when a level moved less than this fraction of the next resolution");
    v.number("coarse_skip_rotation_rad", s.coarse_skip_rotation_rad, non_negative(),
             "rad, ...and rotated less than this");
    v.count("max_iterations", s.max_iterations, 1, kMaxIterations, "Newton iterations on the finest level");
    v.number("translation_epsilon_m", s.translation_epsilon_m, positive(), "m, converged below this step");
    v.number("rotation_epsilon_rad", s.rotation_epsilon_rad, positive(), "rad, converged below this step");
    v.number("outlier_ratio", s.outlier_ratio, {0.0, 1.0, true, true},
             "expected share of points without a counterpart (Magnusson eq. 6.7)");
    v.number("max_step_translation_m", s.max_step_translation_m, positive(), "m, trust cap on one Newton step");
    v.number("max_step_rotation_rad", s.max_step_rotation_rad, positive(), "rad, trust cap on one Newton step");
    v.count("max_line_search_halvings", s.max_line_search_halvings, 0, 64, "backtracking halvings (Armijo)");
    v.number("armijo_c", s.armijo_c, {0.0, 0.5, true, true}, "Armijo sufficient-decrease constant");
    v.count("min_inliers", s.min_inliers, 0, kMaxCount, "fewer source points with a cell: no correspondences");
  });
}

void visit_ndt_voxel(SettingsVisitor& v, const char* name, NdtVoxelSettings& s) {
  v.table(name, "NDT target voxels (localizer/voxel_stats.hpp)", [&] {
    v.number("resolution_m", s.resolution_m, positive(1000.0), "m, finest NDT cell edge");
    v.count("min_points_per_voxel", s.min_points_per_voxel, 3, kMaxCount, "points for a usable covariance");
    v.number("min_eigenvalue_ratio", s.min_eigenvalue_ratio, {0.0, 1.0, true, false},
             "eigenvalues raised to this fraction of the largest");
    v.number("min_variance_m2", s.min_variance_m2, positive(), "m², absolute floor on a cell's variance");
    v.integer_list("coarse_factors", s.coarse_factors, 2, 64, 8,
                   "coarse levels as multiples of resolution_m, coarsest first");
  });
}

namespace {

void visit_window(SettingsVisitor& v, MapWindowSettings& s) {
  v.table("window", "map tiles kept around the robot (localizer/map_target_manager.hpp)", [&] {
    v.number("load_radius_m", s.load_radius_m, positive(), "m, tiles within this are loaded");
    v.number("unload_radius_m", s.unload_radius_m, positive(), "m, tiles beyond this are unloaded");
    v.number("replan_distance_m", s.replan_distance_m, positive(), "m, re-plan the window after moving this far");
    v.number("min_validity", s.min_validity, fraction(), "tiles below this validity are left out (0: keep all)");
    v.count("max_tiles", s.max_tiles, 1, 1'000'000, "most tiles resident");
    v.count("max_prefetched_tiles", s.max_prefetched_tiles, 0, 1'000'000,
            "most tiles loaded ahead of the next re-plan (0: none; at most max_tiles)");
    v.number("recenter_distance_m", s.recenter_distance_m, positive(), "m, move the target origin after this far");
  });
}

void visit_scan(SettingsVisitor& v, ScanFilterSettings& s) {
  v.table("scan", "lidar scan preparation", [&] {
    v.number("min_range_m", s.min_range_m, non_negative(), "m, nearer points are dropped (the robot's body)");
    v.number("max_range_m", s.max_range_m, positive(), "m, farther points are dropped");
    v.number("leaf_size_m", s.leaf_size_m, positive(), "m, voxel-grid downsampling of the scan");
    v.flag("deskew", s.deskew, "correct the sweep for the motion during it");
  });
}

void visit_relocalization(SettingsVisitor& v, RelocalizationSettings& s) {
  v.table("relocalization", "grid search for the pose (localizer/relocalizer.hpp)", [&] {
    v.number("position_radius_m", s.position_radius_m, non_negative(), "m, half width of the position grid");
    v.number("position_step_m", s.position_step_m, positive(), "m, position grid step");
    v.number("yaw_range_rad", s.yaw_range_rad, non_negative(), "rad, half range of the yaw grid");
    v.number("yaw_step_rad", s.yaw_step_rad, positive(), "rad, yaw grid step");
    v.number("min_inlier_fraction", s.min_inlier_fraction, fraction(), "share of points matched for a winner");
    v.number("distinct_m", s.distinct_m, non_negative(), "m, candidates closer than this are the same");
    v.number("distinct_rad", s.distinct_rad, non_negative(), "rad, candidates closer than this are the same");
  });
}

void visit_divergence(SettingsVisitor& v, const char* name, const char* comment, DivergenceSettings& s) {
  v.table(name, comment, [&] {
    v.number("min_score_per_point", s.min_score_per_point, non_negative(),
             "NDT score per matched point below this is suspect");
    v.number("min_inlier_fraction", s.min_inlier_fraction, fraction(), "share of points matched below this is suspect");
    v.number("max_prediction_mahalanobis", s.max_prediction_mahalanobis, positive(),
             "match vs prediction, sqrt of χ²(6)");
    v.number("min_prediction_disagreement_m", s.min_prediction_disagreement_m, non_negative(),
             "m, below this the prediction test never fires");
    v.number("max_prediction_jump_m", s.max_prediction_jump_m, positive(), "m, a jump this large is never plausible");
    v.number("max_prediction_jump_rad", s.max_prediction_jump_rad, positive(),
             "rad, a turn this large is never plausible");
    v.number("max_gnss_sigmas", s.max_gnss_sigmas, positive(), "GNSS disagreement in its stds");
    v.number("min_gnss_disagreement_m", s.min_gnss_disagreement_m, non_negative(),
             "m, below this GNSS never complains");
    v.number("immediate_gnss_disagreement_m", s.immediate_gnss_disagreement_m, positive(),
             "m, judged at once beyond this");
    v.number("gnss_window_s", s.gnss_window_s, non_negative(), "s, window of the GNSS median (0: each fix alone)");
    v.count("raise_after", s.raise_after, 1, 1'000'000, "suspect scans in a row that raise the alarm");
    v.count("clear_after", s.clear_after, 1, 1'000'000, "good scans in a row that clear it");
    v.number("min_gnss_window_fraction", s.min_gnss_window_fraction, fraction(),
             "share of gnss_window_s spanned before GNSS is judged");
  });
}

void visit_gnss_multipath(SettingsVisitor& v, GnssMultipathSettings& s) {
  v.table("gnss_multipath", "ndt++: fixes skipped as multipath (localizer/gnss_multipath_guard.hpp)", [&] {
    v.number("max_sigmas", s.max_sigmas, positive(), "innovation in its stds where the filter is sure");
    v.number("jump_m", s.jump_m, positive(), "m, an innovation step this large starts a burst");
    v.number("reference_tau_s", s.reference_tau_s, positive(), "s, time constant of the reference innovation");
    v.number("max_burst_s", s.max_burst_s, positive(), "s, longest burst before fixes are taken again");
    v.number("max_step_gap_s", s.max_step_gap_s, positive(), "s, fixes further apart are not compared");
  });
}

void visit_free_space(SettingsVisitor& v, FreeSpaceSettings& s) {
  v.table("free_space", "rays through the map (localizer/free_space_checker.hpp)", [&] {
    v.number("resolution_m", s.resolution_m, positive(), "m, octree voxel (must divide the tile size)");
    v.count("min_points_per_voxel", s.min_points_per_voxel, 1, kMaxCount, "map points that make a voxel occupied");
    v.number("stop_margin_m", s.stop_margin_m, non_negative(), "m, a ray stops this far short of its hit");
    v.number("surface_clearance_m", s.surface_clearance_m, non_negative(),
             "m, ...and this far from the surface it hit");
    v.number("max_stop_margin_m", s.max_stop_margin_m, non_negative(), "m, cap on the stop distance of grazing rays");
    v.number("point_clearance_m", s.point_clearance_m, non_negative(),
             "m, a violation passes this close to a map point");
    v.number("planarity_ratio", s.planarity_ratio, non_negative(), "smallest / middle eigenvalue of a planar voxel");
    v.number("min_incidence_cos", s.min_incidence_cos, fraction(), "|cos(ray, normal)| a violation needs on a plane");
    v.number("edge_radius_m", s.edge_radius_m, non_negative(), "m, sphere of the rim test (0: off)");
    v.number("edge_centroid_ratio", s.edge_centroid_ratio, non_negative(), "mean offset / radius that says rim");
    v.count("edge_min_points", s.edge_min_points, 0, kMaxCount, "points the rim test needs");
    v.number("edge_sparse_radius_m", s.edge_sparse_radius_m, non_negative(),
             "m, wider sphere of the rim test where the narrow one has too few points (0: off)");
    v.number("side_tolerance_m", s.side_tolerance_m, non_negative(),
             "m, a ray with the rim sphere's points all on one side, none past it by more, passes beside (0: off)");
    v.flag("neighbourhood_incidence", s.neighbourhood_incidence,
           "the incidence test on the plane of the rim sphere's points, for voxels without a normal");
    v.number("max_ray_length_m", s.max_ray_length_m, positive(), "m, longer rays are skipped");
    v.count("support_radius_voxels", s.support_radius_voxels, 0, 16,
            "voxels around a crossing searched for the scan's hits (0: off)");
    v.count("support_scans", s.support_scans, 1, 50, "scans whose hits support a crossing, this one included");
    v.count("volume_min_points", s.volume_min_points, 0, kMaxCount, "points for the permeable (foliage) test");
    v.number("volume_isotropy", s.volume_isotropy, non_negative(), "thinnest / widest spread of a volume (> 1: off)");
    v.number("volume_min_central_share", s.volume_min_central_share, fraction(),
             "share of points in the middle half along each axis");
    v.number("coverage_column_m", s.coverage_column_m, positive(), "m, xy cell of the map's horizon");
    v.flag("survey_field_of_view", s.survey_field_of_view,
           "a place outside every in-range survey viewpoint's vertical field of view counts as unseen");
    v.flag("survey_beam_pattern", s.survey_beam_pattern,
           "viewpoints with beams: a place is seen only where a survey beam passed near it");
    v.flag("survey_tops_need_a_descending_beam", s.survey_tops_need_a_descending_beam,
           "a survey beam passing over a place samples it only where it comes down onto it");
    v.flag("survey_sights_through_later_tiles", s.survey_sights_through_later_tiles,
           "a survey line of sight through a tile rebuilt since counts as clear when its rebuilt points are");
    v.number("survey_sample_reach_m", s.survey_sample_reach_m, positive(),
             "m, how near a survey beam must pass a place to have sampled it");
    v.number("survey_attitude_deg", s.survey_attitude_deg, closed(0.0, 10.0),
             "deg, the survey sensor's unknown tilt where its beams land on level places");
    v.flag("foliage_fringe", s.foliage_fringe,
           "a crossing of a solid voxel beside a permeable one is foliage, not a violation");
    v.count("max_rays", s.max_rays, 1, kMaxCount, "rays cast per scan");
    v.number("ray_range_exponent", s.ray_range_exponent, closed(0.0, 4.0),
             "rays go to hits with probability ~ range^this, 2: equal area (0: every stride-th hit)");
  });
}

void visit_mismatch(SettingsVisitor& v, TileMismatchSettings& s) {
  v.table("mismatch", "map-mismatch detection (localizer/tile_mismatch_monitor.hpp)", [&] {
    v.number("window_s", s.window_s, positive(), "s, observation window per judgement");
    v.number("max_range_m", s.max_range_m, positive(), "m, farther points are not judged");
    v.number("inlier_gate_mahalanobis2", s.inlier_gate_mahalanobis2, positive(),
             "squared Mahalanobis distance of an inlier (χ²(3))");
    v.count("min_points", s.min_points, 1, kMaxCount, "points in a tile per window to judge it");
    v.count("min_rays", s.min_rays, 1, kMaxCount, "rays through a tile per window to judge its free space");
    v.count("min_points_first_seen", s.min_points_first_seen, 1, kMaxCount, "points in one scan: the tile was seen");
    v.number("max_pose_disagreement_m", s.max_pose_disagreement_m, non_negative(),
             "m, windows whose match disagreed more are not judged");
    v.count("min_static_scans", s.min_static_scans, 1, kMaxCount, "scans a voxel is hit in to count as static");
    v.number("suspect_unexplained", s.suspect_unexplained, fraction(), "share of unexplained points: suspect");
    v.number("broken_unexplained", s.broken_unexplained, fraction(), "share of unexplained points: broken");
    v.number("suspect_violation", s.suspect_violation, fraction(), "share of violating rays: suspect");
    v.number("broken_violation", s.broken_violation, fraction(), "share of violating rays: broken");
    v.count("min_violating_rays", s.min_violating_rays, 0, kMaxCount, "violating rays broken needs");
    v.count("violation_reference_rays", s.violation_reference_rays, 0, kMaxCount,
            "rays beyond which the violation thresholds shrink as 1/sqrt(rays) (0: fixed)");
    v.number("suspect_violation_floor", s.suspect_violation_floor, fraction(), "lowest suspect violation share");
    v.number("broken_violation_floor", s.broken_violation_floor, fraction(), "lowest broken violation share");
    v.count("suspect_new_structure_points", s.suspect_new_structure_points, 0, kMaxCount,
            "static unsupported points: suspect");
    v.count("broken_new_structure_points", s.broken_new_structure_points, 0, kMaxCount,
            "static unsupported points: broken");
    v.count("suspect_new_structure_clusters", s.suspect_new_structure_clusters, 0, kMaxCount,
            "clusters of them: suspect");
    v.count("broken_new_structure_clusters", s.broken_new_structure_clusters, 0, kMaxCount, "clusters of them: broken");
    v.number("new_structure_range_reference_m", s.new_structure_range_weight.reference_range_m, non_negative(),
             "m, new static returns beyond this count (r / this)^2 each (0: off)");
    v.number("new_structure_max_range_weight", s.new_structure_range_weight.max_weight, non_negative(),
             "largest weight of one far new static return");
    v.count("new_structure_range_min_clusters", s.new_structure_range_weight.min_clusters, 1, kMaxCount,
            "clusters of new structure the range weight needs");
    v.number("new_structure_range_min_elevation_deg", s.new_structure_range_weight.min_elevation_deg,
             closed(-90.0, 90.0), "deg, rays below this elevation (descending) are not weighted by range");
    v.number("new_structure_range_max_hidden_share", s.new_structure_range_weight.max_hidden_share, fraction(),
             "largest share of unmapped returns hidden from the survey the range weight allows");
    v.number("suspect_static_unsupported_ratio", s.suspect_static_unsupported_ratio, fraction(),
             "share static and unsupported: suspect");
    v.number("broken_static_unsupported_ratio", s.broken_static_unsupported_ratio, fraction(),
             "share static and unsupported: broken");
    v.number("blob_min_sigma_m", s.blob_min_sigma_m, non_negative(), "m, thinnest spread of a blob cell");
    v.number("blob_isotropy", s.blob_isotropy, non_negative(), "thinnest / widest variance of a blob cell");
    v.number("suspect_blob_ratio", s.suspect_blob_ratio, fraction(), "share of points in blob cells: suspect");
    v.number("broken_blob_ratio", s.broken_blob_ratio, fraction(), "share of points in blob cells: broken");
    v.count("suspect_blob_cells", s.suspect_blob_cells, 0, kMaxCount, "blob cells hit per window: suspect");
    v.count("broken_blob_cells", s.broken_blob_cells, 0, kMaxCount, "blob cells hit per window: broken");
    v.count("blob_min_cell_points", s.blob_min_cell_points, 0, kMaxCount, "scan points a blob cell needs to be judged");
    v.number("blob_max_scan_thickness", s.blob_max_scan_thickness, non_negative(),
             "scan thickness / map thickness that contradicts a blob");
    v.number("blob_ring_plane_cos", s.blob_ring_plane_cos, fraction(),
             "|cos| of a thin axis along the elevation (one ring)");
    v.flag("blob_needs_map_in_front", s.blob_needs_map_in_front,
           "a thin blob cell is blurred only if the map's mean lies in front of the scan's surface");
    v.number("blob_front_margin_sigmas", s.blob_front_margin_sigmas, closed(0.0, 1.0),
             "map cell's thinnest sigmas its mean may lie behind the scan's surface and still be in front (0: none)");
    v.count("vegetation_radius_voxels", s.vegetation_radius_voxels, 0, 16,
            "voxels from map foliage counted as vegetation (0: off)");
    v.count("vegetation_points", s.vegetation_points, 0, kMaxCount,
            "vegetation points that report a vegetation change");
    v.count("vegetation_rays", s.vegetation_rays, 0, kMaxCount,
            "rays through the fringe of map foliage that report a vegetation change");
    v.flag("scatter_foliage", s.scatter_foliage,
           "new static clusters whose returns scatter in depth on mapped ground are vegetation, not structure");
    v.count("scatter_foliage_min_points", s.scatter_foliage_min_points, 3, 1000000,
            "points of a voxel's neighbourhood over the tile's windows to judge its scatter");
    v.number("scatter_foliage_min_thickness_m", s.scatter_foliage_min_thickness_m, closed(0.0, 1.0),
             "thinnest spread of a voxel's neighbourhood that is foliage (m)");
    v.number("scatter_foliage_min_share", s.scatter_foliage_min_share, fraction(),
             "share of a cluster judged, scattering and on mapped ground that makes it foliage");
    v.number("scatter_foliage_ground_reach_m", s.scatter_foliage_ground_reach_m, positive(10.0),
             "how far below a voxel the map's ground is looked for (m)");
    v.count("scatter_history_voxels", s.scatter_history_voxels, 1, 1000000,
            "fine voxels of new structure whose scatter a tile keeps");
    v.count("new_structure_persistent_windows", s.new_structure_persistent_windows, 0, 1000,
            "distinct windows an unsupported voxel is hit in to be static whatever this window's scans (0: off)");
    v.flag("behind_foliage_unjudged", s.behind_foliage_unjudged, "points seen through map foliage say nothing");
    v.flag("use_survey_viewpoints", s.use_survey_viewpoints,
           "judge an absence only where the tile's (or the map-wide) survey viewpoints could see it");
    v.count("survey_lines", s.survey_lines, 0, 1024, "survey viewpoints a hidden point is tested from");
    v.flag("survey_lines_stop_at_seen_surfaces", s.survey_lines_stop_at_seen_surfaces,
           "survey lines of sight stop at static surfaces this run saw where the map has none");
    v.number("survey_seen_surface_min_distance_m", s.survey_seen_surface_min_distance_m, non_negative(),
             "m, ...farther than this from the point");
    v.flag("survey_sees_traced_faces_from_front", s.survey_sees_traced_faces_from_front,
           "only survey viewpoints in front of a steep face the scan's ring traced reach its points");
    v.number("traced_face_radius_m", s.traced_faces.radius_m, positive(10.0),
             "m, a point's neighbours in the scan that give its traced face");
    v.number("traced_face_max_ray_angle_deg", s.traced_faces.max_ray_angle_deg, positive(90.0),
             "deg, a traced line this close to the ray is a steep face (a level surface's is square to it)");
    v.flag("survey_level_places", s.survey_level_places,
           "a point on level ground is seen only by a survey beam that lands on it");
    v.number("level_place_radius_m", s.level_places.radius_m, positive(10.0),
             "m, a level place's column: the scan's points within this, horizontally");
    v.number("level_place_min_rise_m", s.level_places.min_rise_m, non_negative(),
             "m, points of the column this far over or under it stand there (nearer: the same surface)");
    v.number("level_place_max_rise_m", s.level_places.max_rise_m, positive(100.0), "m, ...and at most this far");
    v.count("coverage_bins", s.coverage_bins, 0, 3600, "azimuth sectors of the map's horizon (0: off)");
    v.number("coverage_margin_m", s.coverage_margin_m, non_negative(),
             "m, points beyond horizon minus this say nothing");
    v.number("coverage_min_range_m", s.coverage_min_range_m, non_negative(),
             "m, a shorter horizon is not the survey's range");
    v.count("shift_test_min_misfits", s.shift_test_min_misfits, 0, kMaxCount, "misfits that start the shift test");
    v.number("shift_test_min_misfit_share", s.shift_test_min_misfit_share, fraction(),
             "share of misfits a window needs to be left unjudged");
    v.count("shift_test_points", s.shift_test_points, 1, 1'000'000, "misfits moved by the shift test");
    v.number("shift_test_step_m", s.shift_test_step_m, positive(), "m, step of the shift along the heading");
    v.number("shift_test_max_m", s.shift_test_max_m, non_negative(), "m, largest shift tried");
    v.number("shift_test_min_m", s.shift_test_min_m, non_negative(), "m, smallest shift that says the pose is off");
    v.number("shift_test_fit_share", s.shift_test_fit_share, fraction(), "share of misfits the shift must fit");
    v.number("condemn_evidence", s.condemn_evidence, positive(),
             "windows at the broken thresholds that condemn a tile");
    v.number("ok_credit", s.ok_credit, non_negative(), "evidence an ok window takes back");
    v.number("ray_violation_rate_intact", s.ray_violation_rate_intact, fraction(),
             "per-observation test: violating share of rays on an intact tile (upper tail)");
    v.number("ray_violation_rate_broken", s.ray_violation_rate_broken, fraction(),
             "per-observation test: violating share of rays on a broken tile");
    v.number("ray_correlation", s.ray_correlation, fraction(), "correlation of a window's rays (design effect)");
    v.number("point_unexplained_rate_intact", s.point_unexplained_rate_intact, fraction(),
             "per-observation test: static unexplained share of points on an intact tile");
    v.number("point_unexplained_rate_broken", s.point_unexplained_rate_broken, fraction(),
             "per-observation test: static unexplained share of points on a broken tile");
    v.number("point_correlation", s.point_correlation, fraction(), "correlation of a window's points (design effect)");
    v.number("observation_window_cap", s.observation_window_cap, positive(),
             "nats a window adds or takes back at most");
    v.number("observation_condemn_llr", s.observation_condemn_llr, non_negative(),
             "nats that condemn a tile (0: per-observation test off)");
    v.number("violated_place_condemn_llr", s.violated_place_condemn_llr, non_negative(),
             "nats of rays through new violated places that condemn a tile (0: test off)");
    v.number("place_violation_rate_intact", s.place_violation_rate_intact, fraction(),
             "violated places: share of rays through new violated places on an intact tile (upper tail)");
    v.number("place_violation_rate_broken", s.place_violation_rate_broken, fraction(),
             "violated places: share of rays through new violated places on a broken tile");
    v.count("place_foliage_radius_voxels", s.place_foliage_radius_voxels, 0, 4,
            "violated places: voxels around a violated voxel searched for the survey's foliage (0: off)");
    v.count("place_foliage_min_voxels", s.place_foliage_min_voxels, 1, 728,
            "violated places: permeable voxels there that make it foliage");
    v.number("place_foliage_min_share", s.place_foliage_min_share, fraction(),
             "violated places: share of the occupied voxels there that must be permeable");
    v.flag("survey_foliage_rays_are_vegetation", s.survey_foliage_rays_are_vegetation,
           "a ray whose every violating crossing lies in that foliage is a foliage ray, not a violation");
    v.count("region_grid", s.region_grid, 1, 4,
            "sub-tile test: regions per side of a tile judged on their own rays too (1: off)");
    v.number("region_alpha", s.region_alpha, closed(1e-9, 0.49),
             "sub-tile test: the tail the tile's violation thresholds stand for; each region is tested at "
             "region_alpha / regions (Bonferroni)");
    v.count("clear_after", s.clear_after, 1, 1'000'000, "ok windows in a row to trust a broken tile again");
    v.number("ok_report_interval_s", s.ok_report_interval_s, non_negative(),
             "s, report an ok tile at most this often (0: every window)");
    visit_free_space(v, s.free_space);
  });
}

const std::vector<std::pair<LocalizerMethod, const char*>>& method_names() {
  static const std::vector<std::pair<LocalizerMethod, const char*>> names = [] {
    std::vector<std::pair<LocalizerMethod, const char*>> n;
    for (LocalizerMethod m : all_methods()) n.emplace_back(m, method_name(m));
    return n;
  }();
  return names;
}

}  // namespace

void visit_localize_settings(SettingsVisitor& v, LocalizerSettings& s) {
  v.table("localize", "fleetmap localize (localizer/localizer_pipeline.hpp)", [&] {
    v.choice("method", s.method, method_names(), "gnss, imu, ndt+, ndt++, ndt++w (--method wins)");
    v.number("ndt_plus_quick_reset_score_ratio", s.ndt_plus_quick_reset_score_ratio, non_negative(),
             "ndt+: a reset match from the GNSS pose kept at this share of the tracking score");
    v.number("ndt_plus_gnss_holdoff_s", s.ndt_plus_gnss_holdoff_s, non_negative(),
             "s, ndt+: GNSS cannot ask for another reset this long");
    v.number("ndt_covariance_scale", s.ndt_covariance_scale, positive(),
             "NDT Hessian covariance times this (points are not independent)");
    v.number("ndt_min_std_m", s.ndt_min_std_m, non_negative(), "m, floor on the match's position std");
    v.number("ndt_min_std_rad", s.ndt_min_std_rad, non_negative(), "rad, floor on the match's attitude std");
    v.number("ndt_degenerate_eigen_ratio", s.ndt_degenerate_eigen_ratio, {0.0, 1.0, false, true},
             "Hessian directions weaker than this share are degenerate");
    v.number("ndt_degenerate_std_m", s.ndt_degenerate_std_m, non_negative(),
             "m, ndt++: std along degenerate directions");
    v.number("ndt_wheel_degenerate_std_m", s.ndt_wheel_degenerate_std_m, non_negative(),
             "m, ndt++w: std along degenerate directions");
    v.number("ndt_gate_nis", s.ndt_gate_nis, positive(), "χ²(6) gate on a match's innovation");
    v.count("lost_after_scans", s.lost_after_scans, 1, 1'000'000, "scans without a usable match: lost");
    v.count("lost_retry_scans", s.lost_retry_scans, 0, 1'000'000, "scans between searches while lost");
    v.number("lost_search_sigmas", s.lost_search_sigmas, positive(), "lost search radius in position stds");
    v.number("lost_max_radius_m", s.lost_max_radius_m, non_negative(), "m, largest lost search radius");
    v.count("recovery_retry_scans", s.recovery_retry_scans, 1, 1'000'000,
            "scans between searches while the alarm is up");
    v.number("recovery_score_margin", s.recovery_score_margin, positive(),
             "a search winner must score this times the current match");
    v.number("gnss_reset_score_ratio", s.gnss_reset_score_ratio, positive(),
             "...or this share of it, searched around GNSS");
    v.number("wheel_std_mps", s.wheel_std_mps, positive(), "m/s, wheel speed std (ndt++w)");
    v.number("nonholonomic_std_mps", s.nonholonomic_std_mps, positive(),
             "m/s, lateral and vertical speed std (ndt++w)");
    v.number("gnss_std_inflation", s.gnss_std_inflation, positive(), "ndt++w: reported GNSS std times this");
    v.number("ndt_plus_plus_gnss_std_inflation", s.ndt_plus_plus_gnss_std_inflation, positive(),
             "ndt++: reported GNSS std times this");
    v.number("gnss_gate_nis", s.gnss_gate_nis, positive(), "χ² gate on a GNSS fix's innovation");
    v.number("gnss_lockout_s", s.gnss_lockout_s, positive(),
             "s, ndt++: refused fixes this long widen the position variance");
    v.number("stationary_window_s", s.stationary_window_s, positive(), "s, window of the stationary test (imu)");
    v.number("stationary_gyro_radps", s.stationary_gyro_radps, non_negative(),
             "rad/s, gyro norm below this: stationary");
    v.number("stationary_accel_std_mps2", s.stationary_accel_std_mps2, non_negative(),
             "m/s², accelerometer spread below this");
    v.number("stationary_wheel_mps", s.stationary_wheel_mps, non_negative(), "m/s, wheel speed below this");
    v.number("stationary_min_s", s.stationary_min_s, non_negative(), "s, still this long: stationary");
    v.number("gnss_outage_s", s.gnss_outage_s, positive(), "s, no fix this long: GNSS outage");
    v.number("scan_gap_s", s.scan_gap_s, positive(), "s, no scan this long: scan gap");
    v.count("min_target_cells", s.min_target_cells, 0, kMaxCount, "NDT cells the map window needs for a match");
    v.flag("wait_for_tiles", s.wait_for_tiles, "block on tile loads (deterministic replays)");
    v.flag("detect_mismatch", s.detect_mismatch, "judge map tiles while localizing (--detect-mismatch turns it on)");
    v.flag("exclude_broken_tiles", s.exclude_broken_tiles, "leave tiles judged broken out of the match");
    v.flag("overlap_mismatch", s.overlap_mismatch, "judge a scan's tiles on a worker while the next one is matched");
    visit_ukf(v, s.ukf);
    visit_imu_gate(v, s.imu_gate);
    visit_gnss(v, s.gnss);
    visit_ndt_matcher(v, "ndt", s.ndt);
    visit_ndt_voxel(v, "voxel", s.voxel);
    visit_window(v, s.window);
    visit_scan(v, s.scan);
    visit_relocalization(v, s.relocalization);
    visit_divergence(v, "divergence", "divergence alarm (localizer/divergence_detector.hpp)", s.divergence);
    visit_divergence(v, "ndt_plus_divergence", "ndt+: its divergence alarm (reset at once on a jump)",
                     s.ndt_plus_divergence);
    visit_gnss_multipath(v, s.gnss_multipath);
    visit_mismatch(v, s.mismatch);
  });
}

}  // namespace fleetmap::tools
