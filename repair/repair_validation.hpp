// Validation of rebuilt tiles before anything is committed (issue 6,
// "validate"): two independent checks that a tile is right.
//
//  Held-out sweeps. Sweeps that saw the tiles but were never fused
//  (repair/tile_rebuild.hpp keeps every n-th) are matched with NDT against
//  the rebuilt tiles plus their valid neighbours, starting at their
//  pose-graph pose. A good rebuild leaves them where the graph put them
//  (the residual), and their points fit the rebuilt tiles' distributions as
//  well as the neighbours' (the fraction of points within a Mahalanobis
//  gate of a cell, counted per side of the tile boundary). A rebuild from
//  misaligned sweeps fails both: the match pulls away, and the points that
//  land in the rebuilt tile fit worse than those in the intact map.
//
//  Completeness (issue 16, "the loop closes"). The held-out sweeps' returns
//  must be explained by the rebuilt map, as the robots' mismatch detector
//  will demand of it (localizer/tile_mismatch_monitor.hpp, "static
//  unsupported share"): a held-out point in a rebuilt tile is *unsupported*
//  when no point of the rebuilt tiles or of the valid map lies in the
//  3x3x3 block of completeness_voxel_m voxels around it (the detector's
//  support test, localizer/free_space_checker.hpp), and counts when it is
//  *static*: its voxel was hit by at least completeness_min_sweeps held-out
//  sweeps (a passing car is in one; the fusion rightly carved it). A tile
//  whose fused map lost structure the recording saw (sparse far returns
//  below the occupancy threshold, thin surfaces carved by rays beside
//  them) leaves such points, and the next robot would flag it again.
//  Judged over all held-out points and per held-out view (sweep), as the
//  detector judges windows: a gap seen from afar is a large share of the
//  few points of a distant view and a small share of all.
//
//  Seams. Where a rebuilt tile borders a valid tile, rebuilt points within
//  seam_band_m of the shared edge are compared with a local plane fitted
//  (PCA of the k nearest points) to the neighbour's points across the edge:
//  the point-to-plane distance is the "step" a robot would feel crossing
//  the seam. Non-planar neighbourhoods (edges, vegetation, lines of points
//  such as one ring on a wall) and planes that face the edge rather than
//  cross it are skipped.
//
// Thread safety: a pure function; reads the TileSource.
#pragma once

#include <cstddef>
#include <map>
#include <set>
#include <vector>

#include "localizer/ndt_matcher.hpp"
#include "localizer/voxel_stats.hpp"
#include "mapserver/tile_grid.hpp"
#include "mapserver/tile_source.hpp"
#include "repair/tile_rebuild.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap {

struct RepairValidationSettings {
  NdtVoxelSettings voxel;
  NdtMatcherSettings ndt;
  double inlier_mahalanobis2 = 7.81;  // chi-square(3) at 95 %
  double seam_band_m = 1.5;
  double seam_search_m = 1.0;
  int seam_k = 10;
  int seam_min_neighbours = 6;
  // A neighbourhood is a plane when its smallest eigenvalue is below this
  // fraction of the middle one and its RMS thickness below seam_max_thickness_m.
  double seam_planarity_ratio = 0.05;
  double seam_max_thickness_m = 0.05;
  // ...and it spreads in two directions: its middle eigenvalue is at least
  // this fraction of the largest. A line of points (one lidar ring on a
  // wall, a kerb's edge) is thin across both of its other axes, so PCA's
  // "normal" is any direction around the line, and a ring on a hedge
  // matched with the ground across the edge reads as a step of its height.
  double seam_min_spread_ratio = 0.05;
  // Both sides' planes must face the same way within acos(seam_min_normal_cos).
  double seam_min_normal_cos = 0.9;
  // Only surfaces that cross the edge can step there: a plane whose normal
  // is within acos(seam_max_edge_facing_cos) of the edge's own normal (a
  // facade along the edge) lies on one side of it, and the plane it finds
  // across is another surface (the demo's tile -1,-6, 6 mm from the true
  // scene, showed a 6 cm "step" to an exact neighbour that way: the two
  // faces of a recess 0.1-0.2 m apart).
  double seam_max_edge_facing_cos = 0.7;
  std::size_t seam_min_class_points = 10;
  double neighbour_context_m = 60.0;  // valid tiles this far around the rebuilt ones join the held-out target
  // Completeness (above).
  double completeness_voxel_m = 0.4;  // the detector's FreeSpaceSettings::resolution_m
  std::uint32_t completeness_min_sweeps = 2;
  // A held-out view of a tile is judged alone from this many of its points
  // in the tile (held-out sweeps are downsampled to heldout_leaf_m voxels).
  std::size_t completeness_min_view_points = 20;
  Status validate() const;
};

