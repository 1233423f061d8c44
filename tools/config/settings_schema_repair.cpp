// [repair] (`fleetmap repair`) and [loam] (`fleetmap localize --method
// loam`): the two users of the LOAM odometry's table.
#include "tools/config/settings_schema.hpp"
#include "tools/config/settings_schema_tables.hpp"

namespace fleetmap::tools {
namespace {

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
    // The detector's support test: a surface the same sweep still hits is
    // not carved by its rays that pass beside it (thin, sparse, grazed).
    v.number("support_cell_m", s.support_cell_m, closed(0.0, 10.0),
             "m, a ray does not free a voxel its own sweep hit within this cell (0: carve with every ray)");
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

}  // namespace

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
    // Heights rebuilt: the default range widened to the replaced tile's own
    // heights, since a damaged tile lost the structure above what it holds.
    v.number("z_margin_m", r.z_margin_m, non_negative(),
             "m, the range is widened to the replaced tile's heights +- this");
    v.number("default_z_min_m", r.default_z_min_m, closed(-1e4, 1e4),
             "m, bottom of the heights every rebuilt tile covers (widened to its old points)");
    v.number("default_z_max_m", r.default_z_max_m, closed(-1e4, 1e4), "m, ...its top");
    v.number("heldout_leaf_m", r.heldout_leaf_m, positive(), "m, held-out sweep downsampling");
    v.number("output_leaf_m", r.output_leaf_m, non_negative(), "m, extra voxel grid on the output (0: none)");
    v.number("keep_unobserved_cell_m", r.keep_unobserved_cell_m, positive(),
             "m, cube of old points kept where no ray went");
    v.number("keep_unobserved_min_agreement", r.keep_unobserved_min_agreement, fraction(),
             "share of rebuilt points the old tile must agree with (0: keep nothing)");
    // A wall's rows the recording's rings skipped: unknown space, not free
    // (repair/vertical_gap_fill.hpp).
    v.number("fill_vertical_gap_m", r.fill_vertical_gap_m, closed(0.0, 5.0),
             "m, untouched vertical gaps in a fused wall up to this are filled (0: none)");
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
      v.number("seam_min_spread_ratio", c.seam_min_spread_ratio, fraction(),
               "middle / largest eigenvalue of a seam plane (a line of points is no plane)");
      v.number("seam_min_normal_cos", c.seam_min_normal_cos, fraction(),
               "both sides' planes face the same way within acos of this");
      v.number("seam_max_edge_facing_cos", c.seam_max_edge_facing_cos, fraction(),
               "planes facing the edge more than this are not across it");
      v.count("seam_min_class_points", c.seam_min_class_points, 0, kMaxCount, "points a seam class needs");
      v.number("neighbour_context_m", c.neighbour_context_m, non_negative(),
               "m, valid tiles this far around join the held-out target");
      // Completeness: the next robot's detector flags a tile whose map does
      // not explain static returns, so the repair applies its support test.
      v.number("completeness_voxel_m", c.completeness_voxel_m, closed(0.05, 5.0),
               "m, support voxel of a held-out point (the detector's free-space resolution_m)");
      v.count("completeness_min_sweeps", c.completeness_min_sweeps, 1, kMaxCount,
              "held-out sweeps a voxel's hits need to be static (a passing car is in one)");
      v.count("completeness_min_view_points", c.completeness_min_view_points, 1, kMaxCount,
              "points a held-out view needs in the tile to be judged alone");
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
      // A tile that leaves static returns unexplained is flagged again by
      // the next robot (repair/repair_validation.hpp, completeness).
      v.number("max_unsupported_fraction", g.max_unsupported_fraction, fraction(),
               "share of the tile's held-out points with no map near, static ones only");
      v.number("max_seam_step_m", g.max_seam_step_m, positive(), "m, largest step at a seam");
      v.count("min_seam_points", g.min_seam_points, 0, kMaxCount, "seam points needed to judge a seam");
      v.count("min_rebuilt_points", g.min_rebuilt_points, 0, kMaxCount,
              "points a rebuilt tile needs (an empty tile is no repair)");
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
