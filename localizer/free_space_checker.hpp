// FreeSpaceChecker: finds map geometry the lidar sees through.
//
// A lidar beam that returns from range r proves the space between the sensor
// and (almost) r empty. Where the map has occupied voxels along that
// stretch, the map holds something the world no longer has — a demolished
// wall, points displaced by a bad merge, spurious points — the "free-space
// violation" of change detection by ray casting (the inverse sensor model of
// occupancy mapping: Moravec & Elfes 1985; OctoMap, Hornung et al. 2013).
//
// Per resident tile the occupied voxels of the tile's map points (an
// occupancy grid in OctoMap's key space, held as a VoxelColumnIndex: the
// leaves an occupancy octree of those points would hold, looked up in
// constant time) are built once when the tile loads (add_tile, on the tile
// loader's thread, off the matcher's path). check() casts a bounded
// subsample of a scan's rays through them (3D-DDA over OctoMap's keys,
// VoxelRayWalk) and counts, per tile, the rays that crossed the tile and those
// that crossed at least one of its occupied voxels.
//
// Where a ray stops: short of its hit by stop_margin_m (range noise, pose
// error, the voxel the hit itself lies in), and where it is still
// surface_clearance_m away from the surface it hit: a beam meeting a
// facade or the ground at a grazing angle runs for metres just beside the
// surface's voxels, and those metres prove nothing. The stop distance is
// clearance / |cos(angle between the ray and the surface normal)|, with
// the normal given per hit when the caller knows it (the map's NDT cell at
// the hit), and for beams pointing down also the ground's (vertical) — the
// more grazing of the two — capped at max_stop_margin_m.
//
// Frames: the voxel grids are in the map frame (OctoMap's 16-bit keys cover
// ±32768 · resolution_m, 13 km at 0.4 m: more than a map frame's 10 km).
// The resolution must divide the tile size so each voxel lies in one
// tile and the tile of a ray key is exact integer arithmetic.
//
// Thread safety: add_tile / remove_tile may be called from any thread, also
// while check() runs; check() itself from one thread at a time (it reuses
// per-thread scratch) and runs its rays in parallel (TBB, its own arena of
// num_threads) on immutable voxel grids.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "mapserver/survey_viewpoints.hpp"
#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"
#include "storage/tile_key.hpp"

