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
  std::size_t occupied_updates = 0;
};

struct FusedPoint {
  Eigen::Vector3d position_m;  // mean of the hits in the voxel, map frame
  std::uint32_t hits = 0;
  float occupancy = 0.0f;  // final probability of the voxel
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

  const FusionStats& stats() const { return stats_; }
  const AlignedBox3d& region() const { return region_; }

 private:
  struct Impl;
  OccupancyFusion(const OccupancyFusionSettings& settings, const AlignedBox3d& region);
  OccupancyFusionSettings settings_;
  AlignedBox3d region_;
  std::unique_ptr<Impl> impl_;
  FusionStats stats_;
};

}  // namespace fleetmap