struct HeldOutFigures {
  std::size_t sweeps = 0;
  std::size_t converged = 0;
  double median_residual_m = 0.0;  // |NDT - graph| translation
  double max_residual_m = 0.0;
  double median_residual_rad = 0.0;
  double mean_score = 0.0;  // NDT score per point
};

struct TileFit {
  std::size_t points = 0;  // held-out points that fell in the tile(s)
  std::size_t inliers = 0;
  double inlier_fraction() const {
    return points == 0 ? 0.0 : static_cast<double>(inliers) / static_cast<double>(points);
  }
};

struct SeamFigures {
  TileKey neighbour;
  std::size_t points = 0;  // rebuilt points with a planar neighbourhood across the edge
  double mean_abs_m = 0.0;
  // The larger of the two medians below (each over at least
  // seam_min_class_points points): ground dominates an edge's points, and a
  // horizontal shift only shows on walls, so the two are judged apart.
  double median_abs_m = 0.0;
  double median_abs_ground_m = 0.0;  // neighbourhoods with a near-vertical normal
  double median_abs_walls_m = 0.0;   // the others (walls, poles, facades)
  std::size_t ground_points = 0, wall_points = 0;
  double mean_signed_m = 0.0;  // along the neighbour's plane normal (sign is arbitrary per plane; a bias shows a shift)
};

// Held-out points of a tile the rebuilt map does not explain (see above).
struct TileCompleteness {
  std::size_t points = 0;            // held-out points in the tile (at their matched poses)
  std::size_t unsupported = 0;       // ...static and without map near
  std::size_t views = 0;             // held-out sweeps with >= completeness_min_view_points in the tile
  double worst_view_fraction = 0.0;  // the largest unsupported share over those views
  double fraction() const { return points == 0 ? 0.0 : static_cast<double>(unsupported) / static_cast<double>(points); }
};

struct TileValidation {
  TileKey key;
  std::size_t points = 0;
  TileFit rebuilt_fit;    // held-out points in this tile
  TileFit neighbour_fit;  // held-out points in the valid tiles, same sweeps
  TileCompleteness completeness;
  std::vector<SeamFigures> seams;
  // The worst edge's median |step| (0 with no valid neighbour), and how many
  // points measured it in total.
  double seam_step_m = 0.0;
  std::size_t seam_points = 0;
  // The same over every tile rebuilt with this one (one fusion of the same
  // sweeps at the same poses): the seams of the repaired area as a whole
  // with the valid map. An interior tile, all of whose edges border other
  // rebuilt tiles or empty ground, is judged by these.
  double region_seam_step_m = 0.0;
  std::size_t region_seam_points = 0;
};

struct RepairValidation {
  HeldOutFigures heldout;
  std::map<TileKey, TileValidation> tiles;
};

// `rebuilt` are the new clouds (keys = tiles), `excluded` every tile that
// is not valid map (flagged ones, including the rebuilt tiles' old heads).
Result<RepairValidation> validate_repair(const std::map<TileKey, TileCloud>& rebuilt,
                                         const std::vector<HeldOutSweep>& heldout, TileSource& map,
                                         const TileGrid& grid, const std::set<TileKey>& excluded,
                                         const RepairValidationSettings& settings = {});

// The seam figures of one rebuilt tile against one neighbour's cloud (both
// relative to their own tile origins). Exposed for tests.
SeamFigures measure_seam(const TileCloud& rebuilt, const TileCloud& neighbour, const TileGrid& grid,
                         const RepairValidationSettings& settings);

}  // namespace fleetmap
