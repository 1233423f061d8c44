// Voxel-grid downsampling of one tile's points: every occupied voxel of edge
// `voxel_m` becomes the centroid of its points (mean intensity too), the way
// PCL's VoxelGrid does, but per tile so an import can stream tile by tile.
// Voxels are aligned to the tile origin; with a voxel size that divides the
// tile size they are also aligned to the map grid (ARCHITECTURE: "an NDT voxel
// size that divides the tile size keeps every voxel inside one tile").
//
// Sorts packed voxel keys instead of hashing (small_gicp's downsampling idea).
// Key range: 21 bits per axis, i.e. |coordinate| / voxel_m < 2^20.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap {

class VoxelDownsampler {
 public:
  // voxel_m must be > 0 and finite (checked by create).
  static Result<VoxelDownsampler> create(double voxel_m);

  double voxel_m() const { return voxel_m_; }
  // In place; the output is ordered by voxel key. kOutOfRange when a point's
  // voxel index does not fit the key.
  Status apply(std::vector<TilePoint>& points);

 private:
  explicit VoxelDownsampler(double voxel_m) : voxel_m_(voxel_m) {}
  double voxel_m_;
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed_;  // reused scratch
  std::vector<TilePoint> out_;
};

}  // namespace fleetmap
