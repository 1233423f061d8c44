#include "localizer/voxel_downsample.hpp"

#include <cmath>
#include <cstdint>
#include <utility>

#include <tbb/parallel_sort.h>

#include "localizer/voxel_key.hpp"

namespace fleetmap {

// Not shared with mapserver/voxel_downsample: same sort-of-packed-keys idea, but this one drops non-finite points, uses VoxelKey's range and an anchored centroid on Vector3f for the per-scan hot path, while mapserver's averages intensity in place on TilePoint and reports kOutOfRange.

Result<std::vector<Eigen::Vector3f>> voxel_downsample(const std::vector<Eigen::Vector3f>& points_m,
                                                      double leaf_size_m) {
  if (!(leaf_size_m > 0.0) || !std::isfinite(leaf_size_m)) {
    return InvalidArgument("downsampling leaf size must be positive and finite");
  }
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed;
  keyed.reserve(points_m.size());
  for (std::size_t i = 0; i < points_m.size(); ++i) {
    if (const auto key = VoxelKey::of(points_m[i], leaf_size_m)) {
      keyed.emplace_back(key->packed(), static_cast<std::uint32_t>(i));
    }
  }
  tbb::parallel_sort(keyed.begin(), keyed.end());

  std::vector<Eigen::Vector3f> out;
  for (std::size_t begin = 0; begin < keyed.size();) {
    // Centroid in double relative to the first point of the voxel, so large
    // coordinates do not swamp the small differences.
    const Eigen::Vector3d anchor = points_m[keyed[begin].second].cast<double>();
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::size_t end = begin;
    while (end < keyed.size() && keyed[end].first == keyed[begin].first) {
      sum += points_m[keyed[end].second].cast<double>() - anchor;
      ++end;
    }
    out.push_back((anchor + sum / static_cast<double>(end - begin)).cast<float>());
    begin = end;
  }
  return out;
}

}  // namespace fleetmap
