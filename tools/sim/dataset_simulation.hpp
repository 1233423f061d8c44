// The whole simulated recording, end to end: world -> scenario -> survey
// (prior map, corrupted as asked) -> trajectory -> IMU / GNSS / wheel /
// ground truth -> lidar sweeps (against the current world with moving
// actors) -> truth -> a dataset directory (docs/dataset-format.md).
// `fleetmap sim` is a thin CLI over run_simulation().
//
// Seeds: the world, the scenario (regions) and the survey depend only on
// `world_seed` and the scenario switches, so runs with different `seed`s
// drive the same world with the same map; every sensor's noise depends on
// `seed`. Each sweep draws its noise from derive_seed(seed, sweep index), so
// sweeps can be simulated in parallel and the bytes do not depend on the
// thread count.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"
#include "tools/dataset/scan_codec.hpp"
#include "tools/sim/gnss_model.hpp"
#include "tools/sim/imu_model.hpp"
#include "tools/sim/lidar_model.hpp"
#include "tools/sim/scenario.hpp"
#include "tools/sim/survey.hpp"
#include "tools/sim/trajectory.hpp"
#include "tools/sim/wheel_model.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim {

struct SimulationSettings {
  std::string out_dir;
  std::uint64_t seed = 1;        // the run: sensor noise
  std::uint64_t world_seed = 1;  // the district, the scenario regions, the survey
  int corrupt_regions = 0;
  int changed_regions = 0;
  int vegetation_changes = 0;  // foliage changes (scenario.hpp), truth "vegetation_changes"
  // Place the regions on the stretch of route this run drives (see
  // driven_route_stretch) instead of anywhere on the loop, so that a short
  // run meets all of them. The regions then depend on the run's length too:
  // runs meant to share a world (same world_seed) must share the duration.
  // An explicit scenario.stretch is used as given.
  bool regions_on_driven_stretch = false;
  double driven_stretch_exit_m = 30.0;
  bool moving_actors = true;
  bool overwrite = false;
  bool write_truth_scene = true;  // truth/current_scene.pcd (a second survey)
  // prior_map.pcd (the survey). Off for a further run over a world whose map
  // is already in a store (docs/dataset-format.md: the file is optional).
  bool write_prior_map = true;
  // Georeference of the map frame (default: Beijing Yizhuang, where the JD
  // robot of the paper's dataset drove).
  GeoOrigin origin{39.7923, 116.5053, 30.0};
  // Sensor mounts on the robot (base: on the ground, x forward).
  Eigen::Vector3d lidar_in_base_m = Eigen::Vector3d(0.25, 0.0, 1.05);
  Eigen::Vector3d imu_in_base_m = Eigen::Vector3d(-0.10, 0.05, 0.30);
  double ground_truth_rate_hz = 100.0;
  int max_threads = 0;  // 0 = all cores
  WorldConfig world;    // world_config_for_style(style) for the other styles
  TrajectoryConfig trajectory;
  ImuModelConfig imu;
  GnssModelConfig gnss;
  WheelModelConfig wheel;
  LidarConfig lidar = vlp16_config();
  SurveyConfig survey;  // exact poses by default; `fleetmap sim` adds a pose error
  ScenarioConfig scenario;
  dataset::ScanEncodeOptions scan_encoding;
};

struct StageTime {
  std::string stage;
  double seconds = 0.0;      // wall clock
  double cpu_seconds = 0.0;  // process CPU (all threads): the figure that does
                             // not depend on what else the machine is running
};

struct SimulationReport {
  std::vector<StageTime> timings;
  double total_s = 0.0;
  double total_cpu_s = 0.0;
  double duration_s = 0.0;
  double distance_m = 0.0;
  double lap_length_m = 0.0;
  double lap_time_s = 0.0;
  double cruise_speed_mps = 0.0;
  int laps = 0;
  std::size_t scans = 0;
  std::uint64_t scan_points = 0;
  std::uint64_t scan_bytes = 0;
  std::size_t imu_samples = 0;
  std::size_t gnss_fixes = 0;
  std::size_t gnss_outages = 0;
  std::size_t gnss_multipath_fixes = 0;
  std::size_t wheel_samples = 0;
  std::size_t ground_truth_poses = 0;
  std::uint64_t prior_map_points = 0;
  std::uint64_t truth_scene_points = 0;
  std::size_t corruptions = 0;
  std::size_t changes = 0;
  std::size_t vegetation_changes = 0;
  std::size_t actors = 0;
  std::uint64_t dataset_bytes = 0;
};

// The part of the route a run with `trajectory` drives in the world, less
// `start_clearance_m` at its start (where localizers initialise) and
// `exit_m` at its end (so the robot comes back onto the intact map after the
// last region: detection sees it end and a repair has an anchor there). In
// route arc length; the driven path is the route with its corners smoothed,
// never longer, so the route metres reached are at least the distance driven.
// A run of a lap or more gives the whole loop less the usual clearances.
// kInvalidArgument when nothing is left.
Result<RouteStretch> driven_route_stretch(const World& world, const TrajectoryConfig& trajectory,
                                          double start_clearance_m, double exit_m);

// Progress lines ("survey: 120000 points") for the CLI; may be empty.
using ProgressFunction = std::function<void(const std::string&)>;
// How far the long stages are ("lidar", "survey", "truth scene": done of
// total sweeps), for a rate and the time left; may be empty. Called from
// the simulation's threads, one at a time.
using StageProgressFunction = std::function<void(const char* stage, double done, double total)>;

Result<SimulationReport> run_simulation(const SimulationSettings& settings, const ProgressFunction& progress = {},
                                        const StageProgressFunction& stage_progress = {});

}  // namespace fleetmap::sim
