// Accuracy of a rebuilt tile against a reference cloud of the world as it
// is (the simulator's truth/current_scene.pcd): for every rebuilt point the
// distance to the nearest reference point (accuracy: how far the map is
// from the world), and for every reference point in the tile the distance
// to the nearest rebuilt point (completeness: how much of the world the
// rebuild covers), in the manner of cloud-to-cloud map evaluations.
//
// The reference is cropped to the tile (plus a margin, so a point on the
// border still finds its neighbour across it) and to the rebuilt cloud's z
// range (the lidar never saw roof tops; completeness counts what it could).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "mapserver/tile_grid.hpp"
#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap {

struct CloudAccuracySettings {
  double crop_margin_m = 0.5;
  double max_distance_m = 2.0;          // nearest-neighbour search radius (beyond: counted as this)
  double complete_within_m = 0.10;      // a reference point is covered when a rebuilt point is this close
};

struct CloudAccuracy {
  std::size_t points = 0;            // rebuilt points measured
  std::size_t reference_points = 0;  // in the cropped reference
  double mean_m = 0.0;
  double median_m = 0.0;
  double p90_m = 0.0;
  double completeness = 0.0;  // fraction of the tile's reference points covered
};

// `reference_map_m` in the map frame. kInvalidArgument for an empty tile or
// reference crop.
Result<CloudAccuracy> measure_cloud_accuracy(const TileCloud& rebuilt, const TileGrid& grid,
                                             const std::vector<Eigen::Vector3d>& reference_map_m,
                                             const CloudAccuracySettings& settings = {});

}  // namespace fleetmap
