// Inputs the repair and eval-tiles commands share (tools/cmd_repair.cpp,
// tools/cmd_eval_tiles.cpp): the --tiles list and a PCD file's points.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "storage/status.hpp"
#include "storage/tile_key.hpp"

namespace fleetmap::tools {

// "IX,IY;IX,IY;...": the keys sorted, each once; InvalidArgument when it names none.
Result<std::vector<TileKey>> parse_tile_list(const std::string& text);

// Every point of a PCD file, in its own frame.
Result<std::vector<Eigen::Vector3d>> read_cloud(const std::string& path);

}  // namespace fleetmap::tools
