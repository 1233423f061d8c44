// Tile rebuild: from the sweeps of one repair stretch to new tile clouds.
//
//  1. LOAM (repair/loam_odometry.hpp) through the stretch gives each sweep's
//     motion (for de-skew) and accurate sweep-to-sweep relative poses.
//  2. Anchors: sweeps matched with NDT against the *valid* map only (the
//     tiles being repaired and every other excluded tile are left out of the
//     target), accepted when the match converges with enough inliers;
//     their Hessian covariance (scaled, floored) weighs them. The localizer's
//     own poses (GNSS/IMU/NDT fusion) are weak priors on every sweep, with
//     their reported 1-sigmas.
//  3. A pose graph (repair/pose_graph.hpp) spreads LOAM's drift between the
//     anchors, so the rebuilt area meets the valid map without a step.
//  4. Every `fuse_every`-th sweep (held-out ones excluded) is de-skewed with
//     its LOAM motion, placed at its optimised pose and fused into an
//     occupancy octree clipped to the tiles (repair/occupancy_fusion.hpp);
//     the occupied voxels inside each tile (and its z range) are its new
//     points.
//  5. Held-out sweeps (every `heldout_every`-th in view of the tiles, never
//     fused) are kept, de-skewed and downsampled, with their optimised
//     poses, for validation (repair/repair_validation.hpp).
//
// The recording is reached through RepairSweepSource, so repair/ does not
// depend on the dataset reader (tools/ wires a DatasetReader into it, a
// robot upload could do the same).
//
// Thread safety: a pure function of its inputs (reads the TileSource).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "localizer/ndt_matcher.hpp"
#include "localizer/pose_estimate.hpp"
#include "localizer/sensor_data.hpp"
#include "localizer/voxel_stats.hpp"
#include "mapserver/tile_grid.hpp"
#include "mapserver/tile_source.hpp"
#include "repair/loam_odometry.hpp"
#include "repair/occupancy_fusion.hpp"
#include "repair/pose_graph.hpp"
#include "repair/repair_scan_selection.hpp"
#include "repair/ring_model.hpp"
#include "repair/vertical_gap_fill.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap {

struct RepairSweepSource {
  std::vector<double> stamps_s;                         // of every sweep, sorted
  std::function<Status(std::size_t, LidarScan&)> read;  // sweep i (its stamp is stamps_s[i])
  const std::vector<ImuSample>* imu = nullptr;          // may be null: LOAM runs without IMU
  double sweep_period_s = 0.1;
  Eigen::Isometry3d T_base_lidar = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_base_imu = Eigen::Isometry3d::Identity();
  RingModel ring_model;
};

// Where the sweeps' poses come from.
//  kLoam: LOAM's sweep-to-sweep motion, anchored by NDT on the valid map and
//    held to the localizer (the paper's repair).
//  kLocalizer: no lidar odometry; the localizer's own relative motion
//    (UKF over IMU, wheel, GNSS and NDT) between sweeps, the same NDT
//    anchors on the valid map and the localizer's poses as priors. The
//    fallback when LOAM is unavailable or disagrees with the localizer.
//  kTrajectory: the trajectory's poses as they are, no graph (a trusted
//    source: the simulator's ground truth, to isolate fusion from poses).
//  kAuto: kLoam, unless LOAM refused or was rejected on more than
//    loam_max_untrusted_fraction of the sweeps; then kLocalizer.
enum class RepairPoseSource { kAuto, kLoam, kLocalizer, kTrajectory };
const char* to_string(RepairPoseSource source);
// "auto", "loam", "localizer", "trajectory"; kInvalidArgument otherwise.
Result<RepairPoseSource> parse_repair_pose_source(const std::string& text);

struct TileRebuildSettings {
  RepairPoseSource pose_source = RepairPoseSource::kAuto;
  // A LOAM whose steps are mostly replaced by the localizer's gives the
  // localizer's chain anyway, but with its own (wrong) de-skew on top.
  double loam_max_untrusted_fraction = 0.2;

  LoamOdometryConfig loam;
  OccupancyFusionSettings fusion;
  NdtVoxelSettings ndt_voxel;
  NdtMatcherSettings ndt;

  // Anchors.
  int anchor_every = 2;  // NDT on every n-th sweep
  double anchor_leaf_m = 0.5;
  double anchor_min_inlier_fraction = 0.6;
  std::size_t anchor_min_inliers = 400;
  double anchor_max_offset_m = 2.0;       // from the localizer's pose: a larger jump is a false match
  double anchor_covariance_scale = 50.0;  // as the localizer's: NDT's Hessian assumes independent points
  double anchor_min_std_m = 0.02;
  double anchor_min_std_rad = 0.002;
  // Only sweeps with less than this fraction of their points in excluded
  // tiles make anchors: the rest of their view must be valid map.
  double anchor_max_excluded_fraction = 0.5;

  // LOAM relative factors: 1-sigma per sweep pair.
  double loam_std_m = 0.01;
  double loam_std_fraction = 0.01;  // of the sweep-to-sweep translation
  double loam_std_rad = 0.001;

  // LOAM steps checked against the localizer's relative motion over the
  // same sweep pair: a step further than this from it is a failed
  // registration (LOAM locked onto the wrong structure). The edge then
  // takes the localizer's relative motion with the looser sigmas below,
  // and LOAM restarts there. Sweeps LOAM refuses restart it the same way.
  // (Where LOAM is well constrained it agrees with the localizer to about
  // a centimetre a sweep; a degenerate street pulls it off by decimetres.)
  double max_step_disagreement_m = 0.05;
  double max_step_disagreement_fraction = 0.1;  // of the localizer's step
  double max_step_disagreement_rad = 0.01;
  double fallback_std_m = 0.1;
  double fallback_std_fraction = 0.05;  // of the step's translation
  double fallback_std_rad = 0.01;

