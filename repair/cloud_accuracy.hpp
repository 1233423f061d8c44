// Accuracy of a rebuilt tile against a reference cloud of the world as it
// is (the simulator's truth/current_scene.pcd): for every rebuilt point the
// distance to the reference *surface* (accuracy: how far the map is from
// the world), and for every reference point in the tile whether a rebuilt
// point lies near it (completeness: how much of the world the rebuild
// covers), in the manner of cloud-to-cloud map evaluations (e.g. the
// point-to-plane "C2M" distance of CloudCompare, Girardeau-Montaut 2006).
//
// Why point-to-surface and not point-to-point: the reference is itself a
// sampled cloud (the simulator's survey keeps one centroid per 10 cm voxel,
// sparser on far ground). The distance from a perfect rebuilt point to the
// nearest *sample* of the same surface is then up to half the sample
// spacing: 3-8 cm on the truth cloud, larger than the 5 cm target itself.
// So where the k nearest reference points form a plane the distance is
// taken to that plane (PCA), and only elsewhere (edges, poles, vegetation)
// to the nearest point. Both means are reported.
//
// The reference is cropped to the tile (plus a margin, so a point on the
// border still finds its neighbour across it) and to the rebuilt cloud's z
// range (the lidar never saw roof tops; completeness counts what it could).
//
// Thread safety: a pure function; parallel over points (TBB).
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
  // Point-to-plane: the k nearest reference points within surface_radius_m
  // of the rebuilt point, planar when the smallest PCA eigenvalue is below
  // planarity_ratio times the middle one.
  int surface_k = 8;
  double surface_radius_m = 0.5;
  double planarity_ratio = 0.1;
  Status validate() const;
};

struct CloudAccuracy {
  std::size_t points = 0;            // rebuilt points measured
  std::size_t reference_points = 0;  // in the cropped reference
  double mean_m = 0.0;    // point-to-surface (plane where planar, else nearest point)
  double median_m = 0.0;
  double p90_m = 0.0;
  double mean_point_m = 0.0;  // plain nearest-reference-point distance, for comparison
  double planar_fraction = 0.0;  // of the rebuilt points measured against a plane
  // Mean signed offset (rebuilt - reference) along x, y, z over planar
  // points whose normal is near that axis: a frame or pose offset shows here.
  Eigen::Vector3d mean_offset_m = Eigen::Vector3d::Zero();
  double completeness = 0.0;  // fraction of the tile's reference points covered
};

// `reference_map_m` in the map frame. kInvalidArgument for an empty tile or
// reference crop, or bad settings.
Result<CloudAccuracy> measure_cloud_accuracy(const TileCloud& rebuilt, const TileGrid& grid,
                                             const std::vector<Eigen::Vector3d>& reference_map_m,
                                             const CloudAccuracySettings& settings = {});

}  // namespace fleetmap
