// NdtTarget: the immutable NDT map the matcher reads, a set of normal
// distributions looked up by voxel key.
//
// Frames: voxel keys index the map frame's grid (the frame the statistics were
// computed in). Means are stored in the *target frame*, the map frame shifted
// by origin_m, a voxel corner chosen near the robot, so that the matcher's
// arithmetic uses small numbers even kilometres from the map origin. The
// matcher estimates T_target_source; T_map_source = translation(origin_m) *
// T_target_source.
//
// Lookup is an open-addressing table (linear probing, load <= 0.5) of packed
// keys: one multiply-shift hash and usually one cache line per probe, with no
// allocation. In front of it, when the cells' box is compact (a tile window
// is), a presence bitmap with ranks (VoxelOccupancyGrid) answers: an empty
// voxel, most of a 3x3x3 block, is one bit test in a cached bitmap, not a
// probe. Thread safety: immutable after construction; share it as
// shared_ptr<const NdtTarget> across threads (NdtVoxelMap swaps in new ones).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "localizer/voxel_key.hpp"
#include "localizer/voxel_occupancy_grid.hpp"
#include "localizer/voxel_stats.hpp"
#include "storage/status.hpp"

namespace fleetmap {

// The voxels of one level of a target, for NdtTarget::from_levels.
struct NdtTargetLevel {
  double resolution_m = 1.0;
  std::vector<const std::vector<NdtVoxel>*> voxel_lists;  // keys unique across lists
};

class NdtTarget {
 public:
  // The data the matcher's inner loop needs per cell.
  struct Cell {
    Eigen::Vector3d mean_m;  // target frame
    Eigen::Matrix3d inverse_covariance;
  };
  // The same cell as the matcher's single-precision kernel reads it: the
  // mean in double (the difference to a point is taken in double, so the
  // point-to-mean vector is exact to float however far the cell is), the
  // symmetric inverse covariance as its 6 upper-triangle entries in float,
  // 48 bytes instead of 96 (fewer cache lines per random cell read).
  struct PackedCell {
    double mean_m[3];
    float inverse_covariance[6];  // xx, xy, xz, yy, yz, zz
  };

  // Builds a target from finished voxels (any number of lists, e.g. one per
  // tile; keys must be unique across lists — kInvalidArgument otherwise).
  // origin_near_m is snapped down to a voxel corner.
  static Result<std::shared_ptr<const NdtTarget>> from_voxels(
      const std::vector<const std::vector<NdtVoxel>*>& voxel_lists, double resolution_m,
      const Eigen::Vector3d& origin_near_m);

  // A target with coarse levels: `coarse_to_fine` lists the levels coarsest
  // first, the last one is the returned target itself. Every resolution must
  // be an integer multiple of the finest (to 1e-9 relative; kInvalidArgument
  // otherwise). origin_near_m is snapped down to a corner of the grid at the
  // least common multiple of those ratios, so it is a voxel corner at every
  // level and all levels share one target frame.
  static Result<std::shared_ptr<const NdtTarget>> from_levels(const std::vector<NdtTargetLevel>& coarse_to_fine,
                                                              const Eigen::Vector3d& origin_near_m);

  // Convenience for clouds that are not tiled (a PCD file, a test scene):
  // statistics over all points (coordinates in the map frame), finalised,
  // with the coarse levels of settings.coarse_factors composed from them.
  static Result<std::shared_ptr<const NdtTarget>> from_points(const std::vector<Eigen::Vector3d>& points_m,
                                                              const NdtVoxelSettings& settings,
                                                              const Eigen::Vector3d& origin_near_m);

  double resolution_m() const { return resolution_m_; }
  // Map-frame position of the target frame's origin (a voxel corner).
  const Eigen::Vector3d& origin_m() const { return origin_m_; }
  std::size_t size() const { return cells_.size(); }
  bool empty() const { return cells_.empty(); }
  // Coarser targets of the same map in the same target frame, coarsest
  // first (empty for a single-level target).
  const std::vector<std::shared_ptr<const NdtTarget>>& coarse_levels() const { return coarse_levels_; }

  // Key (map-frame grid) of the voxel containing a target-frame point;
  // nullopt outside VoxelKey's valid range or for NaN.
  std::optional<VoxelKey> key_of(const Eigen::Vector3d& p_target_m) const {
    const double inv = inv_resolution_;
    const double fx = std::floor(p_target_m.x() * inv) + origin_index_.ix;
    const double fy = std::floor(p_target_m.y() * inv) + origin_index_.iy;
    const double fz = std::floor(p_target_m.z() * inv) + origin_index_.iz;
    constexpr double lo = -VoxelKey::kMaxIndex - 1.0, hi = VoxelKey::kMaxIndex;
    if (!(fx >= lo && fx <= hi && fy >= lo && fy <= hi && fz >= lo && fz <= hi)) return std::nullopt;
    return VoxelKey{static_cast<std::int32_t>(fx), static_cast<std::int32_t>(fy), static_cast<std::int32_t>(fz)};
  }

  // Index into cells() of a voxel's cell, or kNoCell when the voxel is
  // empty (or invalid).
  static constexpr std::uint32_t kNoCell = ~std::uint32_t{0};
  std::uint32_t cell_index(const VoxelKey& key) const {
    static_assert(VoxelOccupancyGrid::kNone == kNoCell);
    if (occupancy_.built()) return occupancy_.find(key);
    if (!key.valid() || slot_keys_.empty()) return kNoCell;
    const std::uint64_t packed = key.packed();
    std::size_t slot = static_cast<std::size_t>(mix_voxel_key(packed)) & slot_mask_;
    while (true) {
      const std::uint64_t k = slot_keys_[slot];
      if (k == packed) return slot_cells_[slot];
      if (k == VoxelKey::kEmptyKey) return kNoCell;
      slot = (slot + 1) & slot_mask_;
    }
  }
  // The cell of a voxel, or nullptr when the voxel is empty (or invalid).
  const Cell* find(const VoxelKey& key) const {
    const std::uint32_t index = cell_index(key);
    return index == kNoCell ? nullptr : &cells_[index];
  }

  // Keys of all cells, in the order cells were added.
  const std::vector<VoxelKey>& keys() const { return keys_; }
  const std::vector<Cell>& cells() const { return cells_; }
  // cells() in the PackedCell layout, same order.
  const std::vector<PackedCell>& packed_cells() const { return packed_cells_; }

 private:
  NdtTarget() = default;
  // One level with the given origin voxel (at this resolution).
  static Result<std::shared_ptr<NdtTarget>> build(const std::vector<const std::vector<NdtVoxel>*>& voxel_lists,
                                                  double resolution_m, const VoxelKey& origin_index);

  double resolution_m_ = 1.0;
  double inv_resolution_ = 1.0;
  VoxelKey origin_index_;
  Eigen::Vector3d origin_m_ = Eigen::Vector3d::Zero();
  std::vector<VoxelKey> keys_;
  std::vector<Cell> cells_;
  std::vector<PackedCell> packed_cells_;
  std::vector<std::uint64_t> slot_keys_;   // kEmptyKey marks a free slot
  std::vector<std::uint32_t> slot_cells_;  // index into cells_
  std::size_t slot_mask_ = 0;
  VoxelOccupancyGrid occupancy_;  // of keys_, when their box is compact enough
  std::vector<std::shared_ptr<const NdtTarget>> coarse_levels_;
};

}  // namespace fleetmap
