// export_autoware: a map's published heads as Autoware's divided point-cloud
// map (tools/autoware/autoware_layout.hpp, docs/autoware.md), streamed one
// tile at a time: memory holds one tile whatever the map's size.
//
// Frame: projector_type LocalCartesian at the map origin's latitude and
// longitude is the map frame itself (both are GeographicLib's LocalCartesian),
// except that Autoware's frame starts at height 0, so z is written as the
// map's z + the origin's altitude. x, y, z are F4, the only type Autoware's
// loader reads (PCL's PointXYZ / PointXYZI): within +-16384 m of the origin
// float rounds by at most 0.49 mm, below the tile codec's 1 mm quantization;
// tiles beyond that are refused (kFailedPrecondition: export a box).
//
// Cells: a square grid of `grid_m` (a whole number of metres, since Autoware
// reads cell corners as integers) anchored at the map origin. It must be a
// multiple of the tile size (a cell is k x k whole tiles) or divide it (a
// tile is k x k whole cells), so that no point is assigned twice. Empty cells
// have no file.
//
// The directory is written as OUT.partial and renamed onto OUT only when
// complete; OUT must not exist yet (kAlreadyExists).
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "mapserver/tile_grid.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::autoware {

struct ExportSettings {
  std::string map_name = "default";
  std::optional<Box2d> box_m;  // map frame; points with min <= x,y < max are kept
  int grid_m = 20;             // Autoware recommends about 20 m x 20 m cells
  std::size_t max_tiles = 1'000'000;
};

struct ExportReport {
  MapInfo map;
  std::uint64_t tiles_read = 0;
  std::uint64_t cells_written = 0;
  std::uint64_t points_written = 0;
  std::uint64_t bytes_written = 0;
  double seconds = 0.0;
};

// The farthest a tile may reach from the origin in x or y (float's spacing
// below it is <= 0.98 mm).
inline constexpr double kFloatLimitM = 16384.0;

Result<ExportReport> export_autoware(TileStore& store, const std::string& out_dir, const ExportSettings& settings);

}  // namespace fleetmap::autoware
