#include "localizer/ndt_target.hpp"

#include <tbb/parallel_for.h>

#include <cmath>
#include <cstdint>
#include <numeric>
#include <sstream>
#include <string>

namespace fleetmap {
namespace {

NdtTarget::PackedCell pack_cell(const NdtTarget::Cell& cell) {
  const Eigen::Matrix3d& C = cell.inverse_covariance;
  NdtTarget::PackedCell packed;
  for (int i = 0; i < 3; ++i) packed.mean_m[i] = cell.mean_m(i);
  // The upper triangle of the symmetrised matrix (inversion leaves it
  // symmetric only to rounding).
  int k = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = i; j < 3; ++j) packed.inverse_covariance[k++] = static_cast<float>(0.5 * (C(i, j) + C(j, i)));
  }
  return packed;
}

}  // namespace

Result<std::shared_ptr<const NdtTarget>> NdtTarget::from_voxels(
    const std::vector<const std::vector<NdtVoxel>*>& voxel_lists, double resolution_m,
    const Eigen::Vector3d& origin_near_m) {
  if (!(resolution_m > 0.0) || !std::isfinite(resolution_m)) {
    return InvalidArgument("NDT target resolution must be positive and finite");
  }
  const auto origin_key = VoxelKey::of(origin_near_m, resolution_m);
  if (!origin_key) return InvalidArgument("NDT target origin is not finite or outside the voxel key range");
  FLEETMAP_ASSIGN_OR_RETURN(auto target, build(voxel_lists, resolution_m, *origin_key));
  return std::shared_ptr<const NdtTarget>(std::move(target));
}

Result<std::shared_ptr<const NdtTarget>> NdtTarget::from_levels(const std::vector<NdtTargetLevel>& coarse_to_fine,
                                                                const Eigen::Vector3d& origin_near_m) {
  if (coarse_to_fine.empty()) return InvalidArgument("NDT target needs at least one level");
  const double fine_m = coarse_to_fine.back().resolution_m;
  if (!(fine_m > 0.0) || !std::isfinite(fine_m))
    return InvalidArgument("NDT target resolution must be positive and finite");
  // Each level's resolution in fine cells, and their least common multiple.
  std::vector<std::int64_t> ratios;
  std::int64_t multiple = 1;
  for (const NdtTargetLevel& level : coarse_to_fine) {
    const double ratio = level.resolution_m / fine_m;
    const double rounded = std::round(ratio);
    if (!(rounded >= 1.0 && rounded <= 4096.0) || std::abs(ratio - rounded) > 1e-9 * ratio) {
      std::ostringstream message;
      message << "NDT target level of " << level.resolution_m << " m is not an integer multiple of the finest level ("
              << fine_m << " m)";
      return InvalidArgument(message.str());
    }
    const auto r = static_cast<std::int64_t>(rounded);
    ratios.push_back(r);
    multiple = multiple / std::gcd(multiple, r) * r;
    if (multiple > (1 << 20))
      return InvalidArgument("NDT target levels: resolution ratios have too large a common multiple");
  }
  const auto corner = VoxelKey::of(origin_near_m, fine_m * static_cast<double>(multiple));
  if (!corner) return InvalidArgument("NDT target origin is not finite or outside the voxel key range");
  const std::int64_t fine_index[3] = {corner->ix * multiple, corner->iy * multiple, corner->iz * multiple};
  for (const std::int64_t i : fine_index) {
    if (!VoxelKey::index_valid(i)) return InvalidArgument("NDT target origin is outside the voxel key range");
  }

  // One frame for all levels: the finest level's origin, exactly.
  const Eigen::Vector3d origin_m =
      Eigen::Vector3d(static_cast<double>(fine_index[0]), static_cast<double>(fine_index[1]),
                      static_cast<double>(fine_index[2])) *
      fine_m;
  auto build_level = [&](std::size_t i) -> Result<std::shared_ptr<NdtTarget>> {
    const std::int64_t r = ratios[i];
    const VoxelKey origin_index{static_cast<std::int32_t>(fine_index[0] / r),
                                static_cast<std::int32_t>(fine_index[1] / r),
                                static_cast<std::int32_t>(fine_index[2] / r)};
    FLEETMAP_ASSIGN_OR_RETURN(auto level,
                              build(coarse_to_fine[i].voxel_lists, fine_m * static_cast<double>(r), origin_index));
    level->origin_m_ = origin_m;
    return level;
  };
  // The levels are independent: built side by side (a re-plan's scan waits
  // for them), each exactly as on its own.
  std::vector<Result<std::shared_ptr<NdtTarget>>> built(
      coarse_to_fine.size(), Result<std::shared_ptr<NdtTarget>>(std::shared_ptr<NdtTarget>()));
  tbb::parallel_for(std::size_t{0}, coarse_to_fine.size(), [&](std::size_t i) { built[i] = build_level(i); });
  std::vector<std::shared_ptr<const NdtTarget>> coarse;
  for (std::size_t i = 0; i + 1 < built.size(); ++i) {
    FLEETMAP_ASSIGN_OR_RETURN(auto level, std::move(built[i]));
    coarse.push_back(std::move(level));
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto fine, std::move(built.back()));
  fine->coarse_levels_ = std::move(coarse);
  return std::shared_ptr<const NdtTarget>(std::move(fine));
}

