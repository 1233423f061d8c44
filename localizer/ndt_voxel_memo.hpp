// VoxelMemo: the NDT target's voxel lookups of a run of points, memoised.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <iterator>

#include "localizer/ndt_target.hpp"
#include "localizer/voxel_key.hpp"

namespace fleetmap {

// The voxels a run of source points looked up last, direct mapped: the
// source is voxel-ordered (voxel_downsample), so neighbouring points ask for
// mostly the same voxels, and a hit here is a read from the stack instead of
// a probe into the target's table (usually a cache miss). Exact: it returns
// what NdtTarget::cell_index returns. 2^SlotBits slots (12 bytes each, on
// the stack of whoever holds it).
template <int SlotBits>
class BasicVoxelMemo {
 public:
  BasicVoxelMemo() { std::fill(std::begin(keys_), std::end(keys_), VoxelKey::kEmptyKey); }
  std::uint32_t cell_index(const NdtTarget& target, const VoxelKey& key) {
    // An invalid key's packed form could alias a valid one's: not memoised.
    if (!key.valid()) return NdtTarget::kNoCell;
    const std::uint64_t packed = key.packed();
    const std::size_t slot = static_cast<std::size_t>((packed * 0x9E3779B97F4A7C15ull) >> (64 - kSlotBits));
    if (keys_[slot] != packed) {
      keys_[slot] = packed;
      cells_[slot] = target.cell_index(key);
    }
    return cells_[slot];
  }

 private:
  static constexpr int kSlotBits = SlotBits;
  std::uint64_t keys_[1 << kSlotBits];
  std::uint32_t cells_[1 << kSlotBits];
};

// The matcher's: a run of points looking up 7 or 27 cells each.
using VoxelMemo = BasicVoxelMemo<9>;

}  // namespace fleetmap