namespace fleetmap {

class VoxelRayWalk;
struct HitVoxelKeys;

struct FreeSpaceSettings {
  double resolution_m = 0.4;               // must divide the tile size
  std::uint32_t min_points_per_voxel = 1;  // map points that make a voxel occupied
  double stop_margin_m = 0.8;              // a ray stops this far short of its hit
  double surface_clearance_m = 0.8;        // ...and this far from the surface it hit
  double max_stop_margin_m = 15.0;         // grazing rays: the stop distance is capped here
  // A violation needs the ray to go through the map's surface in the voxel,
  // not beside it: it must pass within point_clearance_m of one of the
  // voxel's map points before its stop point, and where the voxel's points
  // are planar (smallest covariance eigenvalue <= planarity_ratio * the
  // middle one) at |cos(ray, normal)| >= min_incidence_cos: grazing rays,
  // rays clipping a corner, an edge or the side of a pole prove nothing.
  double point_clearance_m = 0.1;
  double planarity_ratio = 0.1;
  double min_incidence_cos = 0.3;  // 72.5 deg from the normal
  // ...and through the surface's interior, not past its rim: a ray that
  // skims over the top of a wall, a ledge or a kerb passes within
  // point_clearance_m of the rim's points although the surface lies wholly
  // on one side of it. Around the point where the ray comes closest to the
  // map (a sphere of edge_radius_m, over the 3x3x3 voxel block) the map
  // points' offsets perpendicular to the ray are averaged: through a
  // surface they spread on all sides (mean ~0), past a rim they lie on one
  // side (a half disc's centroid sits at 4/(3 pi) = 0.42 of its radius).
  // Edge when the mean offset is >= edge_centroid_ratio * edge_radius_m
  // and at least edge_min_points points are there; fewer points (a
  // spurious point floating in free space, a sparse fog of displaced
  // points) are judged by the clearance alone. edge_radius_m 0 turns it off.
  double edge_radius_m = 0.3;
  double edge_centroid_ratio = 0.3;
  std::uint32_t edge_min_points = 4;
  // A rim the survey sampled sparsely (a fence's top rail or a car's roof
  // far from the survey: a few points a voxel) has fewer than
  // edge_min_points within edge_radius_m; then the same test runs over
  // the wider sphere of edge_sparse_radius_m (within the 3x3x3 block), so
  // a ray skimming over it is still judged by which side the map lies on.
  // An isolated spurious point has no neighbours there either and stays a
  // violation. 0 turns it off.
  double edge_sparse_radius_m = 0.6;
  // ...and the ray passes beside the surface, not through it, where all
  // those points lie on one side of it: along some direction square to
  // the ray none reaches past it by more than side_tolerance_m (the
  // surface's own spread: survey range noise and registration jitter). A
  // beam that skims over a car's roof or a container's top at a degree or
  // two runs within point_clearance_m of the top's points for metres with
  // the top spread out to both sides along and across it, so the centroid
  // above stays near the ray; every point is still below it. 0 turns it
  // off.
  double side_tolerance_m = 0.02;
  // ...and where the voxel itself has no normal (fewer than 5 points, or
  // an edge holding two faces), the incidence test runs on the plane of
  // those points: a sparsely surveyed fence met at 9 degrees is as grazing
  // as a densely surveyed one.
  bool neighbourhood_incidence = true;
  double max_ray_length_m = 50.0;  // longer rays are skipped (sparse, far beyond the tiles judged)
  // Support: an occupied voxel a ray crosses is only a violation when none
  // of the scan's own hits lies within support_radius_voxels of it (its
  // 3x3x3 block for 1). A surface that is still there is hit by the rays
  // that meet it, so a ray grazing it, clipping its edge or passing through
  // a voxel it only partly fills finds hits next to the voxel it crossed;
  // a demolished wall or a spurious point has none. 0 turns it off.
  int support_radius_voxels = 1;
  // ...counting the hits of the last support_scans scans given to check(),
  // this one included (5: the monitor's 0.5 s window at 10 Hz). A surface
  // that returns to only some of the rays that meet it is still hit within
  // the window though not in every scan: glass lets a share of the beams
  // through and returns weakly, a chain-link fence or a crown's outer
  // leaves stop a ray by chance (Beer-Lambert), a roof seen at a grazing
  // angle is sampled by a ring now and then. A demolished wall or a
  // spurious point is hit by no ray of any scan. 1: this scan's hits only.
  std::uint32_t support_scans = 5;
  // Permeable structure: a voxel whose map points fill space rather than
  // lie on surfaces is a volume of scatterers. Foliage is surveyed that
  // way: a lidar beam entering a canopy or a hedge returns from a random
  // depth inside it or passes through (Beer-Lambert transmission; the
  // survey saw it from many places), so a ray through such a voxel is what
  // the volume does, not a sign that the map holds something the world has
  // not. Those crossings are counted as permeable_rays and never as
  // violations. The test is the scatter saliency of a point neighbourhood
  // (Lalonde et al. 2006, "Natural terrain classification using
  // three-dimensional ladar data"): at least volume_min_points points,
  // the thinnest spread >= volume_isotropy times the widest (variances;
  // a plane at 2 cm of noise in a 0.4 m voxel is ~0.03, an L of two faces
  // ~0.25, a fill ~0.6), and filled along every principal axis: at least
  // volume_min_central_share of the points in the middle half of their
  // range along it (a uniform fill 0.5; the two faces of a thin wall, one
  // voxel holding both, almost none). A map too sparse to judge and
  // sparse spurious points stay solid. volume_isotropy above 1 turns it
  // off.
  std::uint32_t volume_min_points = 12;
  double volume_isotropy = 0.2;
  double volume_min_central_share = 0.42;
  // Columns of the map's horizon (map_horizon): occupied voxels pooled in
  // square xy cells of this size per tile.
  double coverage_column_m = 2.0;
  // hidden_from_survey: also count a place outside every in-range survey
  // viewpoint's vertical field of view as unseen. Off: on the held-out
  // worlds it added false flags (docs/results.md, session 11).
  bool survey_field_of_view = false;
  // hidden_from_survey, viewpoints that know their beams: a place counts as
  // seen from one only if a beam passed within survey_sample_reach_m of
  // it (SurveyReach): between a far survey's rings nothing was sampled.
  bool survey_beam_pattern = true;
  // ...and a beam passing over a place counts only if it comes down onto it
  // within survey_sample_reach_m (SurveyReach::tops_need_a_descending_beam).
  bool survey_tops_need_a_descending_beam = true;
  // hidden_from_survey: false (the default) takes a survey's line of sight
  // through a tile rebuilt since (TileContent::kLater) as unknown, not clear:
  // places behind a repaired tile are no longer judged as surveyed because
  // the rebuilt tile lacks what blocked the survey (docs/results.md, session
  // 21). true: the lines are walked through the rebuilt points as through
  // the survey's (before session 21).
  bool survey_sights_through_later_tiles = false;
  // A crossing of a solid voxel whose occupied neighbours are mostly
  // permeable (at least 3) is the fringe of foliage
  // (TileRayCounts::foliage_rays), not a violation.
  bool foliage_fringe = true;
  // Half a voxel: that beam's return would have landed in the place's own
  // voxel or the next, inside its support block.
  double survey_sample_reach_m = 0.2;
  // The survey sensor's unknown tilt, +- deg, where its beams land on level
  // places (SurveyReach::attitude_deg): twice the simulator's per-sweep
  // jitter (0.05 deg); the road's grade shows in the path's heights. 0.3
  // (the grade too) cost latency on corrupted runs (docs/results.md, session 20).
  double survey_attitude_deg = 0.1;
  std::size_t max_rays = 600;  // per scan: the scan's rays are subsampled to this
  // How the max_rays are chosen (select_ray_hits): 0, every stride-th hit;
  // > 0, with probability ~ range^this (2: equal area of surface a ray,
  // the far tiles' share of the budget). Off: on by measurement only.
  double ray_range_exponent = 0.0;
  int num_threads = 0;  // ray casting threads; 0: TBB's default
  // Rays are also counted per region of a tile, a region_grid x region_grid
  // grid of squares (TileRayCounts::region_*), for a sub-tile test of small
  // damage (TileMismatchSettings::region_grid sets it). 1: the tile only.
  int region_grid = 1;

