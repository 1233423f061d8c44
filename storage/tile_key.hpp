// TileKey: the (ix, iy) index of a square tile in a map's grid.
//
// Tile ix covers map-frame x in [ix * size, (ix + 1) * size); likewise iy for y.
// There is no tiling in z. The grid geometry (size, key <-> bounds, queries)
// lives in mapserver/tile_grid.hpp; storage only needs the key as a value.
//
// Valid range: |ix|, |iy| <= kMaxTileIndex, so that packing into 64 bits and
// multiplying by any tile size up to 10 km stays exact in double.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <ostream>
#include <tuple>

namespace fleetmap {

struct TileKey {
  static constexpr std::int32_t kMaxTileIndex = (1 << 28) - 1;

  std::int32_t ix = 0;
  std::int32_t iy = 0;

  constexpr bool valid() const {
    return ix >= -kMaxTileIndex && ix <= kMaxTileIndex && iy >= -kMaxTileIndex && iy <= kMaxTileIndex;
  }

  // Order-preserving 64-bit packing (row-major by ix then iy) for sorting.
  constexpr std::uint64_t packed() const {
    return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(ix) ^ 0x80000000u) << 32) |
           (static_cast<std::uint32_t>(iy) ^ 0x80000000u);
  }

  friend constexpr bool operator==(const TileKey& a, const TileKey& b) { return a.ix == b.ix && a.iy == b.iy; }
  friend constexpr bool operator!=(const TileKey& a, const TileKey& b) { return !(a == b); }
  friend constexpr bool operator<(const TileKey& a, const TileKey& b) {
    return std::tie(a.ix, a.iy) < std::tie(b.ix, b.iy);
  }
  friend std::ostream& operator<<(std::ostream& os, const TileKey& k) {
    return os << "(" << k.ix << "," << k.iy << ")";
  }
};

struct TileKeyHash {
  std::size_t operator()(const TileKey& k) const noexcept {
    // splitmix64 finaliser over the packed key: cheap and well mixed.
    std::uint64_t z = k.packed() + 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return static_cast<std::size_t>(z ^ (z >> 31));
  }
};

}  // namespace fleetmap
