#include "localizer/voxel_downsample.hpp"

#include <tbb/parallel_sort.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <utility>

#include "localizer/voxel_key.hpp"

namespace fleetmap {
namespace {

// Not shared with mapserver/voxel_downsample: same sort-of-packed-keys idea, but this one drops non-finite points, uses
// VoxelKey's range and an anchored centroid on Vector3f for the per-scan hot path, while mapserver's averages intensity
// in place on TilePoint and reports kOutOfRange.

int bits_for(std::uint32_t span) {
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

std::vector<KeyedPoint> sorted_voxel_keys(const std::vector<Eigen::Vector3f>& points_m, double leaf_size_m) {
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
  constexpr int kDigitBits = 11;
  constexpr std::size_t kBuckets = std::size_t{1} << kDigitBits;
  std::array<std::uint32_t, kBuckets> count{};
  std::vector<KeyedPoint>* from = &scratch;
  std::vector<KeyedPoint>* to = &out;
  for (int shift = 0; shift < std::max(total_bits, 1); shift += kDigitBits) {
    count.fill(0);
    for (const KeyedPoint& p : *from) ++count[(p.key >> shift) & (kBuckets - 1)];
    std::uint32_t offset = 0;
    for (std::uint32_t& c : count) {
      const std::uint32_t n = c;
      c = offset;
      offset += n;
    }
    for (const KeyedPoint& p : *from) (*to)[count[(p.key >> shift) & (kBuckets - 1)]++] = p;
    std::swap(from, to);
  }
  if (from != &out) out.swap(*from);
  return out;
}

}  // namespace

Result<std::vector<Eigen::Vector3f>> voxel_downsample(const std::vector<Eigen::Vector3f>& points_m,
                                                      double leaf_size_m) {
  if (!(leaf_size_m > 0.0) || !std::isfinite(leaf_size_m)) {
    return InvalidArgument("downsampling leaf size must be positive and finite");
  }
  const std::vector<KeyedPoint> keyed = sorted_voxel_keys(points_m, leaf_size_m);

  std::vector<Eigen::Vector3f> out;
  for (std::size_t begin = 0; begin < keyed.size();) {
    // Centroid in double relative to the first point of the voxel, so large
    // coordinates do not swamp the small differences.
    const Eigen::Vector3d anchor = points_m[keyed[begin].index].cast<double>();
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::size_t end = begin;
    while (end < keyed.size() && keyed[end].key == keyed[begin].key) {
      sum += points_m[keyed[end].index].cast<double>() - anchor;
      ++end;
    }
    out.push_back((anchor + sum / static_cast<double>(end - begin)).cast<float>());
    begin = end;
  }
  return out;
}

}  // namespace fleetmap