  Status validate() const;
};

// The most regions a tile is cut into (FreeSpaceSettings::region_grid 4).
constexpr int kMaxTileRegions = 16;

// What the rays of one scan found in one tile.
struct TileRayCounts {
  TileKey key;
  std::uint32_t rays = 0;             // rays that crossed this tile's octree
  std::uint32_t violating_rays = 0;   // ...and passed through at least one occupied voxel of it
  std::uint32_t violated_voxels = 0;  // occupied voxels passed through (a ray may count several)
  // Rays that crossed an occupied voxel of the tile the scan's hits support
  // (grazing a surface that is there), and none that is unsupported: not
  // evidence, kept to show how much the support test removes.
  std::uint32_t supported_rays = 0;
  // Rays that crossed a permeable (volumetric) voxel of the tile: what
  // foliage lets through. Not evidence either way.
  std::uint32_t permeable_rays = 0;
  // Rays whose only crossings of the map's surface lie in voxels next to
  // permeable ones: the fringe of a crown or hedge (too few points for the
  // volume test), which a canopy that lost its leaves lets through. A
  // vegetation change, not a violation (not in violating_rays).
  std::uint32_t foliage_rays = 0;
  // Per region of the tile (FreeSpaceSettings::region_grid > 1, row-major
  // from the tile's south-west corner): rays that crossed the region, and
  // those of them that violated a voxel in it. A ray crossing several
  // regions counts in each.
  std::array<std::uint32_t, kMaxTileRegions> region_rays{};
  std::array<std::uint32_t, kMaxTileRegions> region_violating_rays{};
};

// One crossing check() counted as a violation, for a caller that counts the
// violated places across scans (TileMismatchMonitor's violated places): the
// ray (the index of its hit in hits_m) and the voxel (its OctoMap key, packed).
struct ViolatedVoxel {
  TileKey tile;
  std::uint32_t ray = 0;
  std::uint64_t voxel = 0;
};

class FreeSpaceChecker {
 public:
  // kInvalidArgument for invalid settings or a resolution that does not
  // divide the tile size.
  static Result<std::unique_ptr<FreeSpaceChecker>> create(const FreeSpaceSettings& settings, double tile_size_m);
  ~FreeSpaceChecker();
  FreeSpaceChecker(const FreeSpaceChecker&) = delete;
  FreeSpaceChecker& operator=(const FreeSpaceChecker&) = delete;

