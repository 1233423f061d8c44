// How the backends answer a key-range query (TileStore::list_heads) on a
// primary key ordered (map_id, ix, iy): a range on ix leaves iy a filter, so
// a plain range scan visits every stored tile of the range's columns, the
// map's height in tiles per column. Ranges of fewer than this many columns
// are answered one column at a time instead (ix = c AND iy BETWEEN ..., one
// index seek per column), so that a window costs the tiles it returns, not
// the map's size; wider ranges (a whole map) scan.
#pragma once

#include <cstdint>

namespace fleetmap::key_range {

inline constexpr std::int64_t kMaxSeekedKeyColumns = 256;

}  // namespace fleetmap::key_range
