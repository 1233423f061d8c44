// Map export: the published heads of a map (or of a box of it) streamed tile
// by tile into one binary PCD, never holding more than one tile.
//
// Output fields: x y z intensity.
// - frame enu: map-frame east-north-up metres from the map origin. Stored as
//   F4 when every exported tile lies within +-8192 m of the origin in x and y
//   (float's spacing there is <= 0.98 mm, so the rounding error stays <= 0.5 mm,
//   below the 1 mm tile quantization); otherwise F8. Heights are assumed
//   within the same range.
// - frame utm: easting, northing, ellipsoidal height in one UTM zone (the
//   zone of the map origin unless given), always F8: eastings need ~7 digits
//   before the millimetres.
// The header carries "# fleetmap ..." comment lines naming the map, frame,
// origin and zone so the file explains its own coordinates.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "mapserver/map_frame.hpp"
#include "mapserver/tile_grid.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

enum class ExportFrame { kEnu, kUtm };

// A WGS84 rectangle (not crossing the antimeridian); its corners in any order.
struct LatLonBox {
  double lat1_deg = 0.0, lon1_deg = 0.0, lat2_deg = 0.0, lon2_deg = 0.0;
};

struct ExportSettings {
  std::string map_name = "default";
  std::optional<Box2d> box_m;  // map frame; points with min <= x,y < max are kept
  // Points whose own latitude/longitude lie inside (tested exactly per point:
  // in the map frame a parallel bows by ~8 cm per km, so no ENU box is exact).
  std::optional<LatLonBox> box_latlon;
  ExportFrame frame = ExportFrame::kEnu;
  std::optional<int> utm_zone;  // frame utm: default the map origin's zone
  std::size_t max_tiles = 1'000'000;
};

struct ExportReport {
  MapInfo map;
  std::uint64_t tiles_read = 0;
  std::uint64_t points_written = 0;
  std::uint64_t bytes_written = 0;
  bool double_xyz = false;
  ExportFrame frame = ExportFrame::kEnu;
  int utm_zone = 0;
  bool utm_northern = true;
  double seconds = 0.0;
};

// The largest |x|, |y| (m) that ENU export still writes as float.
inline constexpr double kExportFloatLimitM = 8192.0;

Result<ExportReport> export_map(TileStore& store, const std::string& out_path, const ExportSettings& settings);

// A map-frame box that contains the lat/lon rectangle (its edges sampled,
// plus a margin): which tiles to read for a lat/lon export.
Result<Box2d> latlon_box_to_map(const MapFrame& frame, const LatLonBox& box);

}  // namespace fleetmap
