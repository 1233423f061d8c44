#include "localizer/seen_surfaces.hpp"

#include <algorithm>
#include <iterator>

#include "localizer/voxel_key.hpp"

namespace fleetmap {

void SeenSurfaces::add(std::vector<std::uint64_t>& pending, const Eigen::Vector3d& sensor_m, double keep_radius_m) {
  if (pending.empty()) return;
  std::sort(pending.begin(), pending.end());
  pending.erase(std::unique(pending.begin(), pending.end()), pending.end());
  merged_.clear();
  std::set_union(keys_.begin(), keys_.end(), pending.begin(), pending.end(), std::back_inserter(merged_));
  pending.clear();
  if (merged_.size() > kMaxVoxels) {
    const double keep2 = keep_radius_m * keep_radius_m;
    merged_.erase(std::remove_if(merged_.begin(), merged_.end(),
                                 [&](std::uint64_t key) {
                                   const VoxelKey k = VoxelKey::unpack(key);
                                   const Eigen::Vector3d c =
                                       (Eigen::Vector3d(k.ix, k.iy, k.iz) + Eigen::Vector3d::Constant(0.5)) *
                                       resolution_m_;
                                   return (c - sensor_m).head<2>().squaredNorm() > keep2;
                                 }),
                  merged_.end());
    if (merged_.size() > kMaxVoxels) return;  // still full: the set stays as it was
  }
  keys_.swap(merged_);
}

bool SeenSurfaces::contains(std::uint64_t key) const { return std::binary_search(keys_.begin(), keys_.end(), key); }

}  // namespace fleetmap
