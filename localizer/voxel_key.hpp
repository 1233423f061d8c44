// VoxelKey: the integer index (ix, iy, iz) of a cubic voxel and its packed
// 64-bit form, used by the NDT target and the source downsampler.
//
// Voxel (ix, iy, iz) of resolution r covers [ix*r, (ix+1)*r) in x (likewise y,
// z) of the frame the indices were computed in (the map frame for targets).
//
// Valid range: every index in [-kMaxIndex - 1, kMaxIndex] = [-2^20, 2^20 - 1].
// Each index is biased by 2^20 into 21 bits, so the packed key uses 63 bits,
// preserves the (ix, iy, iz) lexicographic order, and never equals kEmptyKey
// (all ones), which open-addressing tables use as their empty marker. At a
// 1 m resolution that is +-1048 km, at 0.1 m +-104 km: far beyond a map
// frame's 10 km radius. Coordinates outside the range are refused
// (std::nullopt), never wrapped. (Packing sorted keys instead of hashing
// tuples: small_gicp's util/downsampling_omp.hpp.)
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <ostream>
#include <tuple>

#include <Eigen/Core>

namespace fleetmap {

struct VoxelKey {
  static constexpr std::int32_t kMaxIndex = (1 << 20) - 1;
  static constexpr std::uint64_t kEmptyKey = ~std::uint64_t{0};

  std::int32_t ix = 0;
  std::int32_t iy = 0;
  std::int32_t iz = 0;

  static constexpr bool index_valid(std::int64_t i) { return i >= -kMaxIndex - 1 && i <= kMaxIndex; }
  constexpr bool valid() const { return index_valid(ix) && index_valid(iy) && index_valid(iz); }

  constexpr std::uint64_t packed() const {
    constexpr std::uint64_t kBias = std::uint64_t{1} << 20;
    constexpr std::uint64_t kMask = (std::uint64_t{1} << 21) - 1;
    return ((static_cast<std::uint64_t>(ix + static_cast<std::int64_t>(kBias)) & kMask) << 42) |
           ((static_cast<std::uint64_t>(iy + static_cast<std::int64_t>(kBias)) & kMask) << 21) |
           (static_cast<std::uint64_t>(iz + static_cast<std::int64_t>(kBias)) & kMask);
  }
  static constexpr VoxelKey unpack(std::uint64_t packed) {
    constexpr std::int64_t kBias = std::int64_t{1} << 20;
    constexpr std::uint64_t kMask = (std::uint64_t{1} << 21) - 1;
    return {static_cast<std::int32_t>(static_cast<std::int64_t>((packed >> 42) & kMask) - kBias),
            static_cast<std::int32_t>(static_cast<std::int64_t>((packed >> 21) & kMask) - kBias),
            static_cast<std::int32_t>(static_cast<std::int64_t>(packed & kMask) - kBias)};
  }

  // The voxel containing p (coordinates in metres) at `resolution_m`;
  // nullopt for non-finite coordinates or indices outside the valid range.
  template <typename Scalar>
  static std::optional<VoxelKey> of(const Eigen::Matrix<Scalar, 3, 1>& p, double resolution_m) {
    const double inv = 1.0 / resolution_m;
    const double fx = std::floor(static_cast<double>(p.x()) * inv);
    const double fy = std::floor(static_cast<double>(p.y()) * inv);
    const double fz = std::floor(static_cast<double>(p.z()) * inv);
    // NaN fails every comparison, so it is refused here too.
    constexpr double lo = -kMaxIndex - 1.0, hi = kMaxIndex;
    if (!(fx >= lo && fx <= hi && fy >= lo && fy <= hi && fz >= lo && fz <= hi)) return std::nullopt;
    return VoxelKey{static_cast<std::int32_t>(fx), static_cast<std::int32_t>(fy), static_cast<std::int32_t>(fz)};
  }

  // Centre of the voxel in the frame the indices were computed in.
  Eigen::Vector3d center(double resolution_m) const {
    return {(ix + 0.5) * resolution_m, (iy + 0.5) * resolution_m, (iz + 0.5) * resolution_m};
  }

  friend constexpr bool operator==(const VoxelKey& a, const VoxelKey& b) {
    return a.ix == b.ix && a.iy == b.iy && a.iz == b.iz;
  }
  friend constexpr bool operator!=(const VoxelKey& a, const VoxelKey& b) { return !(a == b); }
  friend constexpr bool operator<(const VoxelKey& a, const VoxelKey& b) {
    return std::tie(a.ix, a.iy, a.iz) < std::tie(b.ix, b.iy, b.iz);
  }
  friend std::ostream& operator<<(std::ostream& os, const VoxelKey& k) {
    return os << "(" << k.ix << "," << k.iy << "," << k.iz << ")";
  }
};

// splitmix64's finaliser: cheap and well mixed, for tables keyed by packed().
inline std::uint64_t mix_voxel_key(std::uint64_t packed) {
  std::uint64_t z = packed + 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

struct VoxelKeyHash {
  std::size_t operator()(const VoxelKey& k) const noexcept { return static_cast<std::size_t>(mix_voxel_key(k.packed())); }
};

}  // namespace fleetmap
