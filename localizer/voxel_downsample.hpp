// Voxel-grid downsampling of a source scan: one centroid per occupied voxel.
//
// Keys are packed (localizer/voxel_key.hpp, valid range documented there) and
// sorted rather than hashed, so the result is deterministic (ordered by key)
// and the work is one sort plus one linear pass (small_gicp's
// downsampling_omp idea). Non-finite points are dropped.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "storage/status.hpp"

namespace fleetmap {

// kInvalidArgument for a non-positive leaf size.
Result<std::vector<Eigen::Vector3f>> voxel_downsample(const std::vector<Eigen::Vector3f>& points_m, double leaf_size_m);

}  // namespace fleetmap
