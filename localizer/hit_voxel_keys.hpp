// HitVoxelKeys: a scan's hits grouped by the free-space checker's voxel,
// computed and sorted once per scan for both of the checker's readers.
//
// The monitor asks the checker two things of the same hits: their map
// support (FreeSpaceChecker::map_support, a function of each hit's voxel
// alone) and, in check(), whether a crossed voxel has a hit near it (a
// search in the hits' sorted distinct keys). Both used to compute every
// hit's key; check() also sorted them. Here the keys are computed once and
// radix-sorted with their hit indices (sort_packed16_keys), so map_support
// judges each distinct voxel once, in key order (neighbouring voxels'
// columns are read one after the other), and check() takes the distinct
// keys as they are.
//
// Keys are OctoMap keys packed as VoxelColumnIndex::pack packs them.
// Thread safety: none; the scratch is reused scan after scan (no allocation
// once the vectors have grown to a scan's size).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "localizer/voxel_key_sort.hpp"

namespace fleetmap {

struct HitVoxelKeys {
  std::size_t hits = 0;                  // how many hits the keys were computed from
  std::vector<KeyedPoint> sorted;        // (packed key, hit index) of the hits with a key, by key then index
  std::vector<std::uint64_t> unique;     // the distinct keys, ascending
  std::vector<std::uint32_t> run_begin;  // per distinct key its first entry in sorted; then sorted.size()
  std::vector<KeyedPoint> scratch;       // the sort's

  // Fills the keys of hits_m (any container of points with x(), y(), z()):
  // packed_key_of(point, key) stores a point's packed key and returns
  // whether it has one (false: the hit is left out, as outside the key space).
  template <typename Points, typename KeyOf>
  void build(const Points& hits_m, KeyOf&& packed_key_of) {
    hits = hits_m.size();
    sorted.clear();
    for (std::size_t i = 0; i < hits_m.size(); ++i) {
      std::uint64_t key = 0;
      if (packed_key_of(hits_m[i], key)) sorted.push_back(KeyedPoint{key, static_cast<std::uint32_t>(i)});
    }
    sort_packed16_keys(sorted, scratch);
    unique.clear();
    run_begin.clear();
    for (std::size_t k = 0; k < sorted.size(); ++k) {
      if (k == 0 || sorted[k].key != sorted[k - 1].key) {
        unique.push_back(sorted[k].key);
        run_begin.push_back(static_cast<std::uint32_t>(k));
      }
    }
    run_begin.push_back(static_cast<std::uint32_t>(sorted.size()));
  }
};

}  // namespace fleetmap
