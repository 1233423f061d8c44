#include "tools/config/settings_schema.hpp"

namespace fleetmap::tools {
namespace {

// Counts that bound work per scan or per window: large enough for any
// sensor, small enough that a typo cannot ask for unbounded memory.
constexpr std::int64_t kMaxCount = 1'000'000'000;
constexpr std::int64_t kMaxIterations = 100'000;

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

const std::vector<std::pair<NdtNeighbours, const char*>>& neighbour_names() {
  static const std::vector<std::pair<NdtNeighbours, const char*>> names = {
      {NdtNeighbours::kOne, "one"}, {NdtNeighbours::kSeven, "seven"}, {NdtNeighbours::kTwentySeven, "twenty_seven"}};
  return names;
}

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

void visit_window(SettingsVisitor& v, MapWindowSettings& s) {
  v.table("window", "map tiles kept around the robot (localizer/map_target_manager.hpp)", [&] {
    v.number("load_radius_m", s.load_radius_m, positive(), "m, tiles within this are loaded");
    v.number("unload_radius_m", s.unload_radius_m, positive(), "m, tiles beyond this are unloaded");
    v.number("replan_distance_m", s.replan_distance_m, positive(), "m, re-plan the window after moving this far");
    v.number("min_validity", s.min_validity, fraction(), "tiles below this validity are left out (0: keep all)");
    v.count("max_tiles", s.max_tiles, 1, 1'000'000, "most tiles resident");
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
    v.number("max_ray_length_m", s.max_ray_length_m, positive(), "m, longer rays are skipped");
    v.count("support_radius_voxels", s.support_radius_voxels, 0, 16,
            "voxels around a crossing searched for the scan's hits (0: off)");
    v.count("volume_min_points", s.volume_min_points, 0, kMaxCount, "points for the permeable (foliage) test");
    v.number("volume_isotropy", s.volume_isotropy, non_negative(), "thinnest / widest spread of a volume (> 1: off)");
    v.number("volume_min_central_share", s.volume_min_central_share, fraction(),
             "share of points in the middle half along each axis");
    v.number("coverage_column_m", s.coverage_column_m, positive(), "m, xy cell of the map's horizon");
    v.flag("survey_field_of_view", s.survey_field_of_view,
           "a place outside every in-range survey viewpoint's vertical field of view counts as unseen");
    v.flag("survey_beam_pattern", s.survey_beam_pattern,
           "viewpoints with beams: a place is seen only where a survey beam passed near it");
    v.number("survey_sample_reach_m", s.survey_sample_reach_m, positive(),
             "m, how near a survey beam must pass a place to have sampled it");
    v.flag("foliage_fringe", s.foliage_fringe,
           "a crossing of a solid voxel beside a permeable one is foliage, not a violation");
    v.count("max_rays", s.max_rays, 1, kMaxCount, "rays cast per scan");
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
    v.count("suspect_new_structure_points", s.suspect_new_structure_points, 0, kMaxCount,
            "static unsupported points: suspect");
    v.count("broken_new_structure_points", s.broken_new_structure_points, 0, kMaxCount,
            "static unsupported points: broken");
    v.count("suspect_new_structure_clusters", s.suspect_new_structure_clusters, 0, kMaxCount,
            "clusters of them: suspect");
    v.count("broken_new_structure_clusters", s.broken_new_structure_clusters, 0, kMaxCount, "clusters of them: broken");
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
    v.count("vegetation_radius_voxels", s.vegetation_radius_voxels, 0, 16,
            "voxels from map foliage counted as vegetation (0: off)");
    v.count("vegetation_points", s.vegetation_points, 0, kMaxCount,
            "vegetation points that report a vegetation change");
    v.count("vegetation_rays", s.vegetation_rays, 0, kMaxCount,
            "rays through the fringe of map foliage that report a vegetation change");
    v.flag("behind_foliage_unjudged", s.behind_foliage_unjudged, "points seen through map foliage say nothing");
    v.flag("use_survey_viewpoints", s.use_survey_viewpoints,
           "judge an absence only where the tile's (or the map-wide) survey viewpoints could see it");
    v.count("survey_lines", s.survey_lines, 0, 1024, "survey viewpoints a hidden point is tested from");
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
    v.count("clear_after", s.clear_after, 1, 1'000'000, "ok windows in a row to trust a broken tile again");
    v.number("ok_report_interval_s", s.ok_report_interval_s, non_negative(),
             "s, report an ok tile at most this often (0: every window)");
    visit_free_space(v, s.free_space);
  });
}

// LOAM (repair/loam_odometry.hpp): the `loam` localizer's [loam] and
// repair's [repair.loam]. Not in the file: what the lidar states (sweep
// period, range limits, range noise: repair/loam_settings_from_lidar.hpp)
// and gravity, which the recording gives.
void visit_loam_odometry(SettingsVisitor& v, const char* name, LoamOdometryConfig& s, bool prior_switch) {
  v.table(name, "LOAM lidar odometry and mapping (repair/loam_odometry.hpp; Zhang and Singh 2014)", [&] {
    v.flag("deskew", s.deskew, "correct each sweep for the motion during it");
    v.flag("use_imu", s.use_imu, "gyro for the prediction and the de-skew rotation (--loam-no-imu turns it off)");
    v.count("scan_to_scan_iterations", s.scan_to_scan_iterations, 1, kMaxIterations, "scan-to-scan iterations");
    v.number("scan_to_scan_nearest_m", s.scan_to_scan_nearest_m, positive(),
             "m, first target point of a correspondence");
    v.number("scan_to_scan_neighbour_m", s.scan_to_scan_neighbour_m, positive(),
             "m, the other points of its line or plane");
    v.count("scan_to_scan_ring_window", s.scan_to_scan_ring_window, 1, 255, "rings apart that count as nearby");
    v.flag("scan_to_map", s.scan_to_map, "refine each sweep against the local map");
    v.count("scan_to_map_iterations", s.scan_to_map_iterations, 0, kMaxIterations, "scan-to-map iterations");
    v.number("map_cell_m", s.map_cell_m, positive(), "m, voxel-hash cell of the local map (also the k-NN reach)");
    v.number("map_edge_spacing_m", s.map_edge_spacing_m, non_negative(), "m, least spacing of map edge points");
    v.number("map_plane_spacing_m", s.map_plane_spacing_m, non_negative(),
             "m, least spacing of map planar points (wider than a ring's spacing)");
    v.number("map_radius_m", s.map_radius_m, positive(), "m, map cells further from the lidar are dropped");
    v.number("map_plane_fit_tolerance_m", s.map_plane_fit_tolerance_m, positive(),
             "m, every neighbour within this of its fitted plane");
    v.number("map_line_eigen_ratio", s.map_line_eigen_ratio, {1.0, kUnbounded, true, false},
             "largest / middle eigenvalue of a line");
    v.number("map_plane_min_spread_ratio", s.map_plane_min_spread_ratio, non_negative(),
             "middle / largest eigenvalue a plane patch needs (one ring's arc is a line)");
    v.number("map_line_min_vertical", s.map_line_min_vertical, fraction(),
             "least |z| of a map line's direction (vertical structure only)");
    v.choice("kernel", s.kernel,
             {{RobustKernel::kNone, "none"}, {RobustKernel::kHuber, "huber"}, {RobustKernel::kCauchy, "cauchy"}},
             "robust kernel of the residuals: none, huber, cauchy");
    v.number("kernel_scale_m", s.kernel_scale_m, positive(), "m, the kernel's scale");
    v.number("lm_lambda", s.lm_lambda, non_negative(), "Levenberg-Marquardt damping");
    v.number("degeneracy_eigenvalue", s.degeneracy_eigenvalue, non_negative(),
             "information per correspondence below which a direction is weak");
    v.number("degeneracy_remap_eigenvalue", s.degeneracy_remap_eigenvalue, non_negative(),
             "...below which it is kept at the prediction (Zhang 2016's solution remapping)");
    v.number("converged_translation_m", s.converged_translation_m, positive(), "m, converged below this step");
    v.number("converged_rotation_rad", s.converged_rotation_rad, positive(), "rad, converged below this step");
    v.count("min_correspondences", s.min_correspondences, 6, kMaxCount, "fewer: the sweep is not registered");
    v.table("features", "edge and planar points per ring (repair/loam_features.hpp)", [&] {
      LoamFeatureConfig& f = s.features;
      v.count("neighbours_per_side", f.neighbours_per_side, 1, 50, "K of the curvature window (2K neighbours)");
      v.count("sectors_per_ring", f.sectors_per_ring, 1, 360, "sectors a ring's features are spread over");
      v.count("max_sharp_per_sector", f.max_sharp_per_sector, 0, kMaxCount, "sharpest edge points per sector");
      v.count("max_less_sharp_per_sector", f.max_less_sharp_per_sector, 0, kMaxCount, "edge points per sector");
      v.count("max_flat_per_sector", f.max_flat_per_sector, 0, kMaxCount, "flattest planar points per sector");
      v.number("edge_curvature_threshold", f.edge_curvature_threshold, positive(),
               "curvature / azimuth step above which a point may be an edge");
      v.number("plane_curvature_threshold", f.plane_curvature_threshold, positive(), "...below which it is planar");
      v.number("noise_sigmas", f.noise_sigmas, non_negative(),
               "thresholds raised to this many range-noise sigmas of curvature");
      v.number("occlusion_relative_depth_jump", f.occlusion_relative_depth_jump, positive(),
               "depth jump / nearer depth that marks an occluded side");
      v.number("max_incidence_deg", f.max_incidence_deg, {0.0, 90.0, true, true},
               "deg, surfaces more parallel to the beam are skipped");
      v.number("max_window_column_ratio", f.max_window_column_ratio, {1.0, kUnbounded, false, false},
               "a window of 2K+1 points spans at most this times 2K columns");
      v.number("less_flat_voxel_m", f.less_flat_voxel_m, positive(), "m, downsampling of the planar points");
    });
    v.table("gravity", "roll and pitch levelled towards the accelerometer (repair/loam_gravity_alignment.hpp)", [&] {
      LoamGravityConfig& g = s.gravity;
      v.flag("enabled", g.enabled, "level the output (needs use_imu)");
      v.number("gain", g.gain, {0.0, 1.0, true, true}, "per sweep: time constant sweep / gain");
      v.number("std_rad", g.std_rad, positive(), "rad, Cauchy scale of a measured tilt");
      v.number("max_tilt_rad", g.max_tilt_rad, positive(), "rad, larger measured tilts are ignored");
      v.number("window_s", g.window_s, positive(), "s, averaging window of the forces");
      v.number("velocity_span_s", g.velocity_span_s, positive(), "s, positions this far apart give the velocity");
      v.number("max_force_error_mps2", g.max_force_error_mps2, positive(),
               "m/s², a window whose forces miss g by more is dropped");
    });
    v.table("motion_prior", "IMU velocity/bias prior of degenerate directions (repair/loam_motion_prior.hpp)", [&] {
      LoamMotionPriorConfig& m = s.motion_prior;
      if (prior_switch) v.flag("enabled", m.enabled, "use the prior (needs use_imu and accelerations)");
      v.number("accel_noise_mps2_sqrthz", m.accel_noise_mps2_sqrthz, positive(),
               "m/s²/√Hz, accelerometer white noise with model error");
      v.number("accel_bias_walk_mps3_sqrthz", m.accel_bias_walk_mps3_sqrthz, non_negative(),
               "m/s³/√Hz, accelerometer bias random walk");
      v.number("initial_velocity_std_mps", m.initial_velocity_std_mps, positive(), "m/s, initial velocity std");
      v.number("initial_bias_std_mps2", m.initial_bias_std_mps2, non_negative(), "m/s², initial bias std");
      v.number("position_std_m", m.position_std_m, positive(),
               "m, LOAM's position per sweep along a measured direction");
      v.number("measured_eigenvalue", m.measured_eigenvalue, positive(),
               "information per correspondence a direction needs to be measured");
      v.number("prior_eigenvalue", m.prior_eigenvalue, non_negative(),
               "directions below this take the filter's motion");
      v.number("warmup_s", m.warmup_s, non_negative(), "s, the filter follows LOAM this long before the prior is used");
      v.number("unmeasured_accel_deadband_mps2", m.unmeasured_accel_deadband_mps2, non_negative(),
               "m/s², smaller accelerations along an unmeasured direction are taken as zero (0: off)");
    });
  });
}

void visit_fusion(SettingsVisitor& v, OccupancyFusionSettings& s) {
  v.table("fusion", "occupancy fusion of the sweeps (repair/occupancy_fusion.hpp; OctoMap's sensor model)", [&] {
    v.number("resolution_m", s.resolution_m, positive(), "m, voxel edge");
    v.number("min_range_m", s.min_range_m, non_negative(), "m, nearer returns are the robot itself");
    v.number("max_range_m", s.max_range_m, positive(), "m, farther returns are too sparse to map");
    v.number("prob_hit", s.prob_hit, {0.5, 1.0, true, true}, "occupancy of a voxel a ray ends in");
    v.number("prob_miss", s.prob_miss, {0.0, 0.5, true, true}, "occupancy of a voxel a ray passes");
    v.number("clamp_min", s.clamp_min, {0.0, 1.0, true, true}, "lower clamp of the occupancy");
    v.number("clamp_max", s.clamp_max, {0.0, 1.0, true, true}, "upper clamp");
    v.number("occupied_threshold", s.occupied_threshold, {0.0, 1.0, true, true}, "occupied above this");
    v.number("free_stop_m", s.free_stop_m, non_negative(), "m, a ray frees space up to this short of its end");
    v.count("min_hits", s.min_hits, 1, kMaxCount, "hits an occupied voxel needs over all sweeps");
  });
}

void visit_pose_graph(SettingsVisitor& v, PoseGraphSettings& s) {
  v.table("graph", "pose graph of LOAM steps and NDT anchors (repair/pose_graph.hpp; Levenberg-Marquardt)", [&] {
    v.count("max_iterations", s.max_iterations, 1, kMaxIterations, "iterations");
    v.number("initial_lambda", s.initial_lambda, positive(), "initial damping");
    v.number("converged_step", s.converged_step, positive(), "m or rad, converged below this largest step");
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

void visit_repair_settings(SettingsVisitor& v, RepairSettings& s) {
  v.table("repair", "fleetmap repair (repair/tile_rebuild.hpp)", [&] {
    TileRebuildSettings& r = s.rebuild;
    v.choice("pose_source", r.pose_source,
             {{RepairPoseSource::kAuto, "auto"},
              {RepairPoseSource::kLoam, "loam"},
              {RepairPoseSource::kLocalizer, "localizer"},
              {RepairPoseSource::kTrajectory, "trajectory"}},
             "where the sweeps' poses come from: auto, loam, localizer, trajectory (--pose-source wins)");
    v.number("loam_max_untrusted_fraction", r.loam_max_untrusted_fraction, fraction(),
             "auto: LOAM rejected on more than this share of sweeps falls back");
    v.count("anchor_every", r.anchor_every, 1, 1'000'000, "NDT anchor on every n-th sweep");
    v.number("anchor_leaf_m", r.anchor_leaf_m, positive(), "m, anchor scan downsampling");
    v.number("anchor_min_inlier_fraction", r.anchor_min_inlier_fraction, fraction(),
             "share of points an anchor match needs");
    v.count("anchor_min_inliers", r.anchor_min_inliers, 0, kMaxCount, "points an anchor match needs");
    v.number("anchor_max_offset_m", r.anchor_max_offset_m, positive(),
             "m, anchors further from the localizer are false");
    v.number("anchor_covariance_scale", r.anchor_covariance_scale, positive(), "anchor Hessian covariance times this");
    v.number("anchor_min_std_m", r.anchor_min_std_m, positive(), "m, floor on an anchor's position std");
    v.number("anchor_min_std_rad", r.anchor_min_std_rad, positive(), "rad, floor on an anchor's attitude std");
    v.number("anchor_max_excluded_fraction", r.anchor_max_excluded_fraction, fraction(),
             "sweeps with more points in excluded tiles make no anchor");
    v.number("loam_std_m", r.loam_std_m, positive(), "m, LOAM factor std per sweep pair");
    v.number("loam_std_fraction", r.loam_std_fraction, non_negative(), "...plus this share of the step");
    v.number("loam_std_rad", r.loam_std_rad, positive(), "rad, LOAM factor attitude std");
    v.number("max_step_disagreement_m", r.max_step_disagreement_m, positive(),
             "m, LOAM step vs the localizer's: failed beyond this");
    v.number("max_step_disagreement_fraction", r.max_step_disagreement_fraction, non_negative(),
             "...plus this share of the step");
    v.number("max_step_disagreement_rad", r.max_step_disagreement_rad, positive(), "rad, ...and this rotation");
    v.number("fallback_std_m", r.fallback_std_m, positive(), "m, std of a step taken from the localizer");
    v.number("fallback_std_fraction", r.fallback_std_fraction, non_negative(), "...plus this share of the step");
    v.number("fallback_std_rad", r.fallback_std_rad, positive(), "rad, its attitude std");
    v.number("localizer_std_inflation", r.localizer_std_inflation, positive(), "localizer pose std times this");
    v.number("localizer_min_std_m", r.localizer_min_std_m, positive(), "m, floor on a localizer pose's std");
    v.number("localizer_min_std_rad", r.localizer_min_std_rad, positive(), "rad, floor on its attitude std");
    v.number("localizer_z_std_m", r.localizer_z_std_m, positive(), "m, its height std");
    v.number("localizer_tilt_std_rad", r.localizer_tilt_std_rad, positive(), "rad, its roll and pitch std");
    v.count("fuse_every", r.fuse_every, 1, 1'000'000, "fuse every n-th sweep");
    v.count("heldout_every", r.heldout_every, 1, 1'000'000, "hold out every n-th sweep for validation");
    v.number("fusion_view_radius_m", r.fusion_view_radius_m, positive(), "m, sweeps from further away are not fused");
    v.number("region_margin_m", r.region_margin_m, non_negative(), "m, octree region beyond the tiles");
    v.number("z_margin_m", r.z_margin_m, non_negative(), "m, beyond the replaced tile's height range");
    v.number("default_z_min_m", r.default_z_min_m, closed(-1e4, 1e4), "m, height range of a tile that had no points");
    v.number("default_z_max_m", r.default_z_max_m, closed(-1e4, 1e4), "m, ...its top");
    v.number("heldout_leaf_m", r.heldout_leaf_m, positive(), "m, held-out sweep downsampling");
    v.number("output_leaf_m", r.output_leaf_m, non_negative(), "m, extra voxel grid on the output (0: none)");
    v.number("keep_unobserved_cell_m", r.keep_unobserved_cell_m, positive(),
             "m, cube of old points kept where no ray went");
    v.number("keep_unobserved_min_agreement", r.keep_unobserved_min_agreement, fraction(),
             "share of rebuilt points the old tile must agree with (0: keep nothing)");
    visit_ndt_matcher(v, "ndt", r.ndt);
    visit_ndt_voxel(v, "voxel", r.ndt_voxel);
    visit_loam_odometry(v, "loam", r.loam, /*prior_switch=*/true);
    visit_fusion(v, r.fusion);
    visit_pose_graph(v, r.graph);
    v.table("validation", "held-out checks of a rebuilt tile (repair/repair_validation.hpp)", [&] {
      RepairValidationSettings& c = s.validation;
      v.number("inlier_mahalanobis2", c.inlier_mahalanobis2, positive(),
               "squared Mahalanobis distance of an inlier (χ²(3))");
      v.number("seam_band_m", c.seam_band_m, positive(), "m, band along a tile edge checked for steps");
      v.number("seam_search_m", c.seam_search_m, positive(), "m, neighbour search across the edge");
      v.count("seam_k", c.seam_k, 1, 1000, "neighbours fitted per seam point");
      v.count("seam_min_neighbours", c.seam_min_neighbours, 1, 1000, "neighbours a seam plane needs");
      v.number("seam_planarity_ratio", c.seam_planarity_ratio, positive(),
               "smallest / middle eigenvalue of a seam plane");
      v.number("seam_max_thickness_m", c.seam_max_thickness_m, positive(), "m, RMS thickness of a seam plane");
      v.number("seam_min_normal_cos", c.seam_min_normal_cos, fraction(),
               "both sides' planes face the same way within acos of this");
      v.number("seam_max_edge_facing_cos", c.seam_max_edge_facing_cos, fraction(),
               "planes facing the edge more than this are not across it");
      v.count("seam_min_class_points", c.seam_min_class_points, 0, kMaxCount, "points a seam class needs");
      v.number("neighbour_context_m", c.neighbour_context_m, non_negative(),
               "m, valid tiles this far around join the held-out target");
      visit_ndt_matcher(v, "ndt", c.ndt);
      visit_ndt_voxel(v, "voxel", c.voxel);
    });
    v.table("gate", "when a rebuilt tile is published (repair/repair_gate.hpp)", [&] {
      RepairGateSettings& g = s.gate;
      v.count("min_heldout_sweeps", g.min_heldout_sweeps, 0, kMaxCount, "held-out sweeps needed");
      v.count("min_tile_points", g.min_tile_points, 0, kMaxCount, "held-out points in the tile needed");
      v.number("max_median_residual_m", g.max_median_residual_m, positive(), "m, held-out NDT vs graph, median");
      v.number("max_median_residual_rad", g.max_median_residual_rad, positive(), "rad, held-out NDT vs graph, median");
      v.number("min_fit_ratio", g.min_fit_ratio, non_negative(), "rebuilt tile's inlier share over its surroundings'");
      v.number("max_seam_step_m", g.max_seam_step_m, positive(), "m, largest step at a seam");
      v.count("min_seam_points", g.min_seam_points, 0, kMaxCount, "seam points needed to judge a seam");
      v.count("min_rebuilt_points", g.min_rebuilt_points, 0, kMaxCount,
              "points a rebuilt tile needs (an empty tile is no repair)");
    });
  });
}

void visit_serve_options(SettingsVisitor& v, ServeOptions& s) {
  v.table("serve", "fleetmap serve (api/api_server.hpp); command-line flags win", [&] {
    v.text("listen", s.listen, {}, "HOST:PORT to listen on (port 0: any free port)");
    v.count("threads", s.threads, 1, 1024, "worker threads = concurrent connections served");
    v.flag("open_reads", s.open_reads, "allow reads of every map without a token");
    v.text_list("open_maps", s.open_maps, 1024, "maps readable without a token");
    v.text("access_log", s.access_log, {}, "JSON-lines access log: '-' stdout, 'off', or a file");
    v.text("assets", s.assets, {}, "serve the dashboard from this directory (empty: the bundle built in)");
    v.number("max_body_mb", s.max_body_mb, positive(4096.0), "MiB, largest request body accepted (413 beyond)");
    v.number("max_radius_m", s.max_radius_m, positive(), "m, largest radius of a tile query");
    v.count("max_tiles", s.max_tiles, 1, 10'000'000, "most tiles one query may cover");
    v.count("timeout_s", s.timeout_s, 1, 3600, "s, read and write timeout per request");
    v.number("header_timeout_s", s.header_timeout_s, positive(600.0),
             "s, request line and headers must arrive within this");
    v.number("pressured_header_timeout_s", s.pressured_header_timeout_s, positive(600.0),
             "s, ...when the workers are nearly all busy");
    v.number("body_timeout_s", s.body_timeout_s, positive(86400.0), "s, the body must arrive within this");
    v.count("keep_alive_timeout_s", s.keep_alive_timeout_s, 1, 600, "s, idle wait for a connection's next request");
    v.count("reserved_workers", s.reserved_workers, 0, 1023, "workers kept for new connections (0: threads / 8)");
    v.count("max_header_kb", s.max_header_kb, 1, 1024, "KiB, largest request line + headers");
    v.number("blob_cache_mb", s.blob_cache_mb, non_negative(65536.0), "MiB, tile blob cache (0: off)");
    v.count("cache_ttl_ms", s.cache_ttl_ms, 0, 5000,
            "ms, longest a cached tile head/validity is served (0: per request)");
    v.text("read_replica", s.read_replica, {}, "a hot standby of the store for reads (empty: none; docs/scale.md)");
    v.count("replica_max_wait_ms", s.replica_max_wait_ms, 0, 10000,
            "ms, a read ahead of the standby waits this long before going to the primary");
    v.number("validity_sweep_s", s.validity_sweep_s, non_negative(3600.0),
             "s, interval of the retry of failed validity fusions (0: at start and after a failure only)");
  });
}

// [robot]: `fleetmap robot`'s own options (tools/robot/robot_options.hpp).
// The ranges are those robot_runtime.cpp's validate() enforces on flags.
namespace {

void visit_extrinsic(SettingsVisitor& v, const char* name, const char* comment, dataset::Extrinsic& e) {
  v.table(name, comment, [&] {
    v.number("x_m", e.translation_m.x(), closed(-100.0, 100.0), "m, x of the sensor's origin in base");
    v.number("y_m", e.translation_m.y(), closed(-100.0, 100.0), "m, its y");
    v.number("z_m", e.translation_m.z(), closed(-100.0, 100.0), "m, its z");
    v.number("qx", e.rotation.x(), closed(-1.0, 1.0), "the rotation sensor -> base, a unit quaternion: x");
    v.number("qy", e.rotation.y(), closed(-1.0, 1.0), "...y");
    v.number("qz", e.rotation.z(), closed(-1.0, 1.0), "...z");
    v.number("qw", e.rotation.w(), closed(-1.0, 1.0), "...w");
  });
}

}  // namespace

void visit_robot_options(SettingsVisitor& v, robot::RobotOptions& s, bool rig_table) {
  v.table("robot", "fleetmap robot (docs/robot.md); command-line flags win", [&] {
    v.text("server", s.server, {}, "the map server's URL, http://HOST:PORT");
    v.text("map", s.map, {}, "map name on the server");
    v.text("cache_dir", s.cache_dir, {}, "on-disk tile cache, kept across runs (empty: memory only)");
    v.text("rig", s.rig, {}, "dataset directory or metadata.json stating the rig ([robot.sensors] goes over it)");
    v.text("robot_id", s.robot_id, {}, "robot name in mismatch reports");
    v.text("report_queue", s.report_queue, {}, "outbox file (empty: TRAJECTORY.reports.sqlite)");
    v.table("inputs", "UDP sensor inputs (port 0: any free port, -1: off)", [&] {
      v.text("listen", s.listen_host, {}, "address the UDP inputs bind to");
      v.count("lidar_port", s.lidar_port, 0, 65535, "Velodyne data packets");
      v.count("nmea_port", s.nmea_port, -1, 65535, "NMEA 0183 sentences (GGA, RMC, HDT, THS)");
      v.count("sensor_port", s.sensor_port, -1, 65535, "IMU and wheel speed datagrams (sensors/sensor_datagram.hpp)");
      v.text("nmea_device", s.nmea_device, {}, "serial device (or file) of NMEA sentences (empty: none)");
      v.text("velodyne_model", s.velodyne_model, {"VLP-16", "VLP-32C", "HDL-32E"}, "VLP-16, VLP-32C or HDL-32E");
      v.number("cut_azimuth_deg", s.cut_azimuth_deg, {0.0, 360.0, false, true},
               "deg, Velodyne azimuth where a sweep starts");
      v.number("hdop_to_std_m", s.hdop_to_std_m, {0.0, 100.0, true, true}, "m, a GGA fix's 1-sigma per unit of HDOP");
      v.number("gnss_heading_std_deg", s.gnss_heading_std_deg, {0.0, 180.0, true, false},
               "deg, 1-sigma of an HDT/THS heading");
    });
    v.table("clock", "one time base for every sensor (tools/robot/sensor_clock.hpp)", [&] {
      v.number("epoch_unix_s", s.epoch_unix_s, closed(-1.0, 1e11),
               "s, Unix time of stamp 0 (< 0: the start, to the second)");
      v.number("max_offset_s", s.max_clock_offset_s, {0.0, 3600.0, true, false},
               "s, stamps further than this from sensor time are dropped");
      v.number("reanchor_after_s", s.clock_reanchor_after_s, {0.0, 3600.0, true, false},
               "s, re-anchor once every stream stayed offset this long");
    });
    v.table("realtime", "the bounded input queue: the matcher takes the newest sweep, older ones are skipped", [&] {
      v.count("sweep_queue", s.sweep_queue, 1, 64, "complete sweeps that may wait for the matcher");
      v.count("aux_queue", s.aux_queue, 100, 1'000'000, "IMU, wheel and GNSS messages that may wait");
      v.number("aux_wait_s", s.aux_wait_s, closed(0.0, 1.0), "s, longest wait of a sweep for the IMU to pass its end");
    });
    v.table("outputs", "where poses go (empty: off)", [&] {
      v.text("pose_udp", s.pose_udp, {}, "HOST:PORT each pose is sent to as a JSON line");
      v.text("http", s.http, {}, "HOST:PORT of /pose, /pose/stream and /metrics (bind it to 127.0.0.1)");
    });
    if (!rig_table) return;
    v.table("sensors", "the sensor rig over what `rig` states: the lidar's sweep and range, the extrinsics", [&] {
      dataset::DatasetMetadata& m = s.rig_metadata;
      v.number("sweep_period_s", m.lidar.sweep_period_s, {0.0, 1.0, true, false}, "s, one lidar revolution");
      v.number("lidar_max_range_m", m.lidar.max_range_m, {0.0, 1000.0, true, false},
               "m, farther returns are dropped by the decoder");
      visit_extrinsic(v, "lidar_to_base", "the lidar in base (T_base_lidar)", m.lidar_to_base);
      visit_extrinsic(v, "imu_to_base", "the IMU in base (T_base_imu)", m.imu_to_base);
      v.table("gnss_antenna_in_base", "the GNSS antenna's phase centre in base (the lever arm)", [&] {
        v.number("x_m", m.gnss_antenna_in_base_m.x(), closed(-20.0, 20.0), "m, x in base");
        v.number("y_m", m.gnss_antenna_in_base_m.y(), closed(-20.0, 20.0), "m, y in base");
        v.number("z_m", m.gnss_antenna_in_base_m.z(), closed(-20.0, 20.0), "m, z in base");
      });
    });
  });
}

// [loam]: `fleetmap localize --method loam` (repair/loam_localizer.hpp).
void visit_loam_settings(SettingsVisitor& v, LoamLocalizerSettings& s) {
  v.table("loam", "fleetmap localize --method loam (repair/loam_localizer.hpp)", [&] {
    v.number(
        "heading_alignment_distance_m", s.heading_alignment_distance_m, non_negative(),
        "m of GNSS track the initial heading is fitted to (0: the receiver's heading; --loam-heading-distance wins)");
    v.count("min_alignment_fixes", s.min_alignment_fixes, 3, kMaxCount, "fixes the heading fit needs");
    v.number("alignment_outlier_m", s.alignment_outlier_m, positive(),
             "m, fixes further from the first fit are dropped");
    v.number("tilt_window_s", s.tilt_window_s, positive(), "s, accelerometer window of the initial roll and pitch");
    v.number("gravity_tolerance_mps2", s.gravity_tolerance_mps2, positive(),
             "m/s², used only when the mean force is this close to g");
    v.count("max_failed_sweeps", s.max_failed_sweeps, 1, 1'000'000, "unregistered sweeps in a row: restart");
    v.number("imu_buffer_s", s.imu_buffer_s, positive(), "s, gyro kept behind the last sweep (> the sweep period)");
    v.number("drift_std_fraction", s.drift_std_fraction, non_negative(), "reported std: this share of the distance");
    v.number("drift_yaw_std_rad_per_m", s.drift_yaw_std_rad_per_m, non_negative(), "rad/m, reported yaw std growth");
    v.flag("imu_motion_prior", s.imu_motion_prior,
           "the IMU prior of degenerate directions (--loam-no-motion-prior turns it off)");
    visit_gnss(v, s.gnss);
    visit_imu_gate(v, s.imu_gate);
    visit_loam_odometry(v, "odometry", s.odometry, /*prior_switch=*/false);
  });
}

}  // namespace fleetmap::tools