  const FreeSpaceSettings& settings() const { return settings_; }

  // Builds the occupied voxels of one tile (points relative to the tile
  // origin, as TileCloud holds them) and replaces any previous one of that
  // key. Cost ~ the tile's points; call it where tiles are loaded.
  // content: whether the version's points are the survey's or a later
  // recording's (hidden_from_survey, survey_sights_through_later_tiles).
  enum class TileContent : std::uint8_t { kSurvey, kLater };
  Status add_tile(const TileCloud& cloud, TileContent content = TileContent::kSurvey);
  void remove_tile(TileKey key);
  // add_tile in two halves, for a tile loaded ahead of when it is needed:
  // prepare_tile builds its voxels now (the same work) and holds them, so
  // that add_tile of the same cloud object only puts them in place.
  // drop_prepared_tile forgets them (the tile was not taken after all).
  Status prepare_tile(const TileCloud& cloud, TileContent content = TileContent::kSurvey);
  void drop_prepared_tile(TileKey key);
  std::size_t prepared_tiles() const;
  bool has_tile(TileKey key) const;
  std::size_t tile_count() const;
  // Occupied voxels of a tile (0 when absent), for diagnostics.
  std::size_t occupied_voxels(TileKey key) const;
  // ...of which permeable (volume_* settings), for diagnostics and tests.
  std::size_t permeable_voxels(TileKey key) const;
  // Resident tiles that carry their own viewpoints (TileCloud::viewpoints).
  std::size_t tiles_with_viewpoints() const;

  // Casts rays from the sensor origin to each hit (map frame), subsampled
  // to settings.max_rays, and returns per-tile counts (only tiles some ray
  // crossed), sorted by key. The scan's hits also support the crossings of
  // the next support_scans - 1 calls that cast rays (a call with no hits or
  // no resident tile returns early and leaves them as they were).
  // `surface_normals`, when given, holds one unit
  // normal per hit of the surface it lies on (zero when unknown).
  // `violated`, when given, receives every violating crossing (any order).
  // kInvalidArgument for a non-finite origin or a normal list of another size.
  // `keys`, when given: hit_keys() of these hits, so they are not keyed
  // and sorted again (kInvalidArgument when computed from another count).
  Result<std::vector<TileRayCounts>> check(const Eigen::Vector3d& origin_m, const std::vector<Eigen::Vector3d>& hits_m,
                                           const std::vector<Eigen::Vector3f>* surface_normals = nullptr,
                                           std::vector<ViolatedVoxel>* violated = nullptr,
                                           const HitVoxelKeys* keys = nullptr) const;
  // The hits check() casts rays to from origin_m (select_ray_hits with
  // these settings), ascending, so a caller need only know the normals of
  // those. `weights` is scratch; no allocation once both have the capacity.
  void select_rays(const Eigen::Vector3d& origin_m, const std::vector<Eigen::Vector3d>& hits_m,
                   std::vector<std::uint32_t>& chosen, std::vector<float>& weights) const;
  // With ray_range_exponent 0 those are hits_m[0], [stride], [2 stride], ...
  // for this stride (>= 1).
  std::size_t ray_stride(std::size_t hits) const {
    return hits <= settings_.max_rays ? 1 : (hits + settings_.max_rays - 1) / settings_.max_rays;
  }