  // The localizer's poses: their reported sigmas times this, floored.
  // When the NDT anchors are not on both sides of the tiles (before and
  // after the view), they cannot bound LOAM's drift at both seams: the
  // graph then uses no NDT anchor and holds every pose to the localizer
  // with its own (uninflated) uncertainty.
  double localizer_std_inflation = 2.0;
  double localizer_min_std_m = 0.1;
  double localizer_min_std_rad = 0.01;
  double localizer_z_std_m = 0.3;
  double localizer_tilt_std_rad = 0.02;

  PoseGraphSettings graph;

  // Fusion.
  int fuse_every = 2;
  int heldout_every = 5;
  double fusion_view_radius_m = 45.0;  // sweeps from further away are not fused
  double region_margin_m = 1.0;        // octree region beyond the tiles (rays that end just outside carve too)
  // Heights rebuilt: [default_z_min_m, default_z_max_m], widened to the
  // replaced tile's own heights plus z_margin_m.
  double z_margin_m = 1.0;
  double default_z_min_m = -5.0;
  double default_z_max_m = 50.0;
  double heldout_leaf_m = 0.4;
  double output_leaf_m = 0.0;  // extra voxel grid on the output (0: one point per fusion voxel)
  // The tile's current points that lie where no fused ray went (cubes of
  // keep_unobserved_cell_m: behind buildings, on roofs, beyond the
  // recording's view) are kept: a repair replaces what its recording saw
  // and nothing else, so the rebuilt tile is as complete as the one it
  // replaces. Observed space is the recording's alone (carved or
  // occupied). Only when the old tile was right where the recording saw it:
  // at least keep_unobserved_min_agreement of the rebuilt points have an
  // old point in their fusion voxel or a face neighbour (a corrupted or
  // displaced tile is wrong where it is not seen too). 0 keeps nothing of
  // the old tile.
  double keep_unobserved_cell_m = 0.5;
  double keep_unobserved_min_agreement = 0.7;
  // Unobserved vertical gaps of a fused wall up to this height are closed
  // (repair/vertical_gap_fill.hpp): the recording's rings leave bands on a
  // wall that a survey's scanner fills, and a wall top without the rows
  // below it reads to the robots' rim test as a surface the rays go through.
  // 0.4 m: the support block's voxel. 0 fills nothing.
  double fill_vertical_gap_m = 0.4;

  Status validate() const;
};

// A sweep kept for validation: de-skewed points in its lidar frame and the
// optimised pose.
struct HeldOutSweep {
  std::size_t scan_index = 0;
  double stamp_s = 0.0;
  Eigen::Isometry3d T_map_lidar = Eigen::Isometry3d::Identity();
  std::vector<Eigen::Vector3f> points_lidar;
};

struct TileRebuildStats {
  std::string pose_source;        // the source used: "loam", "localizer" or "trajectory"
  std::string pose_source_note;   // why (e.g. the LOAM fallback and its figures)
  std::size_t sweeps = 0;         // in the stretch
  std::size_t loam_sweeps = 0;    // registered by LOAM
  std::size_t loam_skipped = 0;   // LOAM refused (too few features); LOAM restarted after each
  std::size_t loam_rejected = 0;  // LOAM steps far from the localizer's motion (replaced by it)
  std::size_t loam_restarts = 0;
  std::string first_skip_reason;     // LOAM's message for the first refused sweep
  bool anchored_both_sides = false;  // NDT anchors before and after the view: used in the graph
  std::size_t anchor_attempts = 0;
  std::size_t anchors = 0;
  std::size_t anchors_before_view = 0, anchors_after_view = 0;
  std::size_t fused_sweeps = 0;
  std::size_t kept_unobserved_points = 0;  // of the old tiles, where no fused ray went
  std::size_t gap_filled_points = 0;       // inferred between rows of a fused wall (fill_vertical_gap_m)
  PoseGraphResult graph;
  double max_correction_m = 0.0;        // largest move of a pose by the graph (from LOAM's chain)
  double max_localizer_offset_m = 0.0;  // largest |graph - localizer| over the sweeps
  double loam_ms = 0.0, anchor_ms = 0.0, graph_ms = 0.0, fusion_ms = 0.0;
  FusionStats fusion;
};

struct TileRebuildResult {
  std::map<TileKey, TileCloud> clouds;  // one per requested tile (may be empty)
  std::vector<HeldOutSweep> heldout;
  // Optimised lidar poses of every LOAM sweep (for diagnostics and tests).
  std::vector<std::pair<std::size_t, Eigen::Isometry3d>> poses;
  std::vector<std::size_t> fused_scans;  // scan indices of the fused sweeps
  // The octree the clouds came from (diagnostics: what the sweeps did where).
  std::shared_ptr<const OccupancyFusion> fusion;
  TileRebuildStats stats;
};

// `tiles` are rebuilt; `excluded` (a superset of `tiles`, e.g. every flagged
// tile) are left out of the anchors' NDT target. kInvalidArgument for bad
// settings or a stretch outside the source; kFailedPrecondition when the
// stretch yields no anchor or no registered sweep.
Result<TileRebuildResult> rebuild_tiles(const RepairSweepSource& source, const std::vector<PoseEstimate>& trajectory,
                                        TileSource& map, const TileGrid& grid, const RepairStretch& stretch,
                                        const std::vector<TileKey>& tiles, const std::set<TileKey>& excluded,
                                        const TileRebuildSettings& settings = {});

}  // namespace fleetmap
