// NewStructureScatter: how deep the returns of a tile's new static
// structure (points the map has nothing near) scatter along the rays,
// accumulated over the tile's windows, to tell foliage planted since the
// survey from a new solid surface where the map knows no foliage.
//
// Why (Beer-Lambert, as the simulator's and real canopies' extinction):
// a beam entering a hedge returns from an exponentially distributed depth
// inside it, drawn afresh every sweep, so the returns of one place spread
// through a volume; a wall or a hoarding returns on its face every sweep,
// spread only by the range noise. The monitor's downsampled points are
// centroids of 0.6 m leaves: on a surface a centroid stays on the surface,
// in foliage it moves with the sweep's depths. Their scatter is the map's
// permeable-voxel idea (Lalonde et al. 2006) run on the robot's returns;
// one window holds too few of them, the tile's history enough.
//
// Per fine voxel the sums of the points (count, sum, sum of outer
// products) are kept sorted by voxel key; a voxel's scatter is that of the
// points of it and its 26 neighbours (one 1.2 m neighbourhood of the
// surface), its thickness the square root of the smallest eigenvalue of
// their covariance. Bounded: at most max_voxels voxels per tile.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <utility>
#include <vector>

namespace fleetmap {

class NewStructureScatter {
 public:
  struct Neighbourhood {
    double points = 0.0;       // in the voxel and its 26 neighbours, over the history
    double thickness_m = 0.0;  // sqrt of the smallest covariance eigenvalue (0 with < 3 points)
  };

  // Adds points (packed VoxelKey at the fine resolution, point in the map
  // frame), sorted by key. Voxels beyond max_voxels are not added (their
  // points are dropped); voxels already held keep accumulating. No
  // allocation once the scratch has grown.
  void add(const std::vector<std::pair<std::uint64_t, Eigen::Vector3f>>& sorted_points, std::size_t max_voxels);
  // The scatter around a voxel (packed key), from every point added.
  Neighbourhood around(std::uint64_t voxel) const;
  void clear() {
    sums_.clear();
    has_origin_ = false;
  }
  std::size_t voxels() const { return sums_.size(); }

 private:
  struct Sums {
    std::uint64_t key = 0;
    double n = 0.0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d sum2 = Eigen::Matrix3d::Zero();
  };
  // Sums are of offsets from the first point added: small numbers, so the
  // covariance of a few centimetres is not lost to cancellation.
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  bool has_origin_ = false;
  std::vector<Sums> sums_;      // sorted by key
  std::vector<Sums> merged_;    // scratch of add()
  std::vector<Sums> incoming_;  // scratch of add()
};

}  // namespace fleetmap
