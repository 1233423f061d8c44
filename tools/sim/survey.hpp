// The prior map: a dense survey of the static scene made before the run.
//
// As a real mapping survey: a vehicle with a denser lidar (tools/sim/
// lidar_model.hpp survey_lidar_config) drives the delivery loop, sweeps are
// taken every `sweep_spacing_m`, hits are accumulated in the map frame and
// voxel-downsampled to one centroid per `voxel_m` cube (PCL VoxelGrid
// semantics). Returns beyond `max_range_m` of the survey path are dropped:
// the map is cropped at the survey's own range. Moving actors are never
// present in a survey. The same routine with exact poses, run on a
// scenario's current world, gives the truth cloud of the scene the robot
// really sees.
//
// Determinism and parallelism: rays are cast in parallel per batch of sweeps;
// centroids are summed in integer micrometres relative to the voxel corner
// (exact, so addition order cannot change a bit), in voxel-hash shards owned
// by one task each; the output is sorted by voxel key.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <vector>

#include "mapserver/survey_viewpoints.hpp"
#include "storage/status.hpp"
#include "tools/sim/lidar_model.hpp"
#include "tools/sim/raycaster.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim {

// One map point in the map frame.
struct MapPoint {
  double x_m = 0.0;
  double y_m = 0.0;
  double z_m = 0.0;
  float intensity = 0.0f;                      // 0..255, mean over the voxel
  SurfaceClass surface = SurfaceClass::kRoad;  // of the first hit in the voxel
};

struct SurveyConfig {
  LidarConfig lidar = survey_lidar_config();
  double mount_height_m = 1.9;   // lidar above the ground under the vehicle
  double sweep_spacing_m = 1.0;  // along the path
  double voxel_m = 0.10;
  double max_range_m = 60.0;            // survey keeps only near, dense returns
  double speed_mps = 2.0;               // of the survey vehicle: the sweeps' times (foliage sway)
  std::vector<Eigen::Vector2d> path_m;  // closed polyline; empty = the world's route
  std::uint64_t seed = 7;               // survey sensor noise, foliage draws, pose error
  // Pose error of the survey: rays are cast from the true poses, but the map
  // is registered with the survey's estimated ones, off by a smooth drift
  // along the path (per axis a sum of three waves of about
  // pose_drift_wavelength_m, RMS pose_drift_m horizontally, half that
  // vertically) plus per-sweep jitter (N(0, pose_jitter_m) per axis,
  // N(0, pose_jitter_deg) per rotation axis). All 0 = exact poses.
  double pose_drift_m = 0.0;
  double pose_drift_wavelength_m = 150.0;
  double pose_jitter_m = 0.0;
  double pose_jitter_deg = 0.0;
  int sweeps_per_batch = 32;
  std::size_t chunk_points = 1 << 16;  // points per sink call
};

struct SurveyStats {
  std::size_t sweeps = 0;
  std::size_t rays = 0;
  std::size_t hits = 0;
  std::size_t voxels = 0;
  double elapsed_s = 0.0;
};

// Receives the map in chunks of at most chunk_points, in voxel-key order
// (x-major: ix, then iy, then iz). A non-OK status stops the survey and is returned.
using MapPointSink = std::function<Status(const std::vector<MapPoint>& chunk)>;

// Sweeps cast so far of the survey's total, after each batch (for a
// progress display).
using SurveyProgress = std::function<void(std::size_t sweeps_done, std::size_t sweeps_total)>;

// kInvalidArgument for a bad config (voxel <= 0, spacing <= 0, invalid lidar,
// path with < 2 points); else the sink's first error, or the stats.
Result<SurveyStats> run_survey(const RayCaster& scene, const World& world, const SurveyConfig& config,
                               const MapPointSink& sink, const SurveyProgress& on_progress = {});

// Where the survey's sensor was at each sweep, in the map frame (the poses
// the map was registered with, so with the survey's pose error), and how far
// it kept returns: what the map's absence of points can be trusted for
// (mapserver/survey_viewpoints.hpp). No ray is cast.
Result<std::vector<SurveyViewpoint>> survey_viewpoints(const World& world, const SurveyConfig& config);

// Convenience (tests, small worlds): the whole map in memory.
Result<std::vector<MapPoint>> run_survey_to_vector(const RayCaster& scene, const World& world,
                                                   const SurveyConfig& config, SurveyStats* stats = nullptr);

}  // namespace fleetmap::sim
