// OccupancyFusion: rebuilds the geometry of a region from registered lidar
// sweeps with an occupancy octree (OctoMap: Hornung et al., Autonomous
// Robots 2013), so that what the sweeps see *through* is carved away.
//
// Why occupancy rather than stacking points: a repaired tile must drop
// stale geometry (a wall that was torn down: rays now pass through it) and
// must not bake in what moved during the drive (a car, a pedestrian: the
// voxels they filled for a few sweeps are crossed by later rays and their
// log-odds fall back below the threshold). Every sweep is one update in
// OctoMap's sense (computeUpdate: a voxel hit in this sweep is not also
// freed by it), each ray a hit at its end point and misses on the way.
//
// Only the region being rebuilt matters, so every ray is clipped to the
// region box first (slab test, Kay & Kajiya 1986) and traced only inside
// it: a sweep costs its rays' length inside the box, not their full range.
// Free-space carving stops `free_stop_m` short of the end point: a ray that
// grazes the ground at a shallow angle crosses the ground's voxel layer for
// a metre or more before it ends, and would otherwise erase it.
//
// A ray is no evidence against a voxel that its own sweep hit near by
// (within one support cell of support_cell_m, the robots' mismatch
// detector's support test, localizer/free_space_checker.hpp): a surface
// that is still there is hit by the rays that meet it, so the rays of the
// same sweep that graze it, pass beside a thin or sparse one (a fence, a
// pole, a hedge's gaps, far ground crossed by the rings) or through a voxel
// it only partly fills are not evidence that it is gone. A car that drove
// on, a wall torn down, are not hit near the voxel by the later sweeps
// whose rays cross it, and are carved as before. OctoMap's update alone
// erased such structure over a drive (Hornung et al. 2013 discuss the
// same loss for sparse, grazing scans).
//
// Output: for every occupied voxel inside a query box, the mean of the hit
// points that fell into it (the voxel centre would cost up to half a voxel
// of accuracy; the mean of a flat surface's hits lies on the surface).
//
// Thread safety: not thread-safe (one fusion per region).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap {

struct AlignedBox3d {
  Eigen::Vector3d min_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d max_m = Eigen::Vector3d::Zero();
  bool contains(const Eigen::Vector3d& p) const {
    return (p.array() >= min_m.array()).all() && (p.array() < max_m.array()).all();
  }
};

struct OccupancyFusionSettings {
  double resolution_m = 0.1;
  double min_range_m = 1.0;   // closer returns are the robot itself
  double max_range_m = 80.0;  // further returns are too sparse and noisy to map
  // OctoMap's sensor model (its defaults are 0.7 / 0.4 / 0.12 / 0.97 / 0.5).
  double prob_hit = 0.7;
  double prob_miss = 0.4;
  double clamp_min = 0.12;
  double clamp_max = 0.97;
  double occupied_threshold = 0.5;
  double free_stop_m = 0.3;
  // Support cells (above); 0 carves with every ray, as OctoMap does.
  double support_cell_m = 0.4;
  // An occupied voxel needs at least this many hits over all sweeps (one
  // stray return is noise, not a surface).
  std::uint32_t min_hits = 2;

  Status validate() const;
};

struct FusionStats {
  std::size_t sweeps = 0;
  std::size_t rays = 0;            // rays that touched the region
  std::size_t hits_in_region = 0;  // end points inside it
  std::size_t free_updates = 0;
  std::size_t supported_free_skipped = 0;  // free updates skipped: the sweep hit near the voxel
  std::size_t occupied_updates = 0;
};

struct FusedPoint {
  Eigen::Vector3d position_m;  // mean of the hits in the voxel, map frame
  std::uint32_t hits = 0;
  float occupancy = 0.0f;  // final probability of the voxel
};

// What the fused sweeps did in one voxel (diagnostics: why a place the
// recording hit is or is not in the output).
struct VoxelEvidence {
  std::uint32_t hits = 0;    // end points in the voxel, over all sweeps
  std::uint32_t sweeps = 0;  // sweeps with at least one of them
  bool touched = false;      // some ray of the fused sweeps reached the voxel (hit or carved)
  float occupancy = 0.5f;    // its probability (0.5: never updated)
  bool occupied = false;     // in the output of occupied()
};

class OccupancyFusion {
 public:
  // kInvalidArgument for invalid settings or an empty / inverted region.
  static Result<std::unique_ptr<OccupancyFusion>> create(const OccupancyFusionSettings& settings,
                                                         const AlignedBox3d& region);
  ~OccupancyFusion();

  // One sweep: end points in the map frame, measured from `origin_m`.
  // Non-finite points are skipped.
  void insert_sweep(const Eigen::Vector3d& origin_m, const std::vector<Eigen::Vector3d>& points_m);

  // Occupied voxels whose centre lies in `box` (map frame), ordered by key.
  std::vector<FusedPoint> occupied(const AlignedBox3d& box) const;

  // Which of `points_m` lie in space no ray of the fused sweeps touched,
  // judged in cubes of cell_m (a multiple of the resolution; rays of a
  // spinning lidar leave most fine voxels of a surface they scan
  // untouched, so a fine voxel says little): `unobserved` gets one flag
  // per point. What the sweeps never saw, they cannot vouch for either way.
  void unobserved(const std::vector<Eigen::Vector3d>& points_m, double cell_m, std::vector<bool>& unobserved) const;

  // The voxel containing p_m (map frame).
  VoxelEvidence evidence_at(const Eigen::Vector3d& p_m) const;

  const FusionStats& stats() const { return stats_; }
  const OccupancyFusionSettings& settings() const { return settings_; }
  const AlignedBox3d& region() const { return region_; }

 private:
  struct Impl;
  int support_cells() const;  // support cell edge in voxels, 0: off
  OccupancyFusion(const OccupancyFusionSettings& settings, const AlignedBox3d& region);
  OccupancyFusionSettings settings_;
  AlignedBox3d region_;
  std::unique_ptr<Impl> impl_;
  FusionStats stats_;
};

}  // namespace fleetmap
