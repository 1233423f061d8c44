// TileCloud: the decoded points of one tile.
//
// Points are in metres relative to the tile origin (the tile's minimum x, y
// corner in the map frame; z relative to the map origin's height), so they fit
// float without losing millimetres: a 20 m tile needs ~2e-6 m resolution at
// most. Absolute map-frame coordinates are double and only built by callers
// that know the grid (mapserver/tile_grid.hpp).
#pragma once

#include <cstdint>
#include <vector>

#include "storage/tile_key.hpp"

namespace fleetmap {

struct TilePoint {
  float x_m = 0.0f;
  float y_m = 0.0f;
  float z_m = 0.0f;
  float intensity = 0.0f;  // meaningful only when TileCloud::has_intensity
};

// Where a sensor stood when it saw the tile: the survey's sweeps for a
// surveyed tile, the repair recording's for a rebuilt one. Relative to the
// tile origin, like the points. A place no viewpoint could see is unknown
// to the tile, not empty (mapserver/survey_viewpoints.hpp).
struct TileViewpoint {
  float x_m = 0.0f;
  float y_m = 0.0f;
  float z_m = 0.0f;
  float max_range_m = 0.0f;  // the sensor kept no return farther than this
  // Its vertical field of view, degrees above the horizontal (+-90: unknown).
  float min_elevation_deg = -90.0f;
  float max_elevation_deg = 90.0f;
  // Its beams, spread evenly over that field of view (0: unknown). Between
  // two beams a far place may never have been sampled at all.
  std::uint16_t beams = 0;
};

struct TileCloud {
  TileKey key;
  bool has_intensity = false;
  std::vector<TilePoint> points;
  std::vector<TileViewpoint> viewpoints;  // path order; empty when the map does not know
};

}  // namespace fleetmap
