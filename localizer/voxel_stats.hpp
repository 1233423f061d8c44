// Voxel statistics for the normal distributions transform: per voxel the
// count, sum and sum of outer products of its points (Biber & Strasser 2003,
// "The normal distributions transform"; Magnusson 2009, thesis section 6.1).
//
// Sums are kept in double relative to the voxel's own centre, so a voxel far
// from the frame origin (1e6 m) loses no precision and two sets of statistics
// of the same voxel add exactly: merging tiles, threads or passes is a sum.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "localizer/voxel_key.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct VoxelStats {
  std::uint32_t count = 0;
  Eigen::Vector3d sum_m = Eigen::Vector3d::Zero();          // sum of (p - centre)
  Eigen::Matrix3d sum_outer_m2 = Eigen::Matrix3d::Zero();   // sum of (p - centre)(p - centre)^T

  void add(const Eigen::Vector3d& offset_from_center_m) {
    ++count;
    sum_m += offset_from_center_m;
    sum_outer_m2.noalias() += offset_from_center_m * offset_from_center_m.transpose();
  }
  VoxelStats& operator+=(const VoxelStats& other) {
    count += other.count;
    sum_m += other.sum_m;
    sum_outer_m2 += other.sum_outer_m2;
    return *this;
  }

  // Mean relative to the voxel centre. Requires count > 0.
  Eigen::Vector3d mean_offset_m() const { return sum_m / static_cast<double>(count); }
  // Unbiased sample covariance. Requires count > 1.
  Eigen::Matrix3d covariance_m2() const {
    const double n = static_cast<double>(count);
    const Eigen::Vector3d mean = sum_m / n;
    return (sum_outer_m2 - n * mean * mean.transpose()) / (n - 1.0);
  }
};

struct VoxelStatsEntry {
  VoxelKey key;
  VoxelStats stats;
};

// Statistics of every occupied voxel of `points_m` (coordinates in the frame
// whose voxel grid is meant, e.g. the map frame), sorted by key. Non-finite
// points and points outside VoxelKey's valid range are skipped and counted in
// `*skipped` when given. kInvalidArgument for a non-positive resolution.
Result<std::vector<VoxelStatsEntry>> compute_voxel_stats(const std::vector<Eigen::Vector3d>& points_m,
                                                         double resolution_m, std::size_t* skipped = nullptr);

// Settings that turn raw statistics into NDT distributions.
struct NdtVoxelSettings {
  double resolution_m = 1.0;
  // Voxels with fewer points carry no usable covariance (PCL uses 6; 5 is
  // Magnusson's minimum for a well-defined 3D covariance).
  std::uint32_t min_points_per_voxel = 6;
  // Magnusson 2009, section 6.2: eigenvalues smaller than ratio * largest are
  // raised to it, so planar voxels do not produce a singular covariance.
  double min_eigenvalue_ratio = 0.01;
  // Absolute floor (m^2) for voxels whose points coincide (largest
  // eigenvalue ~0): about the 1 cm noise of a survey lidar.
  double min_variance_m2 = 1e-4;

  Status validate() const;
};

// A finished NDT cell: regularised covariance and its inverse, precomputed
// once so the matcher's inner loop only multiplies.
struct NdtVoxel {
  VoxelKey key;
  Eigen::Vector3d mean_offset_m = Eigen::Vector3d::Zero();  // relative to the voxel centre
  Eigen::Matrix3d covariance_m2 = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d inverse_covariance = Eigen::Matrix3d::Identity();
};

// nullopt when the voxel has fewer than min_points_per_voxel points.
std::optional<NdtVoxel> finalize_voxel(const VoxelStatsEntry& entry, const NdtVoxelSettings& settings);

// Finalises every usable voxel of sorted statistics (keeps the order).
std::vector<NdtVoxel> finalize_voxels(const std::vector<VoxelStatsEntry>& stats, const NdtVoxelSettings& settings);

}  // namespace fleetmap
