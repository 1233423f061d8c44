// FeatureVoxelMap: the sliding local map of LOAM's mapping step (Zhang &
// Singh 2014, Section VI) kept in voxel-hash cells instead of LOAM's cube
// of point clouds re-indexed by a kd-tree every sweep.
//
// Points live in cells of `cell_size_m` (keys packed as in
// localizer/voxel_key.hpp); a cell holds at most kMaxPointsPerCell points no
// closer than `min_spacing_m` to each other, which downsamples the map as it
// grows without a separate filter (kiss-icp's VoxelHashMap idea). Cells far
// from the robot are dropped so the map slides along with it. k-NN looks at
// the 2x2x2 cells nearest the query, so results are exact within half a
// cell size (the reach of a neighbourhood).
//
// Thread safety: knn() is const and may run concurrently; insert() and
// remove_far() need exclusive access.
#pragma once

#include <array>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fleetmap {

class FeatureVoxelMap {
 public:
  static constexpr int kMaxPointsPerCell = 20;
  static constexpr int kMaxK = 8;

  FeatureVoxelMap(double cell_size_m, double min_spacing_m);

  // Inserts points given in a sensor frame, transformed by T_map_sensor.
  void insert(const std::vector<Eigen::Vector3f>& points_sensor, const Eigen::Isometry3d& T_map_sensor);

  // Drops every cell whose centre is further than radius_m from centre_m.
  void remove_far(const Eigen::Vector3d& centre_m, double radius_m);

  // Up to k (<= kMaxK, <= one cell size away; exact within half a cell) nearest map points to q, sorted
  // by distance into out_points/out_dist2 (arrays of at least k). Returns the count.
  int knn(const Eigen::Vector3f& q_m, int k, Eigen::Vector3f* out_points, float* out_dist2) const;

  void clear() { cells_.clear(); }
  std::size_t cell_count() const { return cells_.size(); }
  std::size_t point_count() const;
  double cell_size_m() const { return cell_size_m_; }

 private:
  struct Cell {
    std::array<Eigen::Vector3f, kMaxPointsPerCell> points;
    std::uint8_t count = 0;
  };
  double cell_size_m_;
  float min_spacing2_;
  std::unordered_map<std::uint64_t, Cell> cells_;
};

}  // namespace fleetmap
