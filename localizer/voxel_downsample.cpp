#include "localizer/voxel_downsample.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <utility>

#include "localizer/voxel_key_sort.hpp"

namespace fleetmap {

// Not shared with mapserver/voxel_downsample: same sort-of-packed-keys idea, but this one drops non-finite points, uses
// VoxelKey's range and an anchored centroid on Vector3f for the per-scan hot path, while mapserver's averages intensity
// in place on TilePoint and reports kOutOfRange.

Result<std::vector<Eigen::Vector3f>> voxel_downsample(const std::vector<Eigen::Vector3f>& points_m,
                                                      double leaf_size_m) {
  if (!(leaf_size_m > 0.0) || !std::isfinite(leaf_size_m)) {
    return InvalidArgument("downsampling leaf size must be positive and finite");
  }
  const std::vector<KeyedPoint> keyed = sorted_voxel_keys(points_m, leaf_size_m);

  std::vector<Eigen::Vector3f> out;
  for (std::size_t begin = 0; begin < keyed.size();) {
    // Centroid in double relative to the first point of the voxel, so large
    // coordinates do not swamp the small differences.
    const Eigen::Vector3d anchor = points_m[keyed[begin].index].cast<double>();
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::size_t end = begin;
    while (end < keyed.size() && keyed[end].key == keyed[begin].key) {
      sum += points_m[keyed[end].index].cast<double>() - anchor;
      ++end;
    }
    out.push_back((anchor + sum / static_cast<double>(end - begin)).cast<float>());
    begin = end;
  }
  return out;
}

}  // namespace fleetmap