Result<std::shared_ptr<NdtTarget>> NdtTarget::build(const std::vector<const std::vector<NdtVoxel>*>& voxel_lists,
                                                    double resolution_m, const VoxelKey& origin_index) {
  if (!(resolution_m > 0.0) || !std::isfinite(resolution_m)) {
    return InvalidArgument("NDT target resolution must be positive and finite");
  }
  const VoxelKey* origin_key = &origin_index;
  std::shared_ptr<NdtTarget> target(new NdtTarget());
  target->resolution_m_ = resolution_m;
  target->inv_resolution_ = 1.0 / resolution_m;
  target->origin_index_ = *origin_key;
  target->origin_m_ = Eigen::Vector3d(origin_key->ix, origin_key->iy, origin_key->iz) * resolution_m;

  std::size_t total = 0;
  for (const auto* list : voxel_lists) total += list ? list->size() : 0;
  target->keys_.reserve(total);
  target->cells_.reserve(total);
  target->packed_cells_.reserve(total);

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
      target->packed_cells_.push_back(pack_cell(target->cells_.back()));
      target->keys_.push_back(voxel.key);
    }
  }
  // Up to 64 voxels a cell: the bitmap then takes at most 16 bytes a cell,
  // less than the table's slots.
  target->occupancy_ = VoxelOccupancyGrid::build(target->keys_, 64);
  return target;
}

Result<std::shared_ptr<const NdtTarget>> NdtTarget::from_points(const std::vector<Eigen::Vector3d>& points_m,
                                                                const NdtVoxelSettings& settings,
                                                                const Eigen::Vector3d& origin_near_m) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  FLEETMAP_ASSIGN_OR_RETURN(auto stats, compute_voxel_stats(points_m, settings.resolution_m));
  // Coarse levels composed from the fine statistics: no second pass over the points.
  std::vector<std::vector<NdtVoxel>> voxels(settings.coarse_factors.size() + 1);
  std::vector<NdtTargetLevel> levels(voxels.size());
  for (std::size_t i = 0; i < settings.coarse_factors.size(); ++i) {
    FLEETMAP_ASSIGN_OR_RETURN(auto coarse,
                              compose_voxel_stats(stats, settings.resolution_m, settings.coarse_factors[i]));
    voxels[i] = finalize_voxels(coarse, settings.coarse_level(i));
    levels[i] = NdtTargetLevel{settings.coarse_resolution_m(i), {&voxels[i]}};
  }
  voxels.back() = finalize_voxels(stats, settings);
  levels.back() = NdtTargetLevel{settings.resolution_m, {&voxels.back()}};
  return from_levels(levels, origin_near_m);
}

}  // namespace fleetmap