  // Map support of each point (map frame): kSupported when the map has an
  // occupied voxel within support_radius_voxels of it, kUnsupported when it
  // has none (the world has something the map has not), kNoTile when the
  // point's tile has no octree here. Resizes `out`; parallel, no allocation
  // once `out` has the capacity.
  enum class PointSupport : std::uint8_t { kNoTile = 0, kSupported, kUnsupported };
  void map_support(const std::vector<Eigen::Vector3d>& points_m, std::vector<PointSupport>& out) const;
  // The same for the hits `keys` were computed from (hit_keys), each
  // distinct voxel judged once; `out` gets one entry per hit.
  void map_support(const HitVoxelKeys& keys, std::vector<PointSupport>& out) const;
  // The hits' voxels (OctoMap keys at resolution_m), sorted, for the two
  // calls above and check(); no allocation once `out` has grown.
  void hit_keys(const std::vector<Eigen::Vector3d>& hits_m, HitVoxelKeys& out) const;

  // The map's horizon around origin_m: for each of horizon_m.size() equal
  // azimuth sectors (sector 0 starts at -pi, counter-clockwise), the
  // largest horizontal distance from origin_m to the far side of an
  // occupied coverage column of a resident tile (0 where there is none).
  // Where the survey's range ended, so does the map. No allocation.
  // `wanted` (one flag per sector, or null: all): only those sectors are
  // asked for; they come out as without it, the others may stay lower
  // (tiles whose columns cannot reach a wanted sector are skipped).
  void map_horizon(const Eigen::Vector3d& origin_m, std::vector<float>& horizon_m,
                   const std::vector<std::uint8_t>* wanted = nullptr) const;

  // For each points_m[i] with ask[i] set: whether its ray from origin_m
  // crosses a permeable (foliage) voxel before the last stop_margin_m
  // (seen_through_foliage[i]). What a beam reaches through foliage it
  // reaches by chance (Beer-Lambert), and so did the survey's: its absence
  // from the map says nothing. Parallel; `seen_through_foliage` is resized.
  void seen_through_foliage(const Eigen::Vector3d& origin_m, const std::vector<Eigen::Vector3d>& points_m,
                            const std::vector<std::uint8_t>& ask,
                            std::vector<std::uint8_t>& seen_through_foliage) const;

