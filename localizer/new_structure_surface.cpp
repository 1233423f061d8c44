// NewStructureSurface (new_structure_surface.hpp): the sorted merge of a
// window's unsupported voxels into a tile's history.
#include "localizer/new_structure_surface.hpp"

#include <algorithm>

namespace fleetmap {

std::uint32_t NewStructureSurface::add(const std::vector<std::uint64_t>& sorted_voxels, std::int64_t window,
                                       std::uint32_t min_windows, std::size_t max_voxels) {
  merged_.clear();
  std::uint32_t newly = 0;
  std::size_t i = 0, j = 0;
  // A voxel counts once per window, and is confirmed when its count reaches min_windows.
  const auto seen = [&](Voxel& v) {
    if (v.last_window == window && v.windows > 0) return;
    v.last_window = window;
    if (++v.windows == min_windows) ++newly;
  };
  std::size_t held = voxels_.size();
  while (i < voxels_.size() || j < sorted_voxels.size()) {
    if (j == sorted_voxels.size() || (i < voxels_.size() && voxels_[i].key < sorted_voxels[j])) {
      merged_.push_back(voxels_[i++]);
    } else if (i == voxels_.size() || sorted_voxels[j] < voxels_[i].key) {
      if (held < max_voxels) {
        Voxel v{sorted_voxels[j], window, 0};
        seen(v);
        merged_.push_back(v);
        ++held;
      }
      ++j;
    } else {
      Voxel v = voxels_[i++];
      seen(v);
      merged_.push_back(v);
      ++j;
    }
  }
  voxels_.swap(merged_);
  confirmed_ += newly;
  return newly;
}

std::uint32_t NewStructureSurface::windows_of(std::uint64_t key) const {
  const auto it =
      std::lower_bound(voxels_.begin(), voxels_.end(), key, [](const Voxel& v, std::uint64_t k) { return v.key < k; });
  return it != voxels_.end() && it->key == key ? it->windows : 0;
}

}  // namespace fleetmap
