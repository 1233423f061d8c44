#include "localizer/ndt_target.hpp"

#include <cmath>
#include <sstream>
#include <string>

namespace fleetmap {

Result<std::shared_ptr<const NdtTarget>> NdtTarget::from_voxels(
    const std::vector<const std::vector<NdtVoxel>*>& voxel_lists, double resolution_m,
    const Eigen::Vector3d& origin_near_m) {
  if (!(resolution_m > 0.0) || !std::isfinite(resolution_m)) {
    return InvalidArgument("NDT target resolution must be positive and finite");
  }
  const auto origin_key = VoxelKey::of(origin_near_m, resolution_m);
  if (!origin_key) return InvalidArgument("NDT target origin is not finite or outside the voxel key range");

  std::shared_ptr<NdtTarget> target(new NdtTarget());
  target->resolution_m_ = resolution_m;
  target->inv_resolution_ = 1.0 / resolution_m;
  target->origin_index_ = *origin_key;
  target->origin_m_ = Eigen::Vector3d(origin_key->ix, origin_key->iy, origin_key->iz) * resolution_m;

  std::size_t total = 0;
  for (const auto* list : voxel_lists) total += list ? list->size() : 0;
  target->keys_.reserve(total);
  target->cells_.reserve(total);

  std::size_t capacity = 16;
  while (capacity < 2 * total) capacity *= 2;  // load factor <= 0.5 keeps probes short
  target->slot_keys_.assign(capacity, VoxelKey::kEmptyKey);
  target->slot_cells_.assign(capacity, 0);
  target->slot_mask_ = capacity - 1;

  for (const auto* list : voxel_lists) {
    if (!list) continue;
    for (const NdtVoxel& voxel : *list) {
      const std::uint64_t packed = voxel.key.packed();
      std::size_t slot = static_cast<std::size_t>(mix_voxel_key(packed)) & target->slot_mask_;
      while (target->slot_keys_[slot] != VoxelKey::kEmptyKey) {
        if (target->slot_keys_[slot] == packed) {
          std::ostringstream message;
          message << "NDT target: voxel " << voxel.key << " appears in two voxel lists";
          return InvalidArgument(message.str());
        }
        slot = (slot + 1) & target->slot_mask_;
      }
      target->slot_keys_[slot] = packed;
      target->slot_cells_[slot] = static_cast<std::uint32_t>(target->cells_.size());
      // Centre relative to the origin from integer differences: exact however
      // far the voxel is from the map origin.
      const Eigen::Vector3d center_target_m((voxel.key.ix - origin_key->ix + 0.5) * resolution_m,
                                            (voxel.key.iy - origin_key->iy + 0.5) * resolution_m,
                                            (voxel.key.iz - origin_key->iz + 0.5) * resolution_m);
      target->cells_.push_back(Cell{center_target_m + voxel.mean_offset_m, voxel.inverse_covariance});
      target->keys_.push_back(voxel.key);
    }
  }
  return std::shared_ptr<const NdtTarget>(std::move(target));
}

Result<std::shared_ptr<const NdtTarget>> NdtTarget::from_points(const std::vector<Eigen::Vector3d>& points_m,
                                                                const NdtVoxelSettings& settings,
                                                                const Eigen::Vector3d& origin_near_m) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  FLEETMAP_ASSIGN_OR_RETURN(auto stats, compute_voxel_stats(points_m, settings.resolution_m));
  const std::vector<NdtVoxel> voxels = finalize_voxels(stats, settings);
  return from_voxels({&voxels}, settings.resolution_m, origin_near_m);
}

}  // namespace fleetmap
