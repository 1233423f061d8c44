// import_autoware: an Autoware divided point-cloud map directory
// (tools/autoware/autoware_layout.hpp, docs/autoware.md) into a map's tiles,
// through the same bounded-memory pipeline as `fleetmap import`
// (mapserver/map_importer.hpp): the cell PCDs are read one after the other
// through one fixed buffer, and the whole directory commits or nothing does.
//
// Before a point is read: both YAML files must parse, and every listed PCD
// must exist with a valid header (kNotFound naming the first missing one).
// While reading: a point outside its file's cell (x_min <= x < x_min +
// x_resolution, likewise y, with 1 cm of slack for rounding) is
// kInvalidArgument: the files do not follow the metadata's grid.
//
// Frames: LocalCartesian points are ENU at the map origin from height 0 (the
// map's z = z - the origin's altitude); LocalCartesianUTM points are UTM in
// the origin's zone less the origin's easting and northing. A new map takes
// its origin from map_projector_info.yaml (altitude when given, else 0); an
// existing map keeps its own, which must have the same latitude and
// longitude. Local has no georeference: it needs `origin`. MGRS,
// TransverseMercator and EGM2008 heights are refused (kUnimplemented).
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "mapserver/map_importer.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::autoware {

struct ImportSettings {
  std::string map_name = "default";
  std::optional<GeoOrigin> origin;    // only for projector_type Local
  std::optional<double> tile_size_m;  // new maps: 20 m when unset
  std::optional<double> voxel_m;
  bool merge_existing = false;
  PartitionerSettings partition;
  std::string author = "import-autoware";
};

struct ImportReport {
  fleetmap::ImportReport import;
  std::string projector_type;
  std::uint64_t cells = 0;
};

Result<ImportReport> import_autoware(TileStore& store, const std::string& dir, const ImportSettings& settings);

}  // namespace fleetmap::autoware