  // For each points_m[i] with ask[i] set: whether the survey could not have
  // seen it (hidden[i]): no survey viewpoint within its range reaches it, or
  // the lines of sight from up to max_viewpoints of those that do (spread
  // along the survey's path) all go through a mapped surface or a permeable
  // voxel short of it (the free-space crossing test, stop_margin_m before
  // the point). The map has no points there because the survey never saw
  // the place, not because it is empty. Lines through tiles not resident
  // count as clear. The viewpoints are those the point's tile version
  // carries (TileCloud::viewpoints: the survey's, or a repair recording's),
  // else `fallback` (a map-wide list; may be null); a point with neither is
  // not hidden. Parallel; `hidden` is resized.
  // A line from survey viewpoints (those of a tile of survey content, or
  // the fallback) through a tile whose content is later (add_tile's
  // TileContent::kLater, a rebuilt tile) is not a line of sight, unless
  // survey_sights_through_later_tiles: what stood in the survey's way there
  // is unknown (the rebuilt points are what a later recording saw, and where
  // it saw nothing the tile is empty), so the place may have been hidden.
  // seen_now (may be null): surfaces this run has seen where the map has
  // none (VoxelKey::packed at resolution_m, sorted), which stop a line of
  // sight as a mapped surface does (seen_surfaces.hpp), except in the
  // point's own tile and within seen_min_distance_m of it. face_normals
  // (per point, zero where unknown): only viewpoints in front of the steep
  // face a point lies on reach it (SurveyReach::face_normal).
  void hidden_from_survey(const SurveyViewpoints* fallback, std::size_t max_viewpoints,
                          const std::vector<Eigen::Vector3d>& points_m, const std::vector<std::uint8_t>& ask,
                          std::vector<std::uint8_t>& hidden, const std::vector<std::uint64_t>* seen_now = nullptr,
                          double seen_min_distance_m = 0.0,
                          const std::vector<Eigen::Vector3f>* face_normals = nullptr) const;

  // Whether a permeable (volumetric) voxel of a resident tile lies within
  // radius_voxels (Chebyshev) of the voxel holding p_m: foliage near it.
  bool permeable_near(const Eigen::Vector3d& p_m, int radius_voxels) const;

  // What the map holds around one voxel named by its packed key (as
  // ViolatedVoxel names it), within radius_voxels (Chebyshev, itself
  // excluded): for a caller that weighs a violation by what the survey saw
  // there (free_space_voxel_context.cpp). Zero counts where no tile is resident.
  struct VoxelContext {
    std::uint32_t points = 0;     // map points in the voxel itself
    bool planar = false;          // ...with a normal (a surface patch)
    std::uint32_t occupied = 0;   // occupied voxels around it
    std::uint32_t permeable = 0;  // ...of which permeable (foliage)
  };
  VoxelContext voxel_context(std::uint64_t packed_key, int radius_voxels) const;
  // The region of its tile (TileRayCounts::region_*) a voxel lies in
  // (ViolatedVoxel::voxel's packing); 0 with region_grid 1.
  int region_of(std::uint64_t packed_key) const;

 private:
  struct TileTree;
  struct Scratch;
  FreeSpaceChecker(const FreeSpaceSettings& settings, double tile_size_m, std::int32_t voxels_per_tile);
  // The permeable-voxel test (volume_* settings) on one voxel's points,
  // keys[begin, end) into cloud.points, with their mean and covariance.
  // The occupied voxels of one tile (add_tile's work, without storing it).
  Result<std::shared_ptr<const TileTree>> build_tile(const TileCloud& cloud, TileContent content) const;
  bool is_scattered_volume(const TileCloud& cloud, const std::vector<std::pair<std::uint64_t, std::uint32_t>>& keys,
                           std::size_t begin, std::size_t end, const Eigen::Vector3d& mean,
                           const Eigen::Matrix3d& covariance) const;

  const FreeSpaceSettings settings_;
  const double tile_size_m_;
  const std::int32_t voxels_per_tile_;
  std::unique_ptr<const VoxelRayWalk> ray_walk_;  // OctoMap's key space: keys of points, rays' keys
  std::unique_ptr<Scratch> scratch_;              // per-thread counts, reused scan after scan

  mutable std::mutex mutex_;
  std::map<TileKey, std::shared_ptr<const TileTree>> tiles_;
  std::size_t tiles_with_viewpoints_ = 0;
  // prepare_tile's, by key: the cloud they were built from, and the voxels.
  std::map<TileKey, std::pair<const TileCloud*, std::shared_ptr<const TileTree>>> prepared_;
};

}  // namespace fleetmap
