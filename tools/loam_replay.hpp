// The `loam` branch of `fleetmap localize`: replays a dataset through
// repair's LoamLocalizer (GNSS for the initial pose only, no map) and writes
// the trajectory in the same formats as the map localizer, so `fleetmap
// eval` scores it beside the others. The map localizer (localizer/) cannot
// depend on repair/, so the replay loop for it lives here, in the tool.
//
// This header includes no repair/ header on purpose: repair's SO(3) helpers
// (loam_deskew.hpp) and the localizer's (nav_state.hpp) share names, so one
// translation unit cannot include both; cmd_localize.cpp includes this one.
#pragma once

#include <optional>
#include <string>
#include <utility>

#include "localizer/trajectory_io.hpp"
#include "mapserver/map_frame.hpp"
#include "repair/loam_settings_from_lidar.hpp"
#include "storage/status.hpp"
#include "tools/dataset/dataset_reader.hpp"

namespace fleetmap::tools {

class SettingsFile;

struct LoamReplayOptions {
  std::string out;
  TrajectoryFormat format = TrajectoryFormat::kCsv;
  double duration_s = 0.0;  // 0: all
  int threads = 2;          // 0: all cores
  bool scans_at_start = false;
  bool json = false;
  // Fault injection, as for the other methods: [first, second) hidden.
  std::optional<std::pair<double, double>> gnss_outage, scan_drop;
  // Metres of track to fit the initial heading to; < 0: the default, 0: the
  // receiver's heading at the first fix.
  double heading_alignment_distance_m = -1.0;
  // Gyro for LOAM's rotation prior and de-skew (false: constant velocity,
  // over the settings file's loam.odometry.use_imu).
  bool use_imu = true;
  // The IMU velocity/bias prior for LOAM's degenerate directions
  // (repair/loam_motion_prior.hpp); false: the lidar alone decides them,
  // over the file's loam.imu_motion_prior.
  bool motion_prior = true;
  // Its [loam] tables over what the dataset states, under the flags above
  // (may be null).
  const SettingsFile* settings_file = nullptr;
  // If set, one CSV row per sweep with the odometry's diagnostics
  // (correspondences, degeneracy, gravity prior, stage times).
  std::string sweep_log;
};

// The dataset's lidar (sweep period, range limits, range noise) for
// apply_lidar_description(): the repair engine feeds LOAM the same way.
LidarDescription lidar_description_from_metadata(const dataset::DatasetMetadata& meta);

// The [loam] settings a replay of `meta` runs (null: no recording, the
// defaults), with `file` (may be null) over them, as a settings file.
Result<std::string> dump_loam_settings(const dataset::DatasetMetadata* meta, const SettingsFile* file);

// Runs the replay, writes o.out, prints the run summary (wall and CPU time,
// real-time factor, time per sweep). The ring model and the LOAM settings
// come from the dataset's metadata (lidar description, extrinsics, noise).
Status run_loam_replay(const dataset::DatasetReader& reader, const MapFrame& frame, const LoamReplayOptions& o);

}  // namespace fleetmap::tools
