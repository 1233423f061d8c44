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
#include <utility>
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
  // Adds statistics kept about another centre: every offset o of `other`
  // becomes o + d here, with d = other's centre - this centre, so
  // sum += S + n d and sum_outer += Q + S d^T + d S^T + n d d^T. This is what
  // lets a coarse voxel be built from its fine voxels without the points.
  void add_shifted(const VoxelStats& other, const Eigen::Vector3d& d_m) {
    const double n = static_cast<double>(other.count);
    count += other.count;
    sum_m += other.sum_m + n * d_m;
    sum_outer_m2 += other.sum_outer_m2 + other.sum_m * d_m.transpose() + d_m * other.sum_m.transpose() +
                    n * d_m * d_m.transpose();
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

// Coarse statistics from fine ones (multi-resolution NDT, Magnusson 2009
// section 6.3.1; Stoyanov et al. 2012 build their coarse maps the same way):
// the coarse voxel (cx, cy, cz) at resolution factor * fine_resolution_m is
// the union of the factor^3 fine voxels floor(ix / factor) = cx, ..., and its
// count, sum and outer-product sum are the fine ones moved to the coarse
// centre (VoxelStats::add_shifted). Exact up to rounding: equal to
// compute_voxel_stats over the same points at the coarse resolution, with no
// pass over the points. `fine` must be sorted by key (as compute_voxel_stats
// returns it); the output is sorted by key. kInvalidArgument for factor < 1
// or a bad resolution.
Result<std::vector<VoxelStatsEntry>> compose_voxel_stats(const std::vector<VoxelStatsEntry>& fine,
                                                         double fine_resolution_m, int factor);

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
  // Coarse levels of the target, as integer multiples of resolution_m,
  // coarsest first (strictly decreasing, each > 1; empty: one level). They
  // are composed from the fine statistics (compose_voxel_stats), so they
  // cost no pass over the points, and the matcher aligns coarse to fine on
  // them (NdtMatcherSettings::coarse_to_fine). Tiled maps need each factor to
  // divide the voxels per tile edge. Empty by default (valid for any
  // resolution); the localizer uses {5, 2} (LocalizerSettings::voxel).
  std::vector<int> coarse_factors;

  // Default settings at a resolution with coarse levels.
  static NdtVoxelSettings with_coarse_factors(double resolution_m, std::vector<int> factors) {
    NdtVoxelSettings s;
    s.resolution_m = resolution_m;
    s.coarse_factors = std::move(factors);
    return s;
  }

  // Resolution of coarse level i (coarse_factors[i] * resolution_m).
  double coarse_resolution_m(std::size_t i) const { return coarse_factors[i] * resolution_m; }
  // The settings of coarse level i on its own (its resolution, no levels).
  NdtVoxelSettings coarse_level(std::size_t i) const {
    NdtVoxelSettings level = *this;
    level.resolution_m = coarse_resolution_m(i);
    level.coarse_factors.clear();
    return level;
  }
  // Least common multiple of the factors (1 without levels): the target
  // frame's origin is snapped to a corner of this multiple of the grid so it
  // is a voxel corner at every level.
  int origin_multiple() const;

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
