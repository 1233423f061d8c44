// NewStructureSurface: in how many distinct windows each fine voxel of a
// tile's unsupported returns (points the map has nothing near, where the
// survey's beams passed) was hit, over the tile's windows (issue 16, added
// structure sooner).
//
// Why: the window test calls a voxel static when min_static_scans scans of
// one 0.5 s window hit it. A wall or a hoarding seen from 40 m is sampled by
// a few returns a scan that hop between voxels from sweep to sweep (range
// noise, the robot's motion): most of its voxels are hit in one or two scans
// of a window, and so counted as nothing, although they are hit again
// window after window. A mover occupies a voxel only while it passes: a car
// (4.5 m at 4 m/s or faster) for at most 1.2 s, i.e. in at most four
// windows; a pedestrian in at most three. So a voxel hit in at least five
// distinct windows is static whatever it showed in one of them (the
// persistence of evidence in occupancy mapping, Moravec & Elfes 1985).
// Bounded: at most max_voxels voxels per tile.
#pragma once

#include <cstdint>
#include <vector>

namespace fleetmap {

class NewStructureSurface {
 public:
  // Adds one window's voxels (packed keys, sorted, unique) hit in window
  // `window`; a voxel counts once a window. Voxels beyond max_voxels are
  // not added. Returns how many reached min_windows windows with this one.
  // No allocation once the scratch has grown.
  std::uint32_t add(const std::vector<std::uint64_t>& sorted_voxels, std::int64_t window, std::uint32_t min_windows,
                    std::size_t max_voxels);
  // The distinct windows a voxel was hit in (0: never, or not held).
  std::uint32_t windows_of(std::uint64_t key) const;
  std::uint32_t confirmed() const { return confirmed_; }  // voxels that reached min_windows
  std::size_t voxels() const { return voxels_.size(); }
  void clear() {
    voxels_.clear();
    confirmed_ = 0;
  }

 private:
  struct Voxel {
    std::uint64_t key = 0;
    std::int64_t last_window = 0;
    std::uint32_t windows = 0;
  };
  std::vector<Voxel> voxels_;  // sorted by key
  std::vector<Voxel> merged_;  // scratch of add()
  std::uint32_t confirmed_ = 0;
};

}  // namespace fleetmap
