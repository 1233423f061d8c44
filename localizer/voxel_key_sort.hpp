// Points ordered by the voxel they fall in: the sort shared by the source
// downsampler (voxel_downsample) and the target's voxel statistics
// (compute_voxel_stats).
#pragma once

#include <tbb/parallel_sort.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cstdint>
#include <utility>
#include <vector>

#include "localizer/voxel_key.hpp"

namespace fleetmap {
namespace voxel_key_sort_detail {

inline int bits_for(std::uint32_t span) {
  int bits = 0;
  while (bits < 32 && (span >> bits) != 0) ++bits;
  return bits;
}

// (voxel, point index) pairs in the order of sorting the packed keys, ties
// by index. A scan spans a few hundred voxels per axis, so the keys relative
// to their minimum fit in 32 bits and a stable LSD radix sort of 11-bit
// digits (two or three passes, points in index order) gives that order in
// linear time; wider clouds fall back to a comparison sort of the packed keys.
struct KeyedPoint {
  std::uint64_t key;  // relative (radix) or packed (fallback): equal for points of one voxel
  std::uint32_t index;
};

// Stable LSD radix sort of `from`'s keys (their low `total_bits` bits) in
// 11-bit digits; the sorted items end in `out`, `from` is left as scratch
// (both the same size).
inline void radix_sort_keys(std::vector<KeyedPoint>& from, std::vector<KeyedPoint>& out, int total_bits) {
  constexpr int kDigitBits = 11;
  constexpr std::size_t kBuckets = std::size_t{1} << kDigitBits;
  std::array<std::uint32_t, kBuckets> count{};
  std::vector<KeyedPoint>* src = &from;
  std::vector<KeyedPoint>* dst = &out;
  for (int shift = 0; shift < std::max(total_bits, 1); shift += kDigitBits) {
    count.fill(0);
    for (const KeyedPoint& p : *src) ++count[(p.key >> shift) & (kBuckets - 1)];
    std::uint32_t offset = 0;
    for (std::uint32_t& c : count) {
      const std::uint32_t n = c;
      c = offset;
      offset += n;
    }
    for (const KeyedPoint& p : *src) (*dst)[count[(p.key >> shift) & (kBuckets - 1)]++] = p;
    std::swap(src, dst);
  }
  if (src != &out) out.swap(*src);
}

template <typename Scalar>
std::vector<KeyedPoint> sorted_voxel_keys(const std::vector<Eigen::Matrix<Scalar, 3, 1>>& points_m,
                                          double leaf_size_m) {
  std::vector<VoxelKey> keys;
  std::vector<std::uint32_t> indices;
  keys.reserve(points_m.size());
  indices.reserve(points_m.size());
  VoxelKey lo{VoxelKey::kMaxIndex, VoxelKey::kMaxIndex, VoxelKey::kMaxIndex};
  VoxelKey hi{-VoxelKey::kMaxIndex - 1, -VoxelKey::kMaxIndex - 1, -VoxelKey::kMaxIndex - 1};
  for (std::size_t i = 0; i < points_m.size(); ++i) {
    if (const auto key = VoxelKey::of(points_m[i], leaf_size_m)) {
      keys.push_back(*key);
      indices.push_back(static_cast<std::uint32_t>(i));
      lo = {std::min(lo.ix, key->ix), std::min(lo.iy, key->iy), std::min(lo.iz, key->iz)};
      hi = {std::max(hi.ix, key->ix), std::max(hi.iy, key->iy), std::max(hi.iz, key->iz)};
    }
  }
  std::vector<KeyedPoint> out(keys.size());
  if (keys.empty()) return out;
  const int bx = bits_for(static_cast<std::uint32_t>(hi.ix - lo.ix));
  const int by = bits_for(static_cast<std::uint32_t>(hi.iy - lo.iy));
  const int bz = bits_for(static_cast<std::uint32_t>(hi.iz - lo.iz));
  const int total_bits = bx + by + bz;
  if (total_bits > 32) {
    for (std::size_t k = 0; k < keys.size(); ++k) out[k] = {keys[k].packed(), indices[k]};
    tbb::parallel_sort(out.begin(), out.end(), [](const KeyedPoint& a, const KeyedPoint& b) {
      return a.key != b.key ? a.key < b.key : a.index < b.index;
    });
    return out;
  }
  // (ix, iy, iz) relative to the minimum, packed in that order: the same
  // lexicographic order as VoxelKey::packed().
  std::vector<KeyedPoint> scratch(keys.size());
  for (std::size_t k = 0; k < keys.size(); ++k) {
    const auto x = static_cast<std::uint64_t>(keys[k].ix - lo.ix);
    const auto y = static_cast<std::uint64_t>(keys[k].iy - lo.iy);
    const auto z = static_cast<std::uint64_t>(keys[k].iz - lo.iz);
    scratch[k] = {(x << (by + bz)) | (y << bz) | z, indices[k]};
  }
  radix_sort_keys(scratch, out, total_bits);
  return out;
}

// Sorts (key, index) pairs whose keys pack three 16-bit fields as
// VoxelColumnIndex::pack does (x << 32 | y << 16 | z) by key, ties by the
// order they come in: the fields relative to their minimum, packed tightly
// (a scan's hits span a few hundred 0.4 m voxels per axis: about 22 bits),
// go through the same stable LSD radix sort of 11-bit digits as above;
// wider spans fall back to a comparison sort on (key, index). `scratch` is
// reused: no allocation once it has the items' size.
inline void sort_packed16_keys(std::vector<KeyedPoint>& items, std::vector<KeyedPoint>& scratch) {
  if (items.size() < 2) return;
  constexpr std::uint64_t kField = 0xFFFF;
  std::uint64_t lo[3] = {kField, kField, kField}, hi[3] = {0, 0, 0};
  for (const KeyedPoint& p : items) {
    for (int a = 0; a < 3; ++a) {
      const std::uint64_t v = (p.key >> (32 - 16 * a)) & kField;
      lo[a] = std::min(lo[a], v);
      hi[a] = std::max(hi[a], v);
    }
  }
  const int bx = bits_for(static_cast<std::uint32_t>(hi[0] - lo[0]));
  const int by = bits_for(static_cast<std::uint32_t>(hi[1] - lo[1]));
  const int bz = bits_for(static_cast<std::uint32_t>(hi[2] - lo[2]));
  const int total_bits = bx + by + bz;
  if (total_bits > 32) {
    std::sort(items.begin(), items.end(), [](const KeyedPoint& a, const KeyedPoint& b) {
      return a.key != b.key ? a.key < b.key : a.index < b.index;
    });
    return;
  }
  // Relative fields packed x, y, z: the same order as the packed keys.
  for (KeyedPoint& p : items) {
    const std::uint64_t x = ((p.key >> 32) & kField) - lo[0];
    const std::uint64_t y = ((p.key >> 16) & kField) - lo[1];
    const std::uint64_t z = (p.key & kField) - lo[2];
    p.key = (x << (by + bz)) | (y << bz) | z;
  }
  scratch.resize(items.size());
  radix_sort_keys(items, scratch, total_bits);
  items.swap(scratch);  // the sorted items back in `items`, the other buffer kept as scratch
  const std::uint64_t y_mask = (std::uint64_t{1} << by) - 1, z_mask = (std::uint64_t{1} << bz) - 1;
  for (KeyedPoint& p : items) {
    const std::uint64_t x = (p.key >> (by + bz)) + lo[0];
    const std::uint64_t y = ((p.key >> bz) & y_mask) + lo[1];
    const std::uint64_t z = (p.key & z_mask) + lo[2];
    p.key = (x << 32) | (y << 16) | z;
  }
}

}  // namespace voxel_key_sort_detail

using voxel_key_sort_detail::KeyedPoint;
using voxel_key_sort_detail::sort_packed16_keys;
using voxel_key_sort_detail::sorted_voxel_keys;

}  // namespace fleetmap
