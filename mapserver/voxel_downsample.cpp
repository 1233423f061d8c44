#include "mapserver/voxel_downsample.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace fleetmap {

// Not shared with localizer/voxel_downsample: same sort-of-packed-keys idea, but this one averages intensity in place on TilePoint per tile and reports kOutOfRange, while the localizer's drops non-finite points on Vector3f in its per-scan hot path (and mapserver must not depend on localizer).

namespace {
constexpr std::int64_t kAxisBias = std::int64_t{1} << 20;
constexpr std::int64_t kAxisMax = (std::int64_t{1} << 21) - 1;
}  // namespace

Result<VoxelDownsampler> VoxelDownsampler::create(double voxel_m) {
  if (!std::isfinite(voxel_m) || voxel_m <= 0.0) {
    return InvalidArgument("voxel size must be a positive number of metres, got " + std::to_string(voxel_m));
  }
  return VoxelDownsampler(voxel_m);
}

Status VoxelDownsampler::apply(std::vector<TilePoint>& points) {
  if (points.size() > UINT32_MAX) return OutOfRange("too many points in one tile for voxel downsampling");
  keyed_.clear();
  keyed_.reserve(points.size());
  const double inv = 1.0 / voxel_m_;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const TilePoint& p = points[i];
    // Casting floor(NaN) or a huge value to an integer is undefined: refuse first.
    const double limit = static_cast<double>(kAxisBias);
    const double sx = static_cast<double>(p.x_m) * inv, sy = static_cast<double>(p.y_m) * inv,
                 sz = static_cast<double>(p.z_m) * inv;
    if (!(std::abs(sx) < limit && std::abs(sy) < limit && std::abs(sz) < limit)) {
      return OutOfRange("point not finite or too far for voxel downsampling");
    }
    const std::int64_t v[3] = {static_cast<std::int64_t>(std::floor(sx)) + kAxisBias,
                               static_cast<std::int64_t>(std::floor(sy)) + kAxisBias,
                               static_cast<std::int64_t>(std::floor(sz)) + kAxisBias};
    for (std::int64_t c : v) {
      if (c < 0 || c > kAxisMax) return OutOfRange("voxel index out of range: point too far for voxel size");
    }
    const std::uint64_t key = (static_cast<std::uint64_t>(v[0]) << 42) | (static_cast<std::uint64_t>(v[1]) << 21) |
                              static_cast<std::uint64_t>(v[2]);
    keyed_.emplace_back(key, static_cast<std::uint32_t>(i));
  }
  std::sort(keyed_.begin(), keyed_.end());
  out_.clear();
  std::size_t i = 0;
  while (i < keyed_.size()) {
    const std::uint64_t key = keyed_[i].first;
    double sx = 0, sy = 0, sz = 0, si = 0;
    std::size_t n = 0;
    for (; i < keyed_.size() && keyed_[i].first == key; ++i, ++n) {
      const TilePoint& p = points[keyed_[i].second];
      sx += static_cast<double>(p.x_m);
      sy += static_cast<double>(p.y_m);
      sz += static_cast<double>(p.z_m);
      si += static_cast<double>(p.intensity);
    }
    const double inv_n = 1.0 / static_cast<double>(n);
    out_.push_back(TilePoint{static_cast<float>(sx * inv_n), static_cast<float>(sy * inv_n),
                             static_cast<float>(sz * inv_n), static_cast<float>(si * inv_n)});
  }
  points.swap(out_);
  return Status::Ok();
}

}  // namespace fleetmap
