#include "localizer/voxel_column_index.hpp"

namespace fleetmap {

Result<VoxelColumnIndex> VoxelColumnIndex::build(const std::vector<std::uint64_t>& sorted_keys, std::uint32_t first_x,
                                                 std::uint32_t first_y, std::uint32_t size) {
  constexpr std::uint32_t kMaxSize = 4096;
  if (size == 0 || size > kMaxSize) return InvalidArgument("voxel column index: size must be in [1, 4096]");
  if (sorted_keys.size() >= kNone) return InvalidArgument("voxel column index: too many keys");
  VoxelColumnIndex index;
  index.first_x_ = first_x;
  index.first_y_ = first_y;
  index.size_ = size;
  index.columns_.assign(static_cast<std::size_t>(size) * size + 1, Column{});
  index.z_.reserve(sorted_keys.size());
  std::size_t next_column = 0;  // columns [0, next_column) have their offsets
  for (std::size_t i = 0; i < sorted_keys.size(); ++i) {
    const std::uint64_t key = sorted_keys[i];
    if (i > 0 && key <= sorted_keys[i - 1]) return InvalidArgument("voxel column index: keys not strictly increasing");
    const auto x = static_cast<std::uint32_t>((key >> 32) & 0xffff),
               y = static_cast<std::uint32_t>((key >> 16) & 0xffff);
    const std::uint32_t cx = x - first_x, cy = y - first_y;
    if ((key >> 48) != 0 || cx >= size || cy >= size) {
      return InvalidArgument("voxel column index: a key outside the tile's columns");
    }
    const std::size_t column = static_cast<std::size_t>(cx) * size + cy;
    while (next_column <= column) index.columns_[next_column++].begin = static_cast<std::uint32_t>(i);
    const auto z = static_cast<std::uint16_t>(key & 0xffff);
    Column& c = index.columns_[column];
    if (c.begin == i) c.z_min = z;  // the column's first (lowest) voxel
    c.z_max = z;
    index.z_.push_back(z);
  }
  while (next_column < index.columns_.size()) {
    index.columns_[next_column++].begin = static_cast<std::uint32_t>(sorted_keys.size());
  }
  return index;
}

}  // namespace fleetmap
