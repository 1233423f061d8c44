// PLY point files through PCL (the only translation unit of fleetmap's
// import path that includes PCL). PCL's reader loads the whole file, so a PLY
// import holds its points (the bound is the file's size); convert huge PLY
// surveys to binary PCD to stream them. Vertex properties x, y, z (float or
// double: double keeps UTM coordinates exact) and optional intensity. The
// header's counts are checked against the file's size before PCL reads it
// (ply_header.hpp): kInvalidArgument naming the file.
#pragma once

#include <memory>
#include <string>

#include "mapserver/point_stream.hpp"

namespace fleetmap {

Result<std::unique_ptr<PointStream>> open_ply_point_stream(const std::string& path);

}  // namespace fleetmap
