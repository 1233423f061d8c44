// A tile as a binary PCD file (PCL's format, version 0.7), for viewers and
// tools that do not speak fleetmap's blob format.
//
// Fields: x y z intensity, all float32 (what pcl::PointXYZI reads directly).
// Frames:
//  - kMap (default): metres in the map frame (ENU at the map origin). float32
//    keeps about 1 mm up to 8 km from the origin and 2 mm up to 16 km, so
//    the map frame's own 10 km validity already bounds the loss. VIEWPOINT is
//    the identity.
//  - kTile: metres relative to the tile origin (the tile's min x, min y
//    corner; z relative to the map origin), lossless; VIEWPOINT carries the
//    tile origin as its translation so PCL's sensor_origin_ puts it back.
// intensity is 0 for tiles stored without intensity.
// The bytes come from mapserver's PcdWriter (in-memory sink), the project's
// one PCD writer; this file only maps a tile and its frame onto it.
#pragma once

#include <string>

#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap::api {

enum class PcdFrame { kMap, kTile };

struct TileOriginMap {
  double x_m = 0.0, y_m = 0.0, z_m = 0.0;
};

Result<std::string> write_pcd_binary(const TileCloud& cloud, const TileOriginMap& tile_origin, PcdFrame frame);

}  // namespace fleetmap::api
